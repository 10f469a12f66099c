"""
The compiled engine: drivers of the numba kernels, the default build and query engine.

``AVAILABLE`` tells whether numba imported; when it did not, the package
uses the numpy engine (``IMPORT_ERROR`` says why).  Kernels are compiled on
first use and cached on disk (numba ``cache=True``); :func:`warmup` compiles
them all on a tiny grid, so that a long-running process (the ROS node) pays
the compile time at start-up rather than on its first goal.
"""

import mmap
import os
import threading
import time

import numpy as np

from .common import (Answer, Dag, index_dtype, limbs_to_int, storage_dtype, Watch,
                     working_dtype)
from .interface import Engine
from .successors import ASTRAY, FIRST_MOVE
from ..conventions import motion_steps
from ..errors import CorruptDatabase
from ..graph import GridGraph
from ..grid import validate_problem
from ..memory import mapped_empty

try:
    from . import _numba_kernels as _k
except Exception as exc:  # numba missing, or broken in this environment
    _k = None
    AVAILABLE = False
    IMPORT_ERROR = f'{type(exc).__name__}: {exc}'
else:
    AVAILABLE = True
    IMPORT_ERROR = None

__all__ = ['AVAILABLE', 'IMPORT_ERROR', 'CompiledEngine', 'warmup']

# Labels a build kernel settles between two returns to Python (about 0.02 s of work).
_PAUSE_LABELS = 1 << 19
# Labels per output chunk of a build (8 MB with two int32 objectives).
_CHUNK_LABELS = 1 << 20


class CompiledEngine(Engine):
    """The numba kernels (needs numba; see ``AVAILABLE``)."""

    name = 'numba'

    def build(self, graph, watch, threads=1):
        # Two objectives build on up to ``threads`` threads (their hints come with the
        # labels), more objectives on one (hints computed after).
        if graph.cost.shape[0] == 1:
            return _build_bi(graph, watch, threads)
        offsets, columns = _build_multi(graph, watch)
        return offsets, columns, self.successors(offsets, columns, graph)

    def reachable(self, graph):
        seen = np.zeros(graph.size, dtype=bool)
        stack = np.empty(max(1, int(np.count_nonzero(graph.free))), dtype=index_dtype(graph))
        _k.reach(graph.free, graph.offset.astype(np.int64), graph.goals.astype(np.int64), seen,
                 stack)
        return seen

    def successors(self, offsets, columns, graph, cells=None, out=None):
        return successors(offsets, columns, graph, cells, out)

    def explore(self, offsets, columns, successors, graph, root_ids, root_cells):
        return explore(offsets, columns, successors, graph, root_ids, root_cells)

    def answer(self, offsets, columns, successors, graph, root_ids, root_cells, *,
               counts=False, route_roots=None, coverage=False):
        return answer(self, offsets, columns, successors, graph, root_ids, root_cells, counts,
                      route_roots, coverage)

    def count(self, dag, graph, nodes):
        return count_paths(dag, graph, nodes)

    def routes(self, dag, graph, nodes):
        return routes(dag, graph, nodes)


class _Buffers:
    """
    Settle-order output of a build in fixed-size chunks, and the table of layers.

    Chunks are never copied when the build grows; :meth:`to_csr` moves
    them into the CSR database one after the other.
    """

    def __init__(self, graph, ncost, vt, first):
        self.ct, self.vt, self.ncost = index_dtype(graph), vt, ncost
        self.chunks = []
        self.cell = self.vec = None
        self.base = 0
        self._new_chunk(max(_CHUNK_LABELS, first))
        self.layer_f1 = np.empty(1024, dtype=np.int64)
        self.layer_end = np.empty(1024, dtype=np.int64)

    def _new_chunk(self, size):
        # A chunk is rarely filled (a new one starts where the next layer might not fit):
        # pages of its own, taken as they are written.
        self.cell = mapped_empty(size, self.ct)
        self.vec = mapped_empty((self.ncost, size), self.vt)

    def grow(self, st):
        """Start a new chunk (the next layer needs ``st[NEED]`` slots) or grow the layers."""
        n, need = int(st[_k.LABELS]), int(st[_k.NEED])
        if n - self.base + need > len(self.cell):
            self.chunks.append((self.cell[:n - self.base], self.vec[:, :n - self.base],
                                self.base))
            self.base = n
            self._new_chunk(max(_CHUNK_LABELS, need))
        if int(st[_k.LAYERS]) >= len(self.layer_f1) - 1:
            self.layer_f1 = np.concatenate([self.layer_f1, np.empty_like(self.layer_f1)])
            self.layer_end = np.concatenate([self.layer_end, np.empty_like(self.layer_end)])

    def to_csr(self, graph, st):
        n, nl = int(st[_k.LABELS]), int(st[_k.LAYERS])
        chunks = self.chunks + [(self.cell[:n - self.base], self.vec[:, :n - self.base],
                                 self.base)]
        self.chunks, self.cell, self.vec = [], None, None
        top = max([int(self.layer_f1[nl - 1])] + [int(v.max()) for _, v, _ in chunks if v.size])
        counts = np.zeros(graph.height * graph.width + 1, dtype=np.int64)
        for cell, _, _ in chunks:
            _k.count_cells(cell, graph.flat_of_padded, counts)
        offsets = np.cumsum(counts)
        columns = np.empty((1 + self.ncost, n), dtype=storage_dtype(top))
        for row in range(len(columns)):
            fill = offsets[:-1].copy()
            li = 0
            for cell, vec, base in chunks:
                li = _k.scatter(cell, vec, base, self.layer_f1[:nl], self.layer_end[:nl], li,
                                graph.flat_of_padded, columns[row], row, fill)
        return offsets, columns


