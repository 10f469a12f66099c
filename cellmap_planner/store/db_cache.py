"""
A size-bounded directory of saved Pareto databases, one file per fingerprint.

A database is saved under a name made from its fingerprint (a digest of the
map, the cost layers, the goal cells and the step lengths:
:func:`cellmap_planner.database_fingerprint`), so that a process started
again with the same inputs finds it without building.  What is read back is
checked by :meth:`ParetoDatabase.load`: a file whose stored fingerprint
differs (stale) or whose arrays do not match their digest (truncated,
corrupted) is reported, removed and never used.

The directory never holds more than ``max_bytes`` of cache files: before a
save, the least recently used files (the modification time, refreshed on
every hit) are removed until the new file fits, and again after it, should
the estimate have been short.  Files are written atomically (a temporary
file, then a rename); temporary files left by a process that died while
saving are removed once they are older than :data:`TEMP_MAX_AGE`.  Files
whose names are not cache file names are neither counted nor touched.

Only numpy and the standard library are used; the ROS node is one user.
"""

from dataclasses import dataclass
import os
import re
import time

from .storage import is_temp_name
from ..database import ParetoDatabase
from ..errors import DatabaseFileError, DatabaseTooLarge, InvalidParameter

__all__ = ['CacheLookup', 'CacheStore', 'DatabaseCache', 'TEMP_MAX_AGE', 'cache_file_name',
           'estimate_file_bytes']

_PREFIX = 'pareto-'
_SUFFIX = '.npz'
_NAME = re.compile(r'^pareto-([0-9a-f]{64})\.npz$')
#: Seconds after which a temporary file is taken for the leftover of a crashed save.
TEMP_MAX_AGE = 600.0
# Bytes added to the array sizes when a file size is estimated: zip and .npy headers
# (about 250 bytes for each of the 11 arrays) and the text fields (about 600 bytes).
_FILE_OVERHEAD = 8192


def cache_file_name(fingerprint):
    """
    Return the file name of the database with ``fingerprint`` (64 hex digits).

    Raises
    ------
    InvalidParameter
        If ``fingerprint`` is not 64 lower-case hex digits (so that no name
        ever leaves the cache directory).

    """
    if not isinstance(fingerprint, str) or not re.fullmatch(r'[0-9a-f]{64}', fingerprint):
        raise InvalidParameter(f'fingerprint: expected 64 lower-case hex digits, got '
                               f'{fingerprint!r}')
    return f'{_PREFIX}{fingerprint}{_SUFFIX}'


@dataclass(frozen=True)
class CacheLookup:
    """
    The outcome of :meth:`DatabaseCache.load`.

    Attributes
    ----------
    database : ParetoDatabase or None
        The database read, or None (no file, or a file that was rejected).
    path : str
        The file looked at.
    seconds : float
        Wall-clock time of the lookup (reading and checking the file) [s].
    rejected : DatabaseFileError or None
        Why a file that was there could not be used (``StaleDatabase``,
        ``CorruptDatabase`` or an unreadable file); such a file is removed.

    """

    database: object
    path: str
    seconds: float
    rejected: object = None


@dataclass(frozen=True)
class CacheStore:
    """
    The outcome of :meth:`DatabaseCache.store`.

    Attributes
    ----------
    path : str or None
        The file written, or None when the database alone is larger than the bound.
    nbytes : int
        Size of the file written (0 when nothing was written) [bytes].
    evicted : tuple of str
        Files removed to keep the directory within its bound.
    seconds : float
        Wall-clock time of the save and the evictions [s].

    """

    path: object
    nbytes: int
    evicted: tuple
    seconds: float


