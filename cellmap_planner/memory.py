"""
The memory of this process: what it holds, its high-water mark, and giving freed memory back.

- :func:`resident_bytes` and :func:`peak_bytes`: the resident size and its
  high-water mark (``VmRSS``, ``VmHWM`` of ``/proc/<pid>/status``, this
  process by default; None where there is no ``/proc``), and
  :func:`reset_peak`, which starts a new high-water mark;
- :func:`give_back`: return the free pages of the C heap to the system
  (glibc's ``malloc_trim``).  After a large build, freed numpy and numba
  arrays may sit in the heap arenas of the threads that allocated them (each
  thread has its own, and glibc shrinks an arena only from its top), so the
  resident size stays up although nothing uses the memory;
- :func:`fix_mmap_threshold`: keep glibc's mmap threshold fixed, so that
  every large array gets pages of its own, given back when it is freed;
- :func:`mapped_empty`: an array in pages of its own whatever the
  threshold, for buffers of which only a part is ever written.

Nothing here runs at import: the callers decide (the database after a
refused build, the node at start-up).
"""

import functools
import mmap
import sys

import numpy as np

__all__ = ['HEAP_MMAP_THRESHOLD', 'fix_mmap_threshold', 'give_back', 'mapped_empty',
           'peak_bytes', 'reset_peak', 'resident_bytes']

#: glibc's ``mallopt`` parameter of the mmap threshold (``M_MMAP_THRESHOLD``).
_M_MMAP_THRESHOLD = -3
#: Allocations from this size on get pages of their own, returned when freed [bytes].
HEAP_MMAP_THRESHOLD = 128 * 1024


def _status_bytes(key, pid):
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith(key + ':'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def resident_bytes(pid='self'):
    """Return the resident size of this process (or ``pid``) [bytes] (None without ``/proc``)."""
    return _status_bytes('VmRSS', pid)


def peak_bytes(pid='self'):
    """Return the high-water mark of the resident size [bytes] (None without ``/proc``)."""
    return _status_bytes('VmHWM', pid)


def reset_peak(pid='self'):
    """Start a new high-water mark at the current resident size; return True if it was."""
    try:
        with open(f'/proc/{pid}/clear_refs', 'w', encoding='ascii') as stream:
            stream.write('5')
        return True
    except OSError:
        return False


def mapped_empty(shape, dtype):
    """
    Return an uninitialised array in an anonymous memory map of its own.

    Pages never written take no memory, and every page goes back to the
    system when the array is freed.  ``np.empty`` gives no such promise
    below glibc's mmap threshold (up to 32 MiB): there a buffer may reuse
    heap memory freed earlier, resident in full although only its start is
    written.  Small arrays (under 1 MiB) are plain ``np.empty``.
    """
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if nbytes < 2 ** 20:
        return np.empty(shape, dtype=dtype)
    return np.frombuffer(mmap.mmap(-1, nbytes), dtype=dtype).reshape(shape)


@functools.lru_cache(maxsize=None)
def _libc():
    if not sys.platform.startswith('linux'):
        return None
    try:
        import ctypes
        return ctypes.CDLL(None)
    except OSError:
        return None


def give_back():
    """
    Return the free memory of the C heap to the system; return True when it could (glibc).

    Costs a walk over the heap's free lists (milliseconds), so it runs after
    a build, not inside one.
    """
    libc = _libc()
    try:
        return libc is not None and bool(libc.malloc_trim(0))
    except AttributeError:      # not glibc (musl has no malloc_trim)
        return False


def fix_mmap_threshold(threshold=HEAP_MMAP_THRESHOLD):
    """
    Keep glibc's mmap threshold fixed; return True when set (glibc), False elsewhere.

    glibc raises the threshold up to 32 MiB each time a large block is freed,
    and from then on arrays of a database (built in one thread, freed when
    the next one serves) come from the heap arenas of several threads, which
    seldom shrink: measured on a 1000 x 1000 Nav2-like costmap republished
    every second and answered twice a second (``bench_node.py costmap``, 70
    s), the node held 650 MB without a fixed threshold and 360 MB with it
    (as ``MALLOC_MMAP_THRESHOLD_`` would).  A fixed threshold keeps every
    large array in pages of its own.
    """
    libc = _libc()
    try:
        return libc is not None and bool(libc.mallopt(_M_MMAP_THRESHOLD, int(threshold)))
    except AttributeError:     # not glibc (musl has no mallopt)
        return False