class _Queues:
    """
    FIFO queues of candidates, one per distinct step length (see _numba_kernels).

    ``arrays`` are the ``(nq, cap, ...)`` fields of the entries, ``cap`` a
    power of two; ``head``/``tail`` count the entries taken and pushed per
    queue, and ``run_f1``/``run_end`` (``r_head``/``r_tail``) the runs of
    entries sharing one f1.
    """

    def __init__(self, graph, fields, cap=1024, runs=64):
        #: Step length of each queue, and the queue of each move of the motion table.
        self.qstep = np.unique(graph.step).astype(np.int64)
        self.qof = np.searchsorted(self.qstep, graph.step).astype(np.int64)
        nq = len(self.qstep)
        self.arrays = [np.empty((nq, cap) + tuple(shape), dtype=dtype)
                       for dtype, shape in fields]
        self.head = np.zeros(nq, dtype=np.int64)
        self.tail = np.zeros(nq, dtype=np.int64)
        self.run_f1 = np.empty((nq, runs), dtype=np.int64)
        self.run_end = np.empty((nq, runs), dtype=np.int64)
        self.r_head = np.zeros(nq, dtype=np.int64)
        self.r_tail = np.zeros(nq, dtype=np.int64)

    @property
    def cap(self):
        return self.arrays[0].shape[1]

    def kernel_args(self):
        """Return the arrays the kernels take, in their order."""
        return (*self.arrays, self.head, self.tail, self.run_f1, self.run_end, self.r_head,
                self.r_tail)

    @staticmethod
    def _linearised(arrays, heads, tails, new_cap):
        """Return ``arrays`` copied into capacity ``new_cap``, each queue from slot 0."""
        cap = arrays[0].shape[1]
        grown = [np.empty((a.shape[0], new_cap) + a.shape[2:], dtype=a.dtype) for a in arrays]
        for q in range(len(heads)):
            idx = np.arange(heads[q], tails[q]) % cap
            for old, new in zip(arrays, grown):
                new[q, :len(idx)] = old[q, idx]
        return grown

    def grow(self, need):
        """Give every queue room for ``need`` entries and one more run, keeping the order."""
        if need > self.cap:
            new_cap = max(2 * self.cap, 1 << (int(need) - 1).bit_length())
            self.arrays = self._linearised(self.arrays, self.head, self.tail, new_cap)
            # Runs end at absolute entry counts: rebase them on the moved heads.
            self.run_end -= self.head[:, None]
            self.tail -= self.head
            self.head[:] = 0
        runs = self.run_f1.shape[1]
        if (self.r_tail - self.r_head + 1 > runs).any():
            self.run_f1, self.run_end = self._linearised(
                [self.run_f1, self.run_end], self.r_head, self.r_tail, 2 * runs)
            self.r_tail -= self.r_head
            self.r_head[:] = 0

    def seed(self, move, values):
        """Append entries to the queue of ``move`` (values: one array per field)."""
        q = self.qof[move]
        n = len(values[0])
        if self.tail[q] - self.head[q] + n > self.cap:
            self.grow(self.tail[q] - self.head[q] + n)
        idx = np.arange(self.tail[q], self.tail[q] + n) % self.cap
        for array, v in zip(self.arrays, values):
            array[q, idx] = v
        self.tail[q] += n

    def close_seed(self, f1):
        """Make the seeded entries of each queue one run, of f1 ``f1 + step``."""
        for q in range(len(self.qstep)):
            if self.tail[q] > self.head[q]:
                self.run_f1[q, 0] = f1 + self.qstep[q]
                self.run_end[q, 0] = self.tail[q]
                self.r_tail[q] = 1


def _drive(run, st, watch, grow):
    """
    Call a resumable build kernel until it is done.

    ``run(pause)`` runs the kernel; ``grow(code)`` enlarges what a GROW_*
    return asks for.  Every pause polls ``watch`` (cancel, progress,
    ``max_labels``), and so does the start, so that a cancel request is
    seen even by builds shorter than one pause.
    """
    watch.check(int(st[_k.LABELS]))
    while True:
        pause = max(1, min(_PAUSE_LABELS, watch.max_labels + 1 - int(st[_k.LABELS])))
        code = run(pause)
        if code not in (_k.DONE, _k.PAUSE):
            grow(code)
        else:
            watch.check(int(st[_k.LABELS]))
            if code == _k.DONE:
                return


# Rows per stripe of a two-objective build: at least this many, and enough for about
# _STRIPE_CELLS cells per stripe; threads get four stripes each or more.
_STRIPE_ROWS = 16
_STRIPE_CELLS = 4096
# Maps of fewer cells than this are built on one thread (starting threads costs more).
_THREADED_CELLS = 1 << 14
# Words (label or layer marker) per chunk of a stripe's stream: 32 KB of int32 pairs.
_CHUNK_WORDS = 1 << 12
# Bit of a stream word where a label's successor hint starts, in int32 and int64 words.
_HINT_SHIFT32, _HINT_SHIFT64 = 23, 40
# First capacities of the rings (entries per thread and kind) and of the layer table.
_RING_ENTRIES = 1 << 12
_LAYERS = 1 << 12


