"""
Database files: atomic, digested, fingerprinted save and load of the CSR label store.

A file is a numpy ``.npz`` archive holding the inputs (map, costs, goals,
step lengths) with their fingerprint, the label store (``offsets``,
``columns``), the build method and time, and a SHA-256 digest of all of
them.  An exact database also holds its successor hints (``successors``,
:mod:`cellmap_planner.engine.successors`); an approximate one
(``epsilon > 0``) holds ``epsilon`` and ``visible`` and ``moves`` instead,
unless its labels are the exact ones (an epsilon too small to pay: then its
successor hints); its fingerprint includes ``epsilon``; a file without
``epsilon`` is an exact database (epsilon 0).  :func:`read_database` refuses
what no build produces: a stale file (another fingerprint than asked for, or
an earlier format: 1, before the successor hints, or 2, before the fingerprint by blocks) with
:class:`~cellmap_planner.errors.StaleDatabase`, a truncated, damaged or
foreign one with :class:`~cellmap_planner.errors.CorruptDatabase`.
:meth:`cellmap_planner.ParetoDatabase.save` and
:meth:`~cellmap_planner.ParetoDatabase.load` are the public API.
"""

from dataclasses import dataclass
import hashlib
import io
import os
import tempfile

import numpy as np

from ..engine import METHODS
from ..engine.approx import GOAL_MOVE
from ..engine.common import lex_less
from ..errors import CorruptDatabase, DatabaseFileError, PlannerError, StaleDatabase
from ..grid import Problem, validate_problem

__all__ = ['FORMAT_VERSION', 'StoredDatabase', 'TEMP_PREFIX', 'TEMP_SUFFIX', 'file_digest',
           'is_temp_name', 'read_database', 'write_database']

#: Version of the file layout this module writes and reads (2: with the successor hints;
#: 3: the fingerprint digests blocks of rows, :meth:`cellmap_planner.grid.Problem.fingerprint`).
FORMAT_VERSION = 3
_FILE_KEYS = ('format', 'fingerprint', 'free', 'costs', 'goals', 'steps', 'offsets',
              'columns', 'method', 'build_seconds')
# The extra keys of an approximate database.
_APPROX_KEYS = ('epsilon', 'visible', 'moves')
#: Name of the temporary file a save writes next to its target before the rename:
#: ``TEMP_PREFIX + <random> + TEMP_SUFFIX`` (:func:`is_temp_name`).
TEMP_PREFIX = '.tmp-'
TEMP_SUFFIX = '.npz'


def is_temp_name(name):
    """Return True when the file name ``name`` is that of a save's temporary file."""
    return (len(name) >= len(TEMP_PREFIX) + len(TEMP_SUFFIX) and name.startswith(TEMP_PREFIX)
            and name.endswith(TEMP_SUFFIX))


@dataclass(frozen=True, eq=False)
class StoredDatabase:
    """What a database file holds, checked: the inputs and the label store."""

    problem: Problem
    offsets: np.ndarray
    columns: np.ndarray
    method: str
    build_seconds: float
    epsilon: float = 0.0
    visible: np.ndarray = None
    moves: np.ndarray = None
    successors: np.ndarray = None