class DatabaseCache:
    """
    A directory of saved databases, at most ``max_bytes`` of them.

    Parameters
    ----------
    directory : str or os.PathLike
        Where the files go; created when missing.
    max_bytes : int
        Bound on the total size of the cache files [bytes].
    kernel : str
        Query engine of the databases read (``'auto'``, ``'numba'``, ``'numpy'``).

    Raises
    ------
    InvalidParameter
        For an empty directory name or a ``max_bytes`` that is not a positive integer.
    DatabaseFileError
        If the directory cannot be created.

    """

    def __init__(self, directory, max_bytes, kernel='auto'):
        try:
            directory = os.fspath(directory)
        except TypeError:
            raise InvalidParameter(f'directory: expected a path, got {directory!r}') from None
        if not directory:
            raise InvalidParameter("directory: expected a path, got ''")
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
            raise InvalidParameter(f'max_bytes: expected a positive integer, got '
                                   f'{max_bytes!r}')
        self.directory = os.path.abspath(directory)
        self.max_bytes = max_bytes
        self.kernel = kernel
        try:
            os.makedirs(self.directory, exist_ok=True)
        except OSError as exc:
            raise DatabaseFileError(f'{self.directory}: cannot create the database cache '
                                    f'directory ({exc.strerror or exc})') from None
        if not os.path.isdir(self.directory):
            raise DatabaseFileError(f'{self.directory}: not a directory')

    # -- lookups -----------------------------------------------------------------------

    def path(self, fingerprint):
        """Return the path of the file of ``fingerprint``."""
        return os.path.join(self.directory, cache_file_name(fingerprint))

    def load(self, fingerprint, max_labels=None, max_bytes=None):
        """
        Return a :class:`CacheLookup` for the database of ``fingerprint``.

        A file that exists but cannot be used (built for other inputs,
        truncated, corrupted, unreadable) is removed and reported in
        ``rejected``.

        Raises
        ------
        DatabaseTooLarge
            If the file's database holds more than ``max_labels`` labels, or
            the file is larger than ``max_bytes`` (a memory budget: it is not
            read then).  The file is kept: a process with a higher limit may
            use it.

        """
        path = self.path(fingerprint)
        t0 = time.perf_counter()
        if not os.path.isfile(path):
            return CacheLookup(None, path, time.perf_counter() - t0)
        size = os.path.getsize(path)
        if max_bytes is not None and size > max_bytes:
            raise DatabaseTooLarge(f'{path}: the saved database takes {size / 2 ** 20:.1f} MB, '
                                   f'over max_bytes={max_bytes} ({max_bytes / 2 ** 20:.1f} MB)',
                                   max_labels=max_labels, max_bytes=max_bytes,
                                   estimated_bytes=size)
        try:
            db = ParetoDatabase.load(path, fingerprint=fingerprint, kernel=self.kernel)
        except DatabaseFileError as exc:
            self._remove(path)
            return CacheLookup(None, path, time.perf_counter() - t0, exc)
        if max_labels is not None and db.num_labels > max_labels:
            raise DatabaseTooLarge(f'{path}: the saved database holds {db.num_labels} labels, '
                                   f'over max_labels={max_labels}', labels=db.num_labels,
                                   max_labels=max_labels)
        try:
            os.utime(path)      # most recently used
        except OSError:
            pass
        return CacheLookup(db, path, time.perf_counter() - t0)

    # -- saving ------------------------------------------------------------------------

    def store(self, db):
        """
        Save ``db`` under its fingerprint; return a :class:`CacheStore`.

        Older files are evicted first so that the new one fits within
        ``max_bytes``; a database that alone would not fit is not saved.

        Raises
        ------
        DatabaseFileError
            If the file cannot be written (disk full, no permission).

        """
        t0 = time.perf_counter()
        path = self.path(db.fingerprint)
        need = estimate_file_bytes(db)
        if need > self.max_bytes:
            return CacheStore(None, 0, tuple(self.evict(keep=path)), time.perf_counter() - t0)
        evicted = self.evict(reserve=need, keep=path)
        try:
            db.save(path)
            nbytes = os.path.getsize(path)
        except (OSError, DatabaseFileError) as exc:
            raise DatabaseFileError(f'{path}: cannot save the database '
                                    f'({getattr(exc, "strerror", None) or exc})') from None
        evicted += self.evict(keep=path)
        return CacheStore(path, nbytes, tuple(evicted), time.perf_counter() - t0)

    # -- the directory -----------------------------------------------------------------

    def entries(self):
        """
        Return the cache files as ``(path, bytes, mtime)``, least recently used first.

        Temporary files of saves in progress (or of crashed ones) are included:
        they count towards the bound.
        """
        out = []
        try:
            names = os.listdir(self.directory)
        except OSError:
            return out
        for name in names:
            if not (_NAME.match(name) or is_temp_name(name)):
                continue
            path = os.path.join(self.directory, name)
            try:
                st = os.stat(path)
            except OSError:
                continue        # removed meanwhile (another process sharing the directory)
            out.append((path, st.st_size, st.st_mtime))
        out.sort(key=lambda e: (e[2], e[0]))
        return out

    def total_bytes(self):
        """Return the size of all cache files [bytes]."""
        return sum(size for _, size, _ in self.entries())

    def evict(self, reserve=0, keep=None):
        """
        Remove files until the cache plus ``reserve`` bytes fits within ``max_bytes``.

        Temporary files older than :data:`TEMP_MAX_AGE` go first, then the
        least recently used files; ``keep`` (a path) is never removed.
        Returns the paths removed.
        """
        removed = []
        now = time.time()
        entries = []
        for path, size, mtime in self.entries():
            if is_temp_name(os.path.basename(path)) and now - mtime > TEMP_MAX_AGE:
                if self._remove(path):
                    removed.append(path)
                continue
            entries.append((path, size, mtime))
        total = sum(size for _, size, _ in entries)
        for path, size, _ in entries:
            if total + reserve <= self.max_bytes:
                break
            if path == keep or is_temp_name(os.path.basename(path)):
                continue        # a save in progress is not ours to remove
            if self._remove(path):
                removed.append(path)
            total -= size
        return removed

    @staticmethod
    def _remove(path):
        try:
            os.unlink(path)
            return True
        except OSError:     # gone already, or not ours to remove
            return False


def estimate_file_bytes(db):
    """Return an upper estimate of the size of ``db``'s saved file [bytes]."""
    h, w = db.shape
    cells = h * w
    goals = len(db.goals)
    # free (bool), costs (int64 K x H x W), goals (int64), offsets, columns and hints
    # (db.nbytes).
    return int(cells + 8 * cells * (db.num_objectives - 1) + 8 * goals + db.nbytes
               + _FILE_OVERHEAD)