class _Stripes:
    """
    How a two-objective build cuts the map into stripes of rows, and which thread owns which.

    Stripe ``s`` holds rows ``s * rows`` up to the next stripe (the last one
    takes the rest, so none has fewer than ``rows`` rows unless the map does),
    and belongs to thread ``s % threads``.
    """

    def __init__(self, height, width, threads):
        rows = max(_STRIPE_ROWS, -(-_STRIPE_CELLS // max(width, 1)))
        threads = max(1, int(threads)) if height * width >= _THREADED_CELLS else 1
        if threads > 1:
            # Four stripes per thread or more, of two rows or more.
            rows = max(2, min(rows, height // (4 * threads)))
            threads = min(threads, height // (2 * rows))
        self.rows = rows if threads > 1 else min(rows, height)
        self.count = max(1, height // self.rows)
        self.threads = max(1, threads)
        self.height, self.width = height, width

    def bounds(self, s):
        """Return the first row of stripe ``s`` and the row after it."""
        return s * self.rows, (self.height if s == self.count - 1 else (s + 1) * self.rows)

    def codes(self):
        """Return ``stripe * 4 + ring`` per row (the ring of a row: inner, first or last)."""
        stripe = np.minimum(np.arange(self.height) // self.rows, self.count - 1)
        ring = np.full(self.height, _k.RING_INNER, dtype=np.int64)
        if self.threads > 1:
            first = np.r_[False, stripe[1:] != stripe[:-1]]
            last = np.r_[stripe[1:] != stripe[:-1], False]
            ring[first] = _k.RING_FIRST
            ring[last] = _k.RING_LAST
        return stripe * 4 + ring


class _Arena:
    """
    Chunks of stream words in one anonymous memory map, given back to the system as they go.

    The map reserves address space for the largest build the limits allow;
    only the pages written take memory.  ``words`` is its view, shape
    ``(chunks, _CHUNK_WORDS, 2)``.  :meth:`release` returns the pages of
    chunks already moved into the database (``madvise(MADV_DONTNEED)``; a
    no-op where the platform lacks it).
    """

    def __init__(self, chunks, dtype):
        self.dtype = np.dtype(dtype)
        self.chunk_bytes = _CHUNK_WORDS * 2 * self.dtype.itemsize
        while True:
            try:
                self._map = mmap.mmap(-1, chunks * self.chunk_bytes)
                break
            except (OSError, OverflowError, ValueError):
                if chunks <= 1024:
                    raise
                chunks //= 2
        if hasattr(mmap, 'MADV_HUGEPAGE'):
            # Huge pages where the system offers them: 512 times fewer page faults.
            self._map.madvise(mmap.MADV_HUGEPAGE)
        self.words = np.frombuffer(self._map, dtype=self.dtype).reshape(chunks, _CHUNK_WORDS, 2)

    @property
    def chunks(self):
        return self.words.shape[0]

    def grown(self, chunks, used):
        """Return a larger arena holding the first ``used`` chunks of this one (then closed)."""
        bigger = _Arena(chunks, self.dtype)
        bigger.words[:used] = self.words[:used]
        self.close()
        return bigger

    def release(self, chunks):
        """Give back the memory of ``chunks`` (chunk numbers); they must not be read again."""
        if not hasattr(self._map, 'madvise') or not len(chunks):
            return
        chunks = np.sort(chunks)
        breaks = np.flatnonzero(np.diff(chunks) != 1) + 1
        for run in np.split(chunks, breaks):
            self._map.madvise(mmap.MADV_DONTNEED, int(run[0]) * self.chunk_bytes,
                              len(run) * self.chunk_bytes)

    def close(self):
        self.words = None
        try:
            self._map.close()
        except BufferError:   # a view is still alive: the map goes with it
            pass


def _arena_chunks(watch, receiving, streams, word_bytes):
    """Return the chunks to reserve: room for the most labels ``watch`` allows, and markers."""
    labels = watch.max_labels
    if watch.max_bytes is not None:
        labels = min(labels, max(0, watch.max_bytes - watch.peak_bytes()) // word_bytes)
    # One layer past the limit, a marker per label at worst, a part-filled chunk per stream.
    words = 2 * (labels + receiving)
    chunks = words // _CHUNK_WORDS + 2 * streams + 2
    try:
        memory = os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES')
    except (AttributeError, OSError, ValueError):
        memory = 1 << 33
    return int(max(2 * streams + 2, min(chunks, memory // (_CHUNK_WORDS * 8))))


def _move_tables(graph, qstep):
    """
    Return ``(offs, obits, nmoves)``: per ring kind and step length, the offsets of its moves.

    Kinds (see ``bi_layers``): own inner rows (every move), own first rows
    (not up), own last rows (not down), the last rows of the thread above
    (down only), the first rows of the thread below (up only).  ``obits``
    is the successor-hint bit of each move's opposite: the move from the
    receiving cell back to the label that made it.
    """
    d_row, d_col, step = motion_steps(graph.straight, graph.diagonal)
    keep = (d_row == d_row, d_row >= 0, d_row <= 0, d_row == 1, d_row == -1)
    back = np.array([np.flatnonzero((d_row == -r) & (d_col == -c))[0]
                     for r, c in zip(d_row, d_col)])
    offs = np.zeros((5, len(qstep), 8), dtype=np.int64)
    obits = np.zeros((5, len(qstep), 8), dtype=np.uint8)
    nmoves = np.zeros((5, len(qstep)), dtype=np.int64)
    for kind, mask in enumerate(keep):
        for q, s in enumerate(qstep):
            moves = np.flatnonzero(mask & (step == s))
            offs[kind, q, :len(moves)] = graph.offset[moves]
            obits[kind, q, :len(moves)] = 1 << back[moves]
            nmoves[kind, q] = len(moves)
    return offs, obits, nmoves


def _run_threads(kernel, threads, args_of, bar):
    """
    Run ``kernel(*args_of(t))`` on ``threads`` threads (the calling one when there is one).

    An error in one thread sets the abort flag, so that the others leave their
    barrier, and is raised here; so is an interruption of the wait.
    """
    if threads == 1:
        kernel(*args_of(0))
        return
    errors = []

    def target(t):
        try:
            kernel(*args_of(t))
        except BaseException as exc:  # noqa: B902 - handed over to the caller
            errors.append(exc)
            bar[_k.BAR_ABORT] = 1

    workers = [threading.Thread(target=target, args=(t,), name=f'cellmap-build-{t}',
                                daemon=True) for t in range(threads)]
    for worker in workers:
        worker.start()
    try:
        for worker in workers:
            worker.join()
    except BaseException:
        bar[_k.BAR_ABORT] = 1
        for worker in workers:
            worker.join()
        raise
    if errors:
        raise errors[0]


#: Bytes of a cache line (64 on x86-64 and most ARM cores).
_CACHE_LINE = 64


def _line_aligned_zeros(shape, dtype=np.int64):
    """
    Return a zeroed array whose data starts on a cache line.

    The build's per-thread and per-stripe rows (``status``, ``bstate``: eight
    int64, one line each) are written by different threads at every label; a
    row that straddles two lines shares one with the next thread's row (false
    sharing), which cost some processes the whole gain of a second thread.
    """
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    raw = np.zeros(size + _CACHE_LINE, dtype=np.uint8)
    skip = (-raw.ctypes.data) % _CACHE_LINE
    return raw[skip:skip + size].view(dtype).reshape(shape)


def _build_bi(graph, watch, threads=1):
    """
    Build a two-objective database with ``bi_layers`` on ``threads`` threads.

    The working arrays are a few per cell and the rings of recent layers; the
    labels go to the stripes' streams (one word per label, and a marker per
    stripe and layer), then stripe by stripe into the CSR, each stream's
    memory given back once it is moved: the peak stays close to the size of
    the database.  ``watch`` counts all of it (see :class:`Watch`): the
    working arrays, the rings as they grow, the arena's words as it fills.
    """
    vt = working_dtype(graph)
    ct = index_dtype(graph)
    h, w = graph.height, graph.width
    stripes = _Stripes(h, w, threads)
    nthr, ns = stripes.threads, stripes.count
    codes = stripes.codes()
    # Receiving cells per thread and ring kind: a layer settles at most that many there.
    recv_rows = graph.receives.reshape(h + 2, w + 2)[1:-1].sum(axis=1)
    ncells = np.zeros((nthr, 3), dtype=np.int64)
    np.add.at(ncells, ((codes >> 2) % nthr, codes & 3), recv_rows)
    nrecv = int(recv_rows.sum())
    touched = max(1, int(ncells.sum(axis=1).max()))
    # A label's stream word holds its padded cell and, above _HINT_SHIFT32 bits (int32
    # words) or _HINT_SHIFT64 (int64), its successor hint: larger maps take int64 words.
    wt = np.promote_types(ct, vt)
    if wt == np.int32 and graph.size >= 1 << _HINT_SHIFT32:
        wt = np.dtype(np.int64)
    hshift = _HINT_SHIFT32 if wt == np.int32 else _HINT_SHIFT64
    word = 2 * wt.itemsize
    ci, vi = np.dtype(ct).itemsize, np.dtype(vt).itemsize
    ring_bytes = nthr * 3 * (ci + vi)
    watch.hold('working arrays', graph.size * 4 * vi + nthr * touched * ci)
    watch.hold('rings', ring_bytes * _RING_ENTRIES + (2 + 3 * nthr) * 8 * _LAYERS)
    watch.label_bytes = word
    # The assembly gives the arena's chunks back stripe by stripe as the columns fill.
    watch.plan_end(max(word, 8) + 1, keep=('inputs', 'index', 'arena markers'))
    # Working arrays (s), released before the CSR is assembled.
    s = {'info': np.zeros((graph.size, 4), dtype=vt)}
    info = s['info']
    info[:, _k.I_COST] = graph.cost[0]
    untouched = np.iinfo(vt).max
    info[:, _k.I_G2] = -1
    info[graph.receives, _k.I_G2] = untouched
    info.reshape(h + 2, w + 2, 4)[1:-1, 1:-1, _k.I_CODE] = codes[:, None]
    qstep = np.unique(graph.step).astype(np.int64)
    offs, obits, nmoves = _move_tables(graph, qstep)
    # The hint bits go above the stripe code in the info rows (see _numba_kernels.CODE_BITS).
    assert int(codes.max()) <= _k.CODE_MASK
    obits = (obits.astype(np.int64) << _k.CODE_BITS).astype(vt)
    arena = _Arena(_arena_chunks(watch, nrecv, ns, word), wt)
    s.update({
        'ctrl': _line_aligned_zeros(16),
        'bar': _line_aligned_zeros(24),
        'status': _line_aligned_zeros((nthr, 8)),
        'layer_f1': np.zeros(_LAYERS, dtype=np.int64),
        'layer_n': np.zeros(_LAYERS, dtype=np.int64),
        'ring_cell': np.empty((nthr, 3, _RING_ENTRIES), dtype=ct),
        'ring_f2': np.empty((nthr, 3, _RING_ENTRIES), dtype=vt),
        'rtail': np.zeros((nthr, 3), dtype=np.int64),
        'ring_end': np.zeros((nthr, 3, _LAYERS), dtype=np.int64),
        'touched': np.empty((nthr, touched), dtype=ct),
        'chunk_next': np.empty(arena.chunks, dtype=np.int64),
        'bstate': _line_aligned_zeros((ns, 8)),
        'alloc': _line_aligned_zeros(8),
    })
    ctrl = s['ctrl']
    s['bstate'][:, [_k.B_FIRST, _k.B_LAST, _k.B_LAYER]] = -1
    ctrl[_k.C_STOP] = _k.RUNNING
    ctrl[_k.C_STOP_AT] = np.iinfo(np.int64).max
    headroom = 2 * ns + 2

    def plan():
        _k.bi_plan(ctrl, qstep, s['layer_f1'], s['layer_n'], s['status'], s['rtail'],
                   s['ring_end'], s['ring_cell'].shape[2], ncells, nrecv, s['alloc'],
                   arena.chunks, headroom, _CHUNK_WORDS)

    _k.bi_seed(graph.goals.astype(np.int64), s['info'], s['ring_cell'], s['ring_f2'], s['rtail'],
               s['ring_end'], s['status'], arena.words, s['chunk_next'], s['bstate'],
               s['alloc'])
    plan()

    def arena_words():
        # The arena's pages in use beyond one word per label: markers, part-filled chunks.
        used = int(s['alloc'][0]) * _CHUNK_WORDS - int(ctrl[_k.C_LABELS])
        watch.held['arena markers'] = max(0, used) * word

    def args_of(t):
        return (t, s['info'], offs, obits, nmoves, qstep, ctrl, s['bar'], s['layer_f1'],
                s['layer_n'], s['status'], s['ring_cell'], s['ring_f2'], s['rtail'],
                s['ring_end'], ncells, nrecv, s['touched'], arena.words, hshift,
                s['chunk_next'], s['bstate'], s['alloc'], headroom)

    def run(pause):
        # The planned layer runs unless planning said DONE or asked for a larger buffer.
        if ctrl[_k.C_STOP] in (_k.RUNNING, _k.PAUSE):
            ctrl[_k.C_STOP_AT] = ctrl[_k.C_LABELS] + pause
            ctrl[_k.C_STOP] = _k.RUNNING
            _run_threads(_k.bi_layers, nthr, args_of, s['bar'])
        arena_words()
        return int(ctrl[_k.C_STOP])

    def grow(code):
        nonlocal arena
        if code == _k.GROW_LAYERS:
            for key in ('layer_f1', 'layer_n', 'ring_end'):
                old = s[key]
                s[key] = np.zeros(old.shape[:-1] + (2 * old.shape[-1],), dtype=old.dtype)
                s[key][..., :old.shape[-1]] = old
        elif code == _k.GROW_RING:
            cap = s['ring_cell'].shape[2]
            new_cap = max(2 * cap, 1 << (int(ctrl[_k.C_NEED]) - 1).bit_length())
            watch.grow('rings', new_cap, new_cap, ring_bytes, copied=cap * ring_bytes)
            for key in ('ring_cell', 'ring_f2'):
                s[key] = _regrown_ring(s[key], s['rtail'], new_cap)
        else:
            used = int(s['alloc'][0])
            chunks = max(2 * arena.chunks, int(ctrl[_k.C_NEED]))
            # The copy holds the used chunks twice.
            watch.grow('arena copy', used * arena.chunk_bytes, used * arena.chunk_bytes, 1)
            arena = arena.grown(chunks, used)
            watch.release('arena copy')
            chunk_next = np.empty(arena.chunks, dtype=np.int64)
            chunk_next[:used] = s['chunk_next'][:used]
            s['chunk_next'] = chunk_next
        ctrl[_k.C_STOP] = _k.RUNNING

    watch.reached = lambda cells: info[cells, _k.I_G2] != untouched
    try:
        _drive(run, ctrl, watch, grow)
        n, nl = int(ctrl[_k.C_LABELS]), int(ctrl[_k.C_NL])
        top = max(int(s['layer_f1'][nl - 1]), int(s['status'][:, _k.S_MAXF2].max()))
        dtype = storage_dtype(top)
        kept = (s['chunk_next'], s['bstate'], s['layer_f1'][:nl], int(s['alloc'][0]))
        watch.reached = None
        info = None
        s.clear()
        # Each thread holds one stripe in both forms; each label also gets its hint (a byte).
        col = 2 * np.dtype(dtype).itemsize
        watch.end(max(word, col) + 1,
                  stripes.threads * int(kept[1][:, _k.B_COUNT].max()) * col)
        return _assemble(stripes, graph, arena, hshift, *kept, n, dtype)
    finally:
        watch.reached = None
        arena.close()


def _regrown_ring(ring, rtail, new_cap):
    """Return ``ring`` (threads, kinds, cap) at capacity ``new_cap``, entries at their places."""
    cap = ring.shape[2]
    grown = np.empty(ring.shape[:2] + (new_cap,), dtype=ring.dtype)
    for t in range(ring.shape[0]):
        for k in range(ring.shape[1]):
            pos = np.arange(max(0, int(rtail[t, k]) - cap), int(rtail[t, k]))
            grown[t, k, pos & (new_cap - 1)] = ring[t, k, pos & (cap - 1)]
    return grown


def _assemble(stripes, graph, arena, hshift, chunk_next, bstate, layer_f1, used, n, dtype):
    """Move the stripes' streams into the CSR database (and hints), on the build's threads."""
    h, w = stripes.height, stripes.width
    offsets = np.empty(h * w + 1, dtype=np.int64)
    offsets[-1] = n
    columns = np.empty((2, n), dtype=dtype)
    succ = np.empty(n, dtype=np.uint8)
    base = np.concatenate([[0], np.cumsum(bstate[:, _k.B_COUNT])])
    widest = max(np.diff(stripes.bounds(i))[0] for i in range(stripes.count)) * w

    def assemble(t):
        fill = np.empty(widest, dtype=np.int64)
        chunks = np.empty(max(1, used), dtype=np.int64)
        for stripe in range(t, stripes.count, stripes.threads):
            r0, r1 = stripes.bounds(stripe)
            nch = _k.bi_assemble(arena.words, hshift, chunk_next, bstate[stripe], layer_f1,
                                 graph.flat_of_padded, r0 * w, r1 * w, base[stripe], offsets,
                                 columns, succ, fill, chunks)
            arena.release(chunks[:nch])

    _run_threads(assemble, stripes.threads, lambda t: (t,), np.zeros(24, dtype=np.int64))
    return offsets, columns, succ


# First capacities of a multi-objective build: labels of its working store of recent layers,
# and rows of its pool of fronts (at least 16 per free cell).
_STORE_LABELS = 1 << 16
_POOL_ROWS = 1 << 16


def _build_multi(graph, watch):
    """
    Build a database of three or more objectives with ``multi_run`` (one thread).

    ``watch`` counts the per-cell arrays and the working store, the pool of
    fronts as it fills, and per label its output (cell and cost values) and,
    in the last step, its place in the database beside it.
    """
    ncost = graph.cost.shape[0]
    n_free = int(graph.free.sum())
    vt = working_dtype(graph)
    ct = index_dtype(graph)
    vi, ci = np.dtype(vt).itemsize, np.dtype(ct).itemsize
    goals = graph.goals
    store = max(_STORE_LABELS, len(goals))
    # Per padded cell: the costs (vt), slot and the fronts' start, size and capacity.
    watch.hold('working arrays', graph.size * (ncost * vi + 4 * 8)
               + store * (ci + ncost * vi))
    watch.label_bytes = ci + ncost * vi
    # The last step writes every label's place in the database while the output lives,
    # with a count and a fill position per cell.
    watch.plan_end(ci + ncost * vi + (1 + ncost) * 4, 16 * (graph.height * graph.width + 1))
    cost = graph.cost.astype(vt)
    buffers = _Buffers(graph, ncost, vt, len(goals))
    buffers.cell[:len(goals)] = goals
    buffers.vec[:, :len(goals)] = cost[:, goals]
    buffers.layer_f1[0], buffers.layer_end[0] = 0, len(goals)
    # Moves by step length (as _Queues); the goals' labels are layer 0 of the working store.
    qstep = np.unique(graph.step).astype(np.int64)
    qof = np.searchsorted(qstep, graph.step).astype(np.int64)
    w = {
        'src_head': np.zeros(len(qstep), dtype=np.int64),
        'w_cell': np.empty(store, dtype=ct),
        'w_vec': np.empty((ncost, store), dtype=vt),
        'slot': np.full(graph.size, -1, dtype=np.int64),
        'f_start': np.zeros(graph.size, dtype=np.int64),
        'f_size': np.zeros(graph.size, dtype=np.int64),
        'f_cap': np.zeros(graph.size, dtype=np.int64),
        # Only the rows the fronts use are touched.
        'pool': mapped_empty((max(_POOL_ROWS, 16 * n_free), ncost), vt),
        'pool_used': np.zeros(1, dtype=np.int64),
    }
    w['w_cell'][:len(goals)] = goals
    w['w_vec'][:, :len(goals)] = cost[:, goals]
    st = np.array([len(goals), 1, 0, 0, 0], dtype=np.int64)
    offset = graph.offset.astype(np.int64)
    row_bytes = ncost * vi

    def run(pause):
        b = buffers
        code = _k.multi_run(st, cost, offset, qof, qstep, graph.receives, w['src_head'],
                            w['w_cell'], w['w_vec'], w['slot'], w['f_start'], w['f_size'],
                            w['f_cap'], w['pool'], w['pool_used'], b.cell, b.vec, b.base,
                            b.layer_f1, b.layer_end, pause)
        watch.held['fronts'] = int(w['pool_used'][0]) * row_bytes
        return code

    def grow(code):
        if code == _k.GROW_RING:
            # The working store of recent layers: keep its first n - WBASE labels.
            used = int(st[_k.LABELS] - st[_k.WBASE])
            old_size = len(w['w_cell'])
            size = watch.grow('working store', int(st[_k.NEED]),
                              max(2 * old_size, int(st[_k.NEED])), ci + ncost * vi,
                              copied=old_size * (ci + ncost * vi))
            for key in ('w_cell', 'w_vec'):
                old = w[key]
                w[key] = np.empty(old.shape[:-1] + (size,), dtype=old.dtype)
                w[key][..., :used] = old[..., :used]
            return
        if code == _k.GROW_OUT:
            buffers.grow(st)
            return
        pool = w['pool']
        used = int(w['pool_used'][0])
        watch.grow('copy of the fronts', used * row_bytes, used * row_bytes, 1)
        bigger = mapped_empty((max(2 * len(pool), int(st[_k.NEED])), ncost), vt)
        bigger[:used] = pool[:used]
        w['pool'] = bigger
        watch.release('copy of the fronts')

    watch.reached = lambda cells: w['f_size'][cells] > 0
    try:
        _drive(run, st, watch, grow)
    finally:
        watch.reached = None
    w.clear()
    watch.end()
    watch.check(int(st[_k.LABELS]))
    return buffers.to_csr(graph, st)


def _walk(offsets, columns, successors, graph, root_ids, root_cells):
    """
    Return ``(dag, covered)``: the DAG below the roots in the walk's own order, and its cells.

    The nodes of ``dag`` are in a topological order (the order the walk met
    them, see ``dag_run``), not in the canonical one of :class:`~.common.Dag`;
    its ``node_f1`` is None.  ``covered`` is bool over the padded cells.
    """
    order = np.argsort(-columns[0, root_ids].astype(np.int64), kind='stable')
    rid = root_ids[order].astype(np.int64)
    rcell = root_cells[order].astype(np.int64)
    # Node, label and edge indices in int32 whenever every edge index fits (a label is at
    # most one node, with at most 8 edges): half the memory traffic of int64.
    n_labels = columns.shape[1]
    it = np.int32 if 8 * (n_labels + 1) < 2 ** 31 else np.int64
    queues = _Queues(graph, [(it, ())] * 3, cap=1024)
    # Room for a DAG of a quarter of the labels: np.empty only reserves it, and pages are
    # touched as nodes come (growing copies everything, and a large DAG would grow often).
    nodes = max(1 << 14, n_labels // 4)
    node_id = np.empty(nodes, dtype=it)
    node_cell = np.empty(nodes, dtype=it if graph.size < 2 ** 31 else np.int64)
    # The chain of nodes sharing a cell and an f1: three or more objectives only.
    node_chain = np.empty(nodes if columns.shape[0] > 2 else 1, dtype=it)
    edge_start = np.empty(nodes + 1, dtype=it)
    edge_dst = np.empty(2 * nodes, dtype=it)
    root_local = np.empty(len(rid), dtype=np.int64)
    # Per padded cell: the f1 of its last node (-1: none yet) and that node.
    stamp = np.full(graph.size, -1, dtype=columns.dtype)
    node_at = np.empty(graph.size, dtype=it)
    covered = np.zeros(graph.size, dtype=bool)
    tcost = np.empty(graph.cost.shape[0], dtype=np.int64)
    st = np.zeros(6, dtype=np.int64)
    offset, step = graph.offset.astype(np.int64), graph.step.astype(np.int64)
    while True:
        code = _k.dag_run(st, offsets, columns, successors, graph.cost, offset, step,
                          queues.qof, queues.qstep, graph.flat_of_padded, rid, rcell,
                          *queues.kernel_args(), stamp, node_at, node_id, node_cell,
                          node_chain, edge_start, edge_dst, root_local, tcost, covered)
        if code == _k.GROW_RING:
            queues.grow(st[_k.Q_NEED_RING])
        elif code == _k.BAD_HINT:
            raise CorruptDatabase(ASTRAY)
        elif code == _k.GROW_OUT:
            nodes = max(2 * len(node_cell), int(st[_k.Q_NEED_NODES]))
            node_id = _resized(node_id, nodes)
            node_cell = _resized(node_cell, nodes)
            if len(node_chain) > 1:
                node_chain = _resized(node_chain, nodes)
            edge_start = _resized(edge_start, nodes + 1)
            edge_dst = _resized(edge_dst, max(2 * len(edge_dst), int(st[_k.Q_NEED_EDGES])))
        else:
            break
    nn, ne = int(st[_k.Q_NODES]), int(st[_k.Q_EDGES])
    unsorted = np.empty_like(root_local)
    unsorted[order] = root_local
    dag = Dag(node_id[:nn], None, node_cell[:nn], edge_start[:nn + 1], edge_dst[:ne], unsorted)
    return dag, covered


def explore(offsets, columns, successors, graph, root_ids, root_cells):
    """Return the :class:`~.common.Dag` of optimal labels below the roots (compiled walk)."""
    dag, _ = _walk(offsets, columns, successors, graph, root_ids, root_cells)
    return canonical(dag, columns)


def canonical(dag, columns):
    """Return ``dag`` renumbered in the canonical order: decreasing f1, then label id."""
    f1 = columns[0, dag.node_ids].astype(np.int64)
    order = np.lexsort((dag.node_ids, -f1))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    degree = np.diff(dag.edge_start)[order]
    edge_start = np.zeros(len(order) + 1, dtype=np.int64)
    np.cumsum(degree, out=edge_start[1:])
    # The edges of each node, moved as one block (motion order kept).
    src_start = np.repeat(dag.edge_start[:-1][order] - edge_start[:-1], degree)
    edge_dst = rank[dag.edge_dst[np.arange(len(dag.edge_dst)) + src_start]]
    return Dag(dag.node_ids[order].astype(np.int64), f1[order],
               dag.node_cells[order].astype(np.int64), edge_start, edge_dst.astype(np.int64),
               rank[dag.root_nodes])


def answer(engine, offsets, columns, successors, graph, root_ids, root_cells, counts,
           route_roots, coverage):
    """
    Answer what is asked of a query in one walk of the DAG (see Engine.answer).

    Routes never need the DAG: the hint walk (:func:`label_routes`) follows
    the first successor from each root, the first edge of the DAG, and
    shares the rest of routes that meet (faster than following the first
    edges of a DAG walked anyway: its nodes of one route lie far apart).
    """
    got_routes = None
    if route_roots is not None:
        lead = np.asarray(route_roots, dtype=np.int64)
        got_routes = label_routes(offsets, columns, successors, graph, root_ids[lead],
                                  root_cells[lead])
    if not counts and not coverage:
        return Answer(None, got_routes, None)
    dag, covered = _walk(offsets, columns, successors, graph, root_ids, root_cells)
    got_counts = engine.count(dag, graph, dag.root_nodes) if counts else None
    cover = None
    if coverage:
        cover = covered.reshape(graph.height + 2, graph.padded_width)[1:-1, 1:-1].copy()
    return Answer(got_counts, got_routes, cover)


def count_paths(dag, graph, nodes):
    """
    Return the exact path counts of ``nodes`` (Python ints).

    The kernel counts every node in uint64 limbs, as many as each count
    uses, and hands out only the limbs of ``nodes``, which alone become
    Python integers.
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    asked, slot = np.unique(nodes, return_inverse=True)
    want = np.full(dag.num_nodes, -1, dtype=np.int32)
    want[asked] = np.arange(len(asked))
    start, limbs, used = _k.count_paths(dag.node_cells, graph.is_goal, dag.edge_start,
                                        dag.edge_dst, want, len(asked))
    counts = [limbs_to_int(limbs[a:a + u]) for a, u in zip(start.tolist(), used.tolist())]
    return [counts[k] for k in slot.tolist()]


def _resized(a, size):
    b = np.empty(size, dtype=a.dtype)
    b[:len(a)] = a
    return b


def routes(dag, graph, nodes):
    """Return, from each of ``nodes``, the route along first edges as (L, 2) cells."""
    cells, ends = _k.walk(dag.edge_start, dag.edge_dst, dag.node_cells,
                          np.asarray(nodes, dtype=np.int64))
    flat = graph.flat_of_padded[cells]
    rc = np.stack(np.divmod(flat.astype(np.int64), graph.width), axis=1)
    return _split(rc, ends)


def _split(cells, ends):
    """Return the routes ``cells[ends[r - 1]:ends[r]]`` (views; np.split is slower)."""
    ends = ends.tolist()
    return [cells[a:b] for a, b in zip([0] + ends[:-1], ends)]


def label_routes(offsets, columns, successors, graph, root_ids, root_cells):
    """Return the route along first successors from each root label, as (L, 2) cells."""
    root_ids = np.asarray(root_ids, dtype=np.int64)
    root_cells = np.asarray(root_cells, dtype=np.int64)
    if len(root_ids) == 0:
        return []
    # A route of length f1 makes at most f1 // (shortest step) moves, and visits each free
    # cell once at most: room for all of them (np.empty only reserves it).  Routes that meet
    # share their rest, so the memo of walked labels holds far fewer; it starts at one slot
    # per cell of that bound.
    f1 = columns[0, root_ids].astype(np.int64)
    longest = np.minimum(f1 // int(graph.step.min()) + 1, np.count_nonzero(graph.free))
    base = np.zeros(len(longest) + 1, dtype=np.int64)
    np.cumsum(longest, out=base[1:])
    cap = int(base[-1])
    hbits = max(4, (cap - 1).bit_length())
    it = np.int32 if max(cap, columns.shape[1] + 1) < 2 ** 31 else np.int64
    offset, step = graph.offset.astype(np.int64), graph.step.astype(np.int64)
    st = np.zeros(1, dtype=np.int64)
    while True:
        hkey = np.zeros(1 << hbits, dtype=it)
        hpos = np.empty(1 << hbits, dtype=it)
        hroute = np.empty(1 << hbits, dtype=np.int32)
        st[0] = 0
        cells, ends = _k.route_walk(st, offsets, columns, successors, graph.cost, offset, step,
                                    FIRST_MOVE, graph.padded_width, graph.flat_of_padded,
                                    root_ids, root_cells, base, hkey, hpos, hroute, hbits)
        if st[0] == 0:
            return _split(cells, ends)
        if st[0] == 2:
            raise CorruptDatabase(ASTRAY)
        hbits += 1


def successors(offsets, columns, graph, cells=None, out=None):
    """Return the successor hints of the labels of flat ``cells`` (see Engine.successors)."""
    if out is None:
        out = np.zeros(columns.shape[1], dtype=np.uint8)
    if cells is None:
        cells = np.arange(graph.height * graph.width)
    padded = graph.to_padded(np.unique(np.asarray(cells, dtype=np.int64)))
    _k.successor_bits(offsets, columns, graph.free, graph.is_goal, graph.cost,
                      graph.offset.astype(np.int64), graph.step.astype(np.int64),
                      graph.flat_of_padded, padded, out)
    return out


def warmup():
    """
    Compile every kernel on a tiny grid; return the seconds it took (0.0 without numba).

    With numba's on-disk cache this is fast after the first run on a machine.
    """
    if not AVAILABLE:
        return 0.0
    t0 = time.perf_counter()
    engine = CompiledEngine()
    free = np.ones((4, 5), dtype=bool)
    layer = np.arange(20).reshape(4, 5) % 3
    for costs in (layer, np.stack([layer, np.arange(20).reshape(4, 5) % 2])):
        # Both working dtypes (int32, int64) and both storage dtypes.
        for big in (1, 2 ** 33):
            graph = GridGraph(validate_problem(free, costs * big, [(0, 4)]))
            engine.reachable(graph)
            offsets, columns, succ = engine.build(graph, Watch(10 ** 6))
            engine.successors(offsets, columns, graph, [0, 1])
            starts = np.array([3 * 5, 2 * 5])
            ids = np.concatenate([np.arange(offsets[s], offsets[s + 1]) for s in starts])
            cells = graph.to_padded(np.searchsorted(offsets, ids, side='right') - 1)
            dag = engine.explore(offsets, columns, succ, graph, ids, cells)
            engine.count(dag, graph, dag.root_nodes)
            engine.routes(dag, graph, dag.root_nodes)
            for parts in ({'counts': True, 'coverage': True}, {'route_roots': [0]}):
                engine.answer(offsets, columns, succ, graph, ids, cells, **parts)
    return time.perf_counter() - t0