def write_database(path, problem, offsets, columns, *, method, build_seconds, epsilon=0.0,
                   visible=None, moves=None, successors=None):
    """
    Write a database to ``path`` (a numpy ``.npz`` archive, written atomically).

    The file holds the map, costs, goals and parameters with their
    fingerprint, and a digest of its arrays; the successor hints of exact
    labels; with ``epsilon > 0`` ``epsilon`` and, unless its labels are the
    exact ones (``moves`` None), ``visible`` and ``moves`` instead of hints.
    """
    fingerprint = problem.fingerprint(epsilon)
    arrays = {
        'format': np.array(FORMAT_VERSION), 'fingerprint': np.array(fingerprint),
        'free': problem.free, 'costs': problem.costs, 'goals': problem.goals,
        'steps': np.array([problem.straight, problem.diagonal]), 'offsets': offsets,
        'columns': columns, 'method': np.array(method),
        'build_seconds': np.array(float(build_seconds)),
    }
    if epsilon > 0:
        arrays['epsilon'] = np.array(float(epsilon))
    if moves is not None:
        arrays.update({'visible': visible, 'moves': moves})
    else:
        arrays['successors'] = successors
    path = _file_path(path)
    buf = io.BytesIO()
    np.savez(buf, digest=np.array(file_digest(arrays)), **arrays)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=TEMP_PREFIX, suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise DatabaseFileError(f'{path}: cannot write the database ({exc})') from None
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(buf.getbuffer())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise DatabaseFileError(f'{path}: cannot write the database ({exc})') from None
        raise


def read_database(path, fingerprint=None):
    """
    Read and check a file written by :func:`write_database`; return a StoredDatabase.

    Raises
    ------
    StaleDatabase
        If ``fingerprint`` is given and the file was built for other inputs.
    CorruptDatabase
        If the file is truncated, damaged or not a database.
    DatabaseFileError
        If the file does not exist or cannot be read.

    """
    path = _file_path(path)
    if not os.path.isfile(path):
        raise DatabaseFileError(f'{path}: no such database file')
    try:
        # Opened here, not by np.load, so that a damaged file is closed at once.
        stream = open(path, 'rb')
    except OSError as exc:
        raise DatabaseFileError(f'{path}: cannot read the database ({exc})') from None
    try:
        with stream, np.load(stream, allow_pickle=False) as archive:
            data = {k: archive[k] for k in archive.files}
    except Exception as exc:  # zipfile, zlib, numpy and seek errors of a damaged file
        raise CorruptDatabase(f'{path}: not a readable database file '
                              f'({type(exc).__name__}: {exc})') from None
    missing = [k for k in _FILE_KEYS + ('digest',) if k not in data]
    if missing:
        raise CorruptDatabase(f'{path}: not a database file (missing {", ".join(missing)})')
    if data['format'].shape == () and data['format'].dtype.kind in 'iu' \
            and 0 < int(data['format']) < FORMAT_VERSION:
        raise StaleDatabase(f'{path}: database format {int(data["format"])}, written before '
                            f'format {FORMAT_VERSION} (successor hints since 2, the fingerprint '
                            'by blocks of rows since 3); rebuild it')
    if data['format'].shape != () or int(data['format']) != FORMAT_VERSION:
        raise CorruptDatabase(f'{path}: database format {data["format"]!r}, '
                              f'this version reads format {FORMAT_VERSION}')
    digest = data.pop('digest')
    if str(digest) != file_digest(data):
        raise CorruptDatabase(f'{path}: the arrays do not match their digest')
    stored = str(data['fingerprint'])
    if fingerprint is not None and str(fingerprint) != stored:
        raise StaleDatabase(f'{path}: built for other inputs (fingerprint {stored[:12]}..., '
                            f'expected {str(fingerprint)[:12]}...)')
    try:
        free = data['free']
        goals = np.stack(np.divmod(data['goals'], free.shape[1]), axis=1)
        straight, diagonal = (int(s) for s in data['steps'])
        problem = validate_problem(free, data['costs'], goals, straight, diagonal)
    except (PlannerError, ValueError, TypeError, IndexError) as exc:
        raise CorruptDatabase(f'{path}: invalid inputs stored ({exc})') from None
    epsilon = _stored_epsilon(path, data)
    if problem.fingerprint(epsilon) != stored:
        raise CorruptDatabase(f'{path}: the stored inputs do not match their fingerprint')
    offsets, columns = data['offsets'], data['columns']
    method, seconds = data['method'], data['build_seconds']
    # Only the engine's own forms: int64 offsets, int32/int64 labels, a known method.
    if (offsets.dtype != np.int64 or columns.dtype not in (np.int32, np.int64)
            or method.dtype.kind != 'U' or method.shape != () or str(method) not in METHODS
            or seconds.dtype.kind != 'f' or seconds.shape != ()):
        raise CorruptDatabase(f'{path}: unexpected array types (offsets {offsets.dtype}, '
                              f'labels {columns.dtype}, method {method.dtype}, '
                              f'build_seconds {seconds.dtype})')
    columns = np.ascontiguousarray(columns)
    h, w = problem.shape
    if (offsets.shape != (h * w + 1,) or columns.ndim != 2
            or columns.shape[0] != problem.num_objectives or offsets[0] != 0
            or offsets[-1] != columns.shape[1] or (np.diff(offsets) < 0).any()):
        raise CorruptDatabase(f'{path}: inconsistent label index')
    if columns.size and (columns.min() < 0 or not _sorted_by_cell(offsets, columns)):
        raise CorruptDatabase(f'{path}: labels that no build produces (negative, or not '
                              'in strictly increasing order within a cell)')
    if epsilon == 0 or 'moves' not in data:
        succ = data.get('successors')
        if (succ is None or succ.dtype != np.uint8 or succ.shape != (columns.shape[1],)
                or (succ[offsets[problem.goals]] != 0).any()):
            raise CorruptDatabase(f'{path}: missing or inconsistent successor hints '
                                  f'({None if succ is None else (succ.dtype, succ.shape)})')
        return StoredDatabase(problem, offsets, columns, str(method), float(seconds), epsilon,
                              successors=succ)
    visible, moves = data['visible'], data['moves']
    if (visible.dtype != np.bool_ or moves.dtype != np.uint8
            or visible.shape != (columns.shape[1],) or moves.shape != visible.shape
            or ((moves >= 8) & (moves != GOAL_MOVE)).any()):
        raise CorruptDatabase(f'{path}: inconsistent approximate label data (visible '
                              f'{visible.dtype} {visible.shape}, moves {moves.dtype} '
                              f'{moves.shape})')
    return StoredDatabase(problem, offsets, columns, str(method), float(seconds), epsilon,
                          visible, moves)


def _stored_epsilon(path, data):
    """Return the epsilon of a file (0.0 without one), or raise CorruptDatabase."""
    present = [k for k in _APPROX_KEYS if k in data]
    if not present:
        return 0.0
    # epsilon alone: the exact labels (an approximate build that did not pay).
    if present != ['epsilon'] and len(present) != len(_APPROX_KEYS):
        missing = sorted(set(_APPROX_KEYS) - set(present))
        raise CorruptDatabase(f'{path}: approximate database without {", ".join(missing)}')
    eps = data['epsilon']
    if eps.dtype.kind != 'f' or eps.shape != () or not (float(eps) > 0) \
            or not np.isfinite(float(eps)):
        raise CorruptDatabase(f'{path}: epsilon {eps!r} is not a positive number')
    return float(eps)


def file_digest(arrays):
    """Return the SHA-256 hex digest of named arrays (names, dtypes, shapes and bytes)."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f'{key}:{a.dtype.str}:{a.shape};'.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _sorted_by_cell(offsets, columns):
    """Return True when the labels of every cell are in strictly increasing lex order."""
    n = columns.shape[1]
    if n < 2:
        return True
    less = lex_less(columns[:, :-1], columns[:, 1:])
    # A pair that straddles two cells need not be ordered.
    boundary = np.zeros(n - 1, dtype=bool)
    starts = offsets[1:-1]
    boundary[starts[(starts > 0) & (starts < n)] - 1] = True
    return bool((less | boundary).all())


def _file_path(path):
    """Return ``path`` as a string, or raise DatabaseFileError for what is not a path."""
    try:
        return os.fspath(path)
    except TypeError:
        raise DatabaseFileError(f'expected a file path, got {path!r}') from None
