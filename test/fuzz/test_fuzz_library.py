"""
Property-based tests (hypothesis) of the library against hostile and random inputs.

Hostile input: maps, cost grids, cells and parameters of every shape, dtype
and container (NaN/inf, negative and huge values, 0-d to 4-d arrays, ragged
lists, None, sets, generators, dicts, numpy scalars, bools) go to
``build_database``, every query, ``namoa_star``, ``save``/``load``.  Only the
project's typed errors (``PlannerError`` and subclasses) may escape, and the
outcome is predicted by an oracle written here from the documented rules
(``expect_*``): an input is refused with the error class of the offending
argument exactly when a rule says so, and whatever is accepted is
interpreted faithfully (the map, costs, goals and steps the database holds).

Valid random problems: the front is non-dominated and sorted, counts are
positive Python ints, every route re-walks (``reference.walk_route``) to its
front row, coverage contains every route, the engines (numba, numpy,
iterative) build identical databases, and on tiny grids the answers equal
``reference.brute_force``.

Decisions where the spec is silent:

* An exception raised by the caller's own code (a ``cancel`` or ``progress``
  callback, the ``__bool__`` of what ``cancel`` returns) propagates
  unchanged: it is the caller's bug and the caller's traceback.
* Sets, generators and dicts are not sequences of cells: they are refused
  with the role's ``Invalid*`` error (naming the type), like any scalar.

Profiles: ``CELLMAP_FUZZ=ci`` (default; derandomized, so that CI is
reproducible, and sized to run in well under 90 s) or ``CELLMAP_FUZZ=long``
(10 times the examples, random seeds, hypothesis' example database).

Bugs the fuzzing found outside this file's remit are kept fixed by the
regression tests at the end; each says what it was.  (While such a bug is
open it is held by a strict xfail and kept out of the broad properties by a
filter marked ``known bug``: once fixed, the xfail turns into a
failure; then remove the mark and the filter.)
"""

import gc
import io
import math
import numbers
import os
import tempfile
import warnings
import zipfile

from cellmap_planner import (build_database, BuildCancelled, CorruptDatabase,
                             database_fingerprint, DatabaseFileError, DatabaseTooLarge,
                             GoalOccupied, GoalOutsideMap, InvalidGoal, InvalidGrid,
                             InvalidParameter, InvalidStart, namoa_star, ParetoDatabase,
                             PlannerError, StaleDatabase, StartOccupied, StartOutsideMap)
from cellmap_planner.engine import approx, compiled
from hypothesis import event, given, HealthCheck, settings
from hypothesis import strategies as st
import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
import reference

# -- profiles ---------------------------------------------------------------------------

PROFILE = os.environ.get('CELLMAP_FUZZ', 'ci')
_SCALE = {'ci': 1, 'long': 10}
if PROFILE not in _SCALE:
    raise ValueError(f'CELLMAP_FUZZ={PROFILE!r}: expected one of {sorted(_SCALE)}')
_COMMON = {
    'deadline': None,  # a shared CI machine has no stable timings; hangs hit the timeout
    'print_blob': True,
    'suppress_health_check': [HealthCheck.too_slow, HealthCheck.filter_too_much,
                              HealthCheck.data_too_large],
}
settings.register_profile('cellmap-fuzz-ci', derandomize=True, database=None, **_COMMON)
settings.register_profile('cellmap-fuzz-long', **_COMMON)

# A hang is a failure: no single test may take this long (the whole file is far faster).
# The test itself: numba's compiles are the fixture's (below), not counted.
pytestmark = pytest.mark.timeout(150 * _SCALE[PROFILE], func_only=True)


@pytest.fixture(scope='module', autouse=True)
def kernels_compiled():
    """
    Compile the numba kernels before the properties run (a cold cache: minutes under load).

    Otherwise the first example to need a kernel (a refused build's epsilon hint needs the
    approximate build's) compiles it inside a test's timeout.  One pytest-xdist worker
    compiles (numba's disk cache); the others wait for it, then load the kernels.
    """
    import fcntl
    import hashlib
    where = hashlib.sha256(compiled.__file__.encode()).hexdigest()[:16]
    with open(os.path.join(tempfile.gettempdir(), f'cellmap_planner-kernels-{where}.lock'),
              'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        compiled.warmup()
        approx.warmup()


def fuzz(examples, long=None):
    """Return the settings of a property: ``examples`` in the ci profile, ``long`` in long."""
    if PROFILE == 'long':
        examples = long or examples * _SCALE['long']
    return settings(settings.get_profile(f'cellmap-fuzz-{PROFILE}'), max_examples=examples)


#: Every objective of every path stays below this (cellmap_planner.grid's overflow guard).
LIMIT = 2 ** 62
#: Longest accepted step length.
MAX_STEP = 2 ** 20
METHODS = ('label_setting', 'iterative')
KERNELS = ('auto', 'numba', 'numpy') if compiled.AVAILABLE else ('auto', 'numpy')
#: Every way to build: (method, kernel).
ENGINES = [('label_setting', 'numpy'), ('iterative', 'numpy')]
if compiled.AVAILABLE:
    ENGINES.insert(0, ('label_setting', 'numba'))
QUERY_KERNELS = ('numba', 'numpy') if compiled.AVAILABLE else ('numpy',)
#: Error classes by role and verdict of expect_cells.
CELL_ERRORS = {
    'goal': {'invalid': InvalidGoal, 'outside': GoalOutsideMap, 'occupied': GoalOccupied},
    'start': {'invalid': InvalidStart, 'outside': StartOutsideMap, 'occupied': StartOccupied},
}


# -- the oracle: what the documented rules accept, written independently of grid.py ------


def _quiet_asarray(value, **kw):
    """Return ``np.asarray(value)`` or None where numpy cannot make an array of it."""
    if np.ma.isMaskedArray(value) and np.ma.getmaskarray(value).any():
        return None  # values under a mask are not data
    try:
        return np.asarray(value, **kw)
    except (TypeError, ValueError, OverflowError):
        return None


def expect_free(free):
    """Return the map ``free`` stands for (bool (H, W)), or None if it must be refused."""
    a = _quiet_asarray(free)
    if a is None or a.ndim != 2 or 0 in a.shape:
        return None
    if a.dtype.kind == 'b':
        return a.astype(bool)
    if a.dtype.kind not in 'iuf':
        return None
    values = a.tolist()
    if any(v not in (0, 1) for row in values for v in row):
        return None
    return np.array([[v == 1 for v in row] for row in values], dtype=bool).reshape(a.shape)


def expect_costs(costs, free):
    """Return the cost layers (int64 (K, H, W), 0 on obstacles), or None if refused."""
    a = _quiet_asarray(costs)
    if a is None:
        return None
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != free.shape or a.shape[0] < 1:
        return None
    if a.dtype.kind not in 'biuf':
        return None
    n_free = int(free.sum())
    out = np.zeros(a.shape, dtype=object)
    for k, layer in enumerate(a.tolist()):
        for r, c in np.argwhere(free).tolist():
            v = layer[r][c]
            if isinstance(v, (float, np.floating)):
                if not math.isfinite(v) or v != int(v):
                    return None
            v = int(v)
            if v < 0:
                return None
            out[k, r, c] = v
        if int(out[k].max()) * n_free >= LIMIT:
            return None
    return out.astype(np.int64)


def _is_coordinate(value):
    """Return True for an integer or a finite integral float (not a bool, not a timedelta)."""
    if isinstance(value, (float, np.floating)):
        return math.isfinite(value) and float(value).is_integer()
    # numpy counts timedelta64 as numbers.Integral; it is no coordinate.
    return isinstance(value, numbers.Integral) and not isinstance(
        value, (bool, np.bool_, np.timedelta64, np.datetime64))


def expect_cells(cells, free):
    """
    Return ``(verdict, cells)`` for a start or goal argument on the map ``free``.

    ``verdict`` is ``'ok'`` (then ``cells`` is the sorted list of distinct
    ``(row, col)``), ``'invalid'`` (not cells of integers), ``'outside'`` or
    ``'occupied'``.
    """
    a = _quiet_asarray(cells)
    if a is None or a.ndim == 0:
        return 'invalid', None
    if a.ndim == 1 and a.shape[0] == 2:
        a = a[None]
    if a.size == 0 or a.ndim != 2 or a.shape[1] != 2:
        return 'invalid', None
    leaves = a.ravel().tolist()
    if not isinstance(cells, np.ndarray):
        # numpy turns [(True, 1)] into integers; the bool is still not a coordinate.
        objects = _quiet_asarray(cells, dtype=object)
        if objects is None or any(isinstance(v, (bool, np.bool_)) for v in objects.flat):
            return 'invalid', None
    if a.dtype.kind in 'Of':
        # Object arrays hold integers beyond 64 bits, maybe beside integral floats:
        # (2**64, 1.0) is a cell outside the grid.
        if not all(_is_coordinate(v) for v in leaves):
            return 'invalid', None
    elif a.dtype.kind not in 'iu':
        return 'invalid', None
    pairs = [(int(r), int(c)) for r, c in a.tolist()]
    h, w = free.shape
    if any(not (0 <= r < h and 0 <= c < w) for r, c in pairs):
        return 'outside', None
    if any(not free[r, c] for r, c in pairs):
        return 'occupied', None
    return 'ok', sorted(set(pairs))


def valid_step(value):
    """Return True for an accepted step length: an integer (not a bool) in 1..2**20."""
    return (isinstance(value, numbers.Integral) and not isinstance(value, bool)
            and 1 <= int(value) <= MAX_STEP)


def valid_max_labels(value, optional=False):
    """Return True for an accepted ``max_labels``: a positive integer (or None if optional)."""
    if value is None:
        return optional
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= 1


def valid_choice(value, choices):
    """Return True when ``value`` is one of the strings ``choices``."""
    return isinstance(value, str) and value in choices


# -- strategies: hostile values ----------------------------------------------------------

NUMERIC_DTYPES = st.one_of(
    hnp.boolean_dtypes(), hnp.integer_dtypes(endianness='?'),
    hnp.unsigned_integer_dtypes(endianness='?'), hnp.floating_dtypes(endianness='?'),
    st.just(np.dtype(np.longdouble)))
ANY_DTYPES = st.one_of(
    NUMERIC_DTYPES, hnp.complex_number_dtypes(endianness='?'),
    hnp.datetime64_dtypes(endianness='?'), hnp.timedelta64_dtypes(endianness='?'),
    hnp.unicode_string_dtypes(max_len=3), hnp.byte_string_dtypes(max_len=3),
    st.just(np.dtype(object)))
#: Plain Python values, from the harmless to the absurd.
PY_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 6), st.integers(-2 ** 70, 2 ** 70),
    st.floats(), st.text(max_size=2), st.binary(max_size=2), st.complex_numbers(max_magnitude=9))
#: numpy scalars of many types.
NP_SCALARS = st.one_of(
    st.tuples(st.integers(0, 5), st.sampled_from([np.int8, np.uint8, np.int16, np.uint16,
                                                  np.int32, np.uint32, np.int64, np.uint64,
                                                  np.float16, np.float32, np.float64,
                                                  np.longdouble, np.complex64, np.bool_]))
    .map(lambda p: p[1](p[0])),
    st.sampled_from([np.uint64(2 ** 64 - 1), np.int64(-2 ** 63), np.float64('nan'),
                     np.float16('inf'), np.datetime64('2020-01-01'), np.timedelta64(3, 's'),
                     np.str_('ab'), np.bytes_(b'1')]))
#: One odd element to plant in an otherwise good array.
ODD_ELEMENTS = st.one_of(
    st.sampled_from([2, -1, 0.5, -0.5, float('nan'), float('inf'), -float('inf'), 2 ** 31,
                     2 ** 62, 2 ** 63 - 1, 2 ** 63, 2 ** 64, 2 ** 70, -2 ** 63 - 1, None, 'x',
                     b'1', True, 1 + 1j, [1, 2], ()]),
    NP_SCALARS, PY_VALUES)


def _generator(values):
    return (v for v in values)


@st.composite
def any_array(draw, shape=None):
    """Draw an array of any dtype (numeric or not) and any shape from 0-d to 4-d."""
    dtype = draw(ANY_DTYPES)
    if shape is None:
        shape = draw(hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=4))
    elements = PY_VALUES if dtype.kind == 'O' else None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return draw(hnp.arrays(dtype, shape, elements=elements))


#: Anything at all where an array or a cell is expected.
ANYTHING = st.one_of(
    any_array(), PY_VALUES, NP_SCALARS,
    st.recursive(PY_VALUES, lambda inner: st.lists(inner, max_size=3)
                 | st.tuples(inner, inner), max_leaves=8),
    st.sets(st.integers(-2, 5), max_size=3),
    st.frozensets(st.tuples(st.integers(0, 3), st.integers(0, 3))),
    st.dictionaries(st.integers(0, 3), st.integers(0, 3), max_size=2),
    st.lists(st.integers(0, 3), max_size=3).map(_generator))


def _fits(values, dtype):
    """Return True when every value of ``values`` survives a round trip through ``dtype``."""
    with np.errstate(all='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        try:
            cast = values.astype(dtype)
        except (OverflowError, ValueError, TypeError):
            return False
        return bool((cast.astype(object) == values.astype(object)).all())


#: Dtypes whose values are not numbers, though numpy casts integers to them.
ALIEN_DTYPES = st.sampled_from([np.dtype(d) for d in ('m8[s]', 'm8', 'M8[D]', '>m8[ms]',
                                                      complex, np.complex64, 'U4', 'S4')])
CAST_DTYPES = [np.dtype(d) for d in (
    bool, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64,
    np.float16, np.float32, np.float64, np.longdouble, '>i2', '>i8', '>u4', '>f8', '<f2')]


def _plant(nested, index, value):
    """Put ``value`` at ``index`` of nested lists."""
    for i in index[:-1]:
        nested = nested[i]
    nested[index[-1]] = value


@st.composite
def dressed(draw, base, odd=False):
    """
    Return the values of the array ``base`` in another dress.

    Another dtype or byte order, Fortran or strided layout, read-only,
    Python lists, a masked array; if ``odd``, also an object array, a
    masked array with a masked value or one element replaced by a hostile
    value.
    """
    how = draw(st.sampled_from(['array', 'dtype', 'fortran', 'strided', 'readonly', 'list',
                                'masked'] + (['object', 'odd', 'odd', 'alien'] if odd else [])))
    if how == 'alien':
        # The same numbers in a dtype that is not a number type.
        return base.astype(draw(ALIEN_DTYPES))
    if how == 'dtype':
        fitting = [d for d in CAST_DTYPES if _fits(base, d)]
        return base.astype(draw(st.sampled_from(fitting))) if fitting else base.tolist()
    if how == 'fortran':
        return np.asfortranarray(base)
    if how == 'strided':
        wide = np.repeat(base, 2, axis=-1)
        return wide[..., ::2]
    if how == 'readonly':
        view = base.copy()
        view.setflags(write=False)
        return view
    if how == 'list':
        return base.tolist()
    if how == 'masked':
        mask = np.zeros(base.shape, dtype=bool)
        if odd and base.size and draw(st.booleans()):
            mask.flat[draw(st.integers(0, base.size - 1))] = True
        return np.ma.masked_array(base, mask=mask)
    if how == 'object':
        return base.astype(object)
    if how == 'odd' and base.size:
        nested = base.tolist()
        _plant(nested, tuple(draw(st.integers(0, n - 1)) for n in base.shape),
               draw(ODD_ELEMENTS))
        return nested
    return base


def hostile(draw, one_in=8):
    """Return True one time in ``one_in``: the next argument is to be hostile."""
    return draw(st.integers(1, one_in)) == one_in  # shrinks towards good arguments


@st.composite
def free_values(draw, h, w):
    """Draw a ``free`` argument: mostly a good map of shape (h, w) in some dress, or anything."""
    odd = hostile(draw)
    if odd and draw(st.booleans()):
        return draw(ANYTHING)
    base = draw(hnp.arrays(bool, (h, w), elements=st.sampled_from([True, True, True, False])))
    return draw(dressed(base, odd))


#: Largest cost value of a layer, by kind of terrain (the last ones probe the overflow guard).
COST_TOPS = [0, 1, 3, 9, 1000, 2 ** 31, LIMIT // 16 - 1, LIMIT // 16, LIMIT]


@st.composite
def cost_values(draw, h, w):
    """Draw a ``costs`` argument: mostly good layers (H, W) or (K, H, W), or anything."""
    odd = hostile(draw)
    if odd and draw(st.booleans()):
        return draw(ANYTHING)
    top = draw(st.sampled_from(COST_TOPS if odd else COST_TOPS[:-3]))
    shape = draw(st.sampled_from([(h, w), (1, h, w), (2, h, w), (3, h, w)]))
    base = draw(hnp.arrays(object, shape, elements=st.integers(0, top)))
    return draw(dressed(np.array(base.tolist(), dtype=np.int64), odd))


@st.composite
def good_cells(draw, free):
    """Draw one to three free cells of ``free`` as a start or goal argument, in some dress."""
    cells = [tuple(c) for c in np.argwhere(free).tolist()]
    picked = draw(st.lists(st.sampled_from(cells), min_size=1, max_size=3))
    how = draw(st.sampled_from(['tuple', 'cell array', 'list', 'lists', 'tuples', 'array',
                                'floats', 'numpy scalars']))
    dtype = draw(st.sampled_from(CAST_DTYPES[1:]))  # 0..4 fit every dtype but bool
    if how == 'tuple':
        return picked[0]
    if how == 'cell array':
        return np.array(picked[0], dtype=dtype)
    if how == 'lists':
        return [list(c) for c in picked]
    if how == 'tuples':
        return tuple(picked)
    if how == 'array':
        return np.array(picked, dtype=dtype)
    if how == 'floats':
        return [(float(r), float(c)) for r, c in picked]
    if how == 'numpy scalars':
        kind = draw(st.sampled_from([np.int8, np.uint16, np.int64, np.float32]))
        return [(kind(r), kind(c)) for r, c in picked]
    return picked


#: A coordinate: mostly near the grid, sometimes absurd.
COORDINATES = st.one_of(
    st.integers(-2, 5), st.integers(-2, 5), st.integers(-2 ** 70, 2 ** 70),
    st.sampled_from([2 ** 63 - 1, 2 ** 63, 2 ** 64 - 1, 2 ** 64, -2 ** 63, -2 ** 63 - 1]),
    st.floats(), st.sampled_from([0.0, 1.0, 2.0, 0.5, -0.0, 1e300]),
    st.booleans(), st.none(), st.text(max_size=2), st.complex_numbers(max_magnitude=3),
    NP_SCALARS)
#: Integer cells near a small grid: inside, on obstacles, outside.
NEAR_CELLS = st.one_of(
    st.tuples(st.integers(-2, 5), st.integers(-2, 5)),
    st.lists(st.tuples(st.integers(-2, 5), st.integers(-2, 5)), min_size=1, max_size=3))
HOSTILE_CELLS = st.one_of(
    NEAR_CELLS, NEAR_CELLS, NEAR_CELLS,
    st.tuples(COORDINATES, COORDINATES),
    st.lists(st.tuples(COORDINATES, COORDINATES), max_size=3),
    st.lists(st.lists(COORDINATES, max_size=3), max_size=3),
    st.lists(st.tuples(st.integers(-2, 5), st.integers(-2, 5)), max_size=3).map(set),
    st.lists(st.tuples(st.integers(-2, 5), st.integers(-2, 5)), max_size=3).map(_generator),
    st.lists(st.tuples(st.integers(-2, 5), st.integers(-2, 5)), max_size=3).map(dict.fromkeys),
    st.lists(st.tuples(st.integers(-2, 5), st.integers(-2, 5)), max_size=3).map(tuple),
    hnp.arrays(st.sampled_from(CAST_DTYPES), st.sampled_from([(2,), (1, 2), (3, 2), (0, 2),
                                                              (2, 2, 2), (3,), (2, 3)]),
               elements=st.integers(0, 1)),
    ANYTHING)


@st.composite
def near_miss_cells(draw, free):
    """Draw good cells of ``free`` spoilt in one way: alien dtype, a bool, a huge int, a mask."""
    cells = draw(st.lists(st.sampled_from([tuple(c) for c in np.argwhere(free).tolist()]),
                          min_size=1, max_size=3))
    how = draw(st.sampled_from(['alien', 'bool', 'huge', 'masked', 'object']))
    if how == 'alien':
        return np.array(cells).astype(draw(ALIEN_DTYPES))
    if how == 'masked':
        mask = np.zeros((len(cells), 2), dtype=bool)
        mask[draw(st.integers(0, len(cells) - 1)), draw(st.integers(0, 1))] = True
        return np.ma.masked_array(cells, mask=mask)
    if how == 'object':
        return np.array(cells, dtype=object)
    i, j = draw(st.integers(0, len(cells) - 1)), draw(st.integers(0, 1))
    spoilt = [list(c) for c in cells]
    if how == 'bool':
        spoilt[i][j] = draw(st.sampled_from([True, False, np.bool_(True), np.bool_(False)]))
    else:
        spoilt[i][j] = draw(st.sampled_from([2 ** 64, 2 ** 70, -2 ** 64, 10 ** 30]))
    return [tuple(c) for c in spoilt] if draw(st.booleans()) else spoilt


@st.composite
def cell_values(draw, free, one_in=8):
    """Draw a start or goal argument for the map ``free`` (None if it is not a map)."""
    if free is not None and free.any() and not hostile(draw, one_in):
        return draw(good_cells(free))
    if free is not None and free.any() and draw(st.booleans()):
        return draw(near_miss_cells(free))
    if free is not None and draw(st.booleans()):
        # Cells of the grid, obstacles included.
        h, w = free.shape
        cell = st.tuples(st.integers(0, h - 1), st.integers(0, w - 1))
        return draw(cell | st.lists(cell, min_size=1, max_size=3))
    return draw(HOSTILE_CELLS)


#: Step lengths: the usual ones, small odd ones and anything at all.
GOOD_STEPS = st.one_of(st.sampled_from([10, 14, 1, 2, 7, MAX_STEP, np.int8(10), np.uint64(14)]),
                       st.integers(1, 40))
STEPS = st.one_of(
    st.sampled_from([10, 14, 1, 2, 7]), st.integers(-2, 40),
    st.sampled_from([0, MAX_STEP, MAX_STEP + 1, 2 ** 63, 10.0, 14.5, True, None, '10',
                     np.int8(10), np.uint64(14), np.float64(10), np.bool_(True), [10]]))
#: Callables and non-callables for cancel and progress.
GOOD_CALLBACKS = st.sampled_from(['none', 'false', 'list'])
BAD_CALLBACKS = st.sampled_from([1, 'x', True, 0, [], b'cancel'])
PARAM_ODDITIES = st.one_of(
    st.sampled_from([None, 0, 1, True, 'LABEL_SETTING', 'Numba', '', b'numpy', ['numpy'],
                     ('auto',), {'kernel': 'numpy'}, 1.5, float('nan'), np.str_('numpy'),
                     np.str_('iterative'), np.float64(3), np.array(['numpy']),
                     np.array(['numpy', 'numba'])]),
    st.text(max_size=4))


def _callback(spec, role):
    """Return the ``role`` ('cancel' or 'progress') argument a *_CALLBACKS entry stands for."""
    if spec == 'none':
        return None
    if spec == 'false' or (spec == 'list' and role == 'cancel'):
        return lambda *args: False
    if spec == 'list':
        return [].append
    return spec


@st.composite
def build_arguments(draw):
    """Draw every argument of build_database: mostly good, each sometimes hostile."""
    h, w = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    free = draw(free_values(h, w))
    ef = expect_free(free)
    costs = draw(cost_values(*(ef.shape if ef is not None else (h, w))))
    goals = draw(cell_values(ef))
    # Seven parameters: each hostile one time in 20, so that most builds get to run.
    straight = draw(STEPS if hostile(draw, 20) else GOOD_STEPS)
    diagonal = draw(STEPS if hostile(draw, 20) else GOOD_STEPS)
    method = draw(PARAM_ODDITIES if hostile(draw, 20) else st.sampled_from(METHODS))
    kernel = draw(PARAM_ODDITIES if hostile(draw, 20) else st.sampled_from(KERNELS))
    max_labels = draw(st.sampled_from([0, -1, True, np.bool_(True), 5.0, '5', np.float64(5)])
                      if hostile(draw, 20) else
                      st.sampled_from([None, 10 ** 8, 2 ** 70, np.uint64(2 ** 64 - 1), np.int8(5)])
                      | st.integers(1, 40))
    cancel = draw(BAD_CALLBACKS if hostile(draw, 20) else GOOD_CALLBACKS)
    progress = draw(BAD_CALLBACKS if hostile(draw, 20) else GOOD_CALLBACKS)
    return {'free': free, 'costs': costs, 'goals': goals, 'straight': straight,
            'diagonal': diagonal, 'method': method, 'kernel': kernel, 'max_labels': max_labels,
            'cancel': cancel, 'progress': progress}


# -- strategies: valid random problems ---------------------------------------------------


class Problem:
    """A valid problem: free bool (H, W), costs int64 (K, H, W), goals list, step lengths."""

    def __init__(self, free, costs, goals, straight, diagonal):
        self.free, self.costs, self.goals = free, costs, goals
        self.straight, self.diagonal = straight, diagonal

    def __repr__(self):
        return (f'Problem(free={self.free.astype(int).tolist()}, '
                f'costs={self.costs.tolist()}, goals={self.goals}, '
                f'straight={self.straight}, diagonal={self.diagonal})')

    def build(self, **kw):
        return build_database(self.free, self.costs, self.goals, straight=self.straight,
                              diagonal=self.diagonal, **kw)

    def free_cells(self):
        return [tuple(c) for c in np.argwhere(self.free).tolist()]


VALID_STEPS = st.one_of(
    st.just((10, 14)),
    st.sampled_from([(1, 1), (1, 2), (2, 1), (3, 7), (10, 25), (14, 10), (5, 5), (2, 3)]),
    st.tuples(st.integers(1, 40), st.integers(1, 40)))


@st.composite
def problems(draw, max_side=5, max_free=None, max_layers=3, steps=VALID_STEPS):
    """Draw a valid random problem with at most ``max_free`` free cells."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    free = draw(hnp.arrays(bool, (h, w), elements=st.sampled_from([True, True, True, False])))
    on = np.flatnonzero(free)
    if max_free is not None and len(on) > max_free:
        keep = draw(st.permutations(on.tolist()))[:max_free]
        free[:] = False
        free.flat[keep] = True
    if not free.any():
        free.flat[draw(st.integers(0, h * w - 1))] = True
    cells = [tuple(c) for c in np.argwhere(free).tolist()]
    goals = draw(st.lists(st.sampled_from(cells), min_size=1, max_size=3, unique=True))
    layers = draw(st.integers(1, max_layers))
    top = draw(st.sampled_from([0, 1, 3, 9, 1000, 2 ** 31, LIMIT // (len(cells) + 1)]))
    costs = draw(hnp.arrays(np.int64, (layers, h, w), elements=st.integers(0, top)))
    costs[:, ~free] = 0
    straight, diagonal = draw(steps)
    return Problem(free, costs, goals, straight, diagonal)


@st.composite
def starts_of(draw, problem):
    """Draw a start: one free cell (a tuple) or a start area (a list of free cells)."""
    cells = problem.free_cells()
    if draw(st.booleans()):
        return draw(st.sampled_from(cells))
    return draw(st.lists(st.sampled_from(cells), min_size=1, max_size=4, unique=True))


# -- checks ------------------------------------------------------------------------------


def _cells_of(start):
    """Return a start argument known to be valid as a list of (row, col) tuples."""
    arr = np.asarray(start, dtype=np.int64).reshape(-1, 2)
    return sorted({(int(r), int(c)) for r, c in arr})


def assert_front_shape(front, num_objectives):
    """Assert ``front`` is int64 (m, 1 + K), rows strictly ascending and non-dominated."""
    assert isinstance(front, np.ndarray) and front.dtype == np.int64
    assert front.ndim == 2 and front.shape[1] == num_objectives
    rows = [tuple(r) for r in front.tolist()]
    assert rows == sorted(set(rows)), f'front rows not sorted and distinct: {rows}'
    for a in rows:
        for b in rows:
            assert not reference.dominates(a, b), f'front row {a} dominates {b}'
    return rows


def assert_same_database(a, b):
    """Assert two databases hold exactly the same labels, stored the same way."""
    assert a.shape == b.shape and a.num_labels == b.num_labels
    assert a.fingerprint == b.fingerprint
    assert np.array_equal(a.offsets, b.offsets)
    assert a.columns.dtype == b.columns.dtype
    assert np.array_equal(a.columns, b.columns)


def assert_database(db, p):
    """Check the labels of every cell of ``db``, built from the valid problem ``p``."""
    h, w = p.free.shape
    assert db.shape == (h, w) and db.num_objectives == 1 + p.costs.shape[0]
    assert np.array_equal(db.free, p.free) and np.array_equal(db.costs, p.costs)
    assert sorted(map(tuple, db.goals.tolist())) == sorted(p.goals)
    total = 0
    for r in range(h):
        for c in range(w):
            lab = db.labels((r, c))
            rows = assert_front_shape(lab, db.num_objectives)
            if not p.free[r, c]:
                assert rows == []
            elif (r, c) in p.goals:
                assert rows == [(0, *p.costs[:, r, c].tolist())]
            total += len(rows)
    assert total == db.num_labels


def assert_query(db, p, start):
    """Check every answer of ``db`` for a valid ``start``; return the ParetoQuery."""
    cells = _cells_of(start)
    q = db.query(start)
    rows = assert_front_shape(q.front, db.num_objectives)
    # The front of a start area is the non-dominated union of the labels of its cells.
    union = [tuple(v) for c in cells for v in db.labels(c).tolist()]
    assert rows == reference.pareto_filter(union)
    assert len(q.counts) == len(rows) == len(q.routes)
    assert all(type(n) is int and n > 0 for n in q.counts), q.counts
    for route, row in zip(q.routes, rows):
        assert route.ndim == 2 and route.shape[1] == 2
        assert reference.walk_route(p.free, p.costs, p.goals, route, p.straight, p.diagonal,
                                    start=cells) == row
        assert q.coverage[route[:, 0], route[:, 1]].all()
    assert q.coverage.dtype == bool and q.coverage.shape == p.free.shape
    assert not (q.coverage & ~p.free).any()
    assert q.coverage.any() == bool(rows)
    # The one-answer methods agree with query().
    assert db.front(start).tolist() == q.front.tolist()
    assert db.path_counts(start) == list(q.counts)
    assert [r.tolist() for r in db.routes(start)] == [r.tolist() for r in q.routes]
    assert np.array_equal(db.coverage(start), q.coverage)
    if len(cells) > 1:
        # Paths from different start cells are different paths: counts add up, and the
        # area's optimal paths are optimal paths of their own start cell.
        per_cell = {}
        union_coverage = np.zeros_like(q.coverage)
        for c in cells:
            qc = db.query(c)
            union_coverage |= qc.coverage
            for row, n in zip(qc.front.tolist(), qc.counts):
                per_cell[tuple(row)] = per_cell.get(tuple(row), 0) + n
        assert list(q.counts) == [per_cell[r] for r in rows]
        assert not (q.coverage & ~union_coverage).any()
    return q


# -- hostile input: build_database -------------------------------------------------------


@fuzz(800)
@given(build_arguments())
def test_build_refuses_exactly_what_the_rules_refuse(args):
    ef = expect_free(args['free'])
    ec = expect_costs(args['costs'], ef) if ef is not None else None
    goals_verdict, goals = expect_cells(args['goals'], ef) if ef is not None else (None, None)
    kw = {k: args[k] for k in ('straight', 'diagonal', 'method', 'kernel')}
    if args['max_labels'] is not None:
        kw['max_labels'] = args['max_labels']
    kw['cancel'] = _callback(args['cancel'], 'cancel')
    kw['progress'] = _callback(args['progress'], 'progress')
    # The error classes the rules allow, argument by argument (checks may run in any order).
    allowed = []
    if ef is None or ec is None:
        allowed.append((InvalidGrid, True))
    if not (valid_step(args['straight']) and valid_step(args['diagonal'])):
        allowed.append((InvalidParameter, True))
    allowed.extend(_cell_errors('goal', goals_verdict))
    if not (valid_choice(args['method'], METHODS) and valid_choice(args['kernel'], KERNELS)
            and ('max_labels' not in kw or valid_max_labels(kw['max_labels']))
            and all(f is None or callable(f) for f in (kw['cancel'], kw['progress']))):
        allowed.append((InvalidParameter, True))
    try:
        db = build_database(args['free'], args['costs'], args['goals'], **kw)
    except PlannerError as exc:
        event(f'build: {type(exc).__name__}')
        _check_refusal(exc, allowed, args, kw, ef, ec, goals)
        return
    event('build: accepted')
    assert not allowed, f'accepted inputs that must be refused with {allowed}'
    # Accepted: the database holds exactly what the arguments stand for.
    assert np.array_equal(db.free, ef) and db.free.dtype == bool
    assert np.array_equal(db.costs, ec) and db.costs.dtype == np.int64
    assert sorted(map(tuple, db.goals.tolist())) == goals
    assert (db.straight, db.diagonal) == (int(args['straight']), int(args['diagonal']))
    assert db.method == args['method']
    if 'max_labels' in kw:
        assert db.num_labels <= kw['max_labels']
    assert database_fingerprint(ef, ec, goals, int(args['straight']),
                                int(args['diagonal'])) == db.fingerprint


def _check_refusal(exc, allowed, args, kw, ef, ec, goals):
    """Check a refusal of build_database against the error classes the rules allow."""
    if isinstance(exc, DatabaseTooLarge):
        assert not allowed, f'DatabaseTooLarge instead of one of {allowed}: {exc}'
        assert exc.max_labels == kw['max_labels']
        if args['method'] == 'label_setting':
            # Label setting never drops a settled label: it stops iff the result is too big.
            # (The iterative update may hold more labels mid-way than at the end.)
            full = build_database(ef, ec, goals, straight=args['straight'],
                                  diagonal=args['diagonal'])
            assert full.num_labels > kw['max_labels']
        return
    assert allowed, f'refused valid inputs: {type(exc).__name__}: {exc}'
    _assert_allowed(exc, allowed)


def _cell_errors(role, verdict):
    """
    Return the ``(class, exact)`` errors a start/goal verdict allows.

    A verdict names one exact class; ``None`` (no map to judge the cells
    on) allows any error of the role.
    """
    if verdict is None:
        return [(CELL_ERRORS[role]['invalid'], False)]
    return [] if verdict == 'ok' else [(CELL_ERRORS[role][verdict], True)]


def _assert_allowed(exc, allowed):
    """Assert ``exc`` is allowed: ``allowed`` holds ``(class, exact)`` pairs."""
    assert any(type(exc) is cls if exact else isinstance(exc, cls) for cls, exact in allowed), \
        f'{type(exc).__name__} ({exc}) is none of {allowed}'


@fuzz(100)
@given(st.data())
def test_database_fingerprint_refuses_like_build(data):
    args = data.draw(build_arguments())
    try:
        fp = database_fingerprint(args['free'], args['costs'], args['goals'],
                                  args['straight'], args['diagonal'])
    except PlannerError as exc:
        assert isinstance(exc, (InvalidGrid, InvalidGoal, InvalidParameter))
        return
    assert isinstance(fp, str) and len(fp) == 64
    db = build_database(args['free'], args['costs'], args['goals'], straight=args['straight'],
                        diagonal=args['diagonal'])
    assert db.fingerprint == fp


# -- hostile input: queries --------------------------------------------------------------


QUERIES = ('front', 'path_counts', 'routes', 'coverage', 'query')


@fuzz(400)
@given(st.data())
def test_queries_refuse_exactly_what_the_rules_refuse(data):
    p = data.draw(problems(max_side=4, max_layers=2), label='problem')
    kernel = data.draw(st.sampled_from(QUERY_KERNELS), label='kernel')
    db = p.build(kernel=kernel)
    start = data.draw(cell_values(p.free, one_in=1), label='start')
    verdict, cells = expect_cells(start, p.free)
    event(f'start: {verdict}')
    for name in QUERIES:
        fn = getattr(db, name)
        if verdict != 'ok':
            with pytest.raises(PlannerError) as info:
                fn(start)
            assert type(info.value) is CELL_ERRORS['start'][verdict], (name, info.value)
        else:
            fn(start)
    if verdict == 'ok':
        assert_query(db, p, cells)
        assert db.front(start).tolist() == db.front(cells).tolist()


#: Cells for db.labels: pairs of coordinates, containers and anything.
LABEL_CELLS = st.one_of(st.tuples(COORDINATES, COORDINATES), HOSTILE_CELLS)


def expect_label_cell(cell, shape):
    """Return 'ok', 'outside' or 'invalid' for the ``cell`` argument of labels()."""
    # Text is not a cell, though b'\x00\x01' indexes as two integers.
    if isinstance(cell, (set, frozenset, dict, str, bytes)) or not hasattr(cell, '__len__'):
        return 'invalid'
    try:
        if len(cell) != 2:
            return 'invalid'
        row, col = cell[0], cell[1]
    except (TypeError, KeyError, IndexError):
        return 'invalid'
    values = []
    for v in (row, col):
        if isinstance(v, (bool, np.bool_, np.timedelta64, np.datetime64)):
            return 'invalid'
        if isinstance(v, numbers.Integral):
            values.append(int(v))
        elif isinstance(v, (float, np.floating)) and math.isfinite(v) and v == int(v):
            values.append(int(v))
        else:
            return 'invalid'
    h, w = shape
    return 'ok' if 0 <= values[0] < h and 0 <= values[1] < w else 'outside'


@fuzz(300)
@given(st.data())
def test_labels_refuses_exactly_what_the_rules_refuse(data):
    p = data.draw(problems(max_side=4, max_layers=2), label='problem')
    db = p.build()
    cell = data.draw(LABEL_CELLS, label='cell')
    verdict = expect_label_cell(cell, p.free.shape)
    event(f'cell: {verdict}')
    if verdict == 'invalid':
        with pytest.raises(InvalidParameter):
            db.labels(cell)
    elif verdict == 'outside':
        with pytest.raises(StartOutsideMap):
            db.labels(cell)
    else:
        r, c = int(cell[0]), int(cell[1])
        assert db.labels(cell).tolist() == db.labels((r, c)).tolist()


# -- hostile input: parameters and callbacks ---------------------------------------------


def _raise(error):
    raise error


class CallbackError(Exception):
    """Raised by a test's callback: it must come out of the build unchanged."""


class CallbackInterrupt(BaseException):
    """A BaseException from a callback (like KeyboardInterrupt): it must come out too."""


@fuzz(60)
@given(st.data())
def test_callbacks_that_raise_propagate_unchanged(data):
    p = data.draw(problems(max_side=4, max_layers=2), label='problem')
    method, kernel = data.draw(st.sampled_from(ENGINES), label='engine')
    reference_db = p.build(method=method, kernel=kernel)
    error = data.draw(st.sampled_from([CallbackError('from the callback'),
                                       CallbackInterrupt('interrupt'), ValueError('v'),
                                       TypeError('t'), BuildCancelled('self-made')]))
    after = data.draw(st.integers(0, 3), label='polls before raising')

    def raising(*args):
        if len(polls) >= after:
            raise error
        polls.append(args)
        return False

    # progress is always called at least once, at the end: its exception always escapes.
    with pytest.raises(type(error)) as info:
        p.build(method=method, kernel=kernel, progress=lambda labels: _raise(error))
    assert info.value is error
    # cancel is polled during the build; a build with nothing to poll for may finish first.
    polls = []
    try:
        db = p.build(method=method, kernel=kernel, cancel=raising)
    except BaseException as exc:  # noqa: B902 - the callback's own exception, whatever it is
        assert exc is error
    else:
        assert_same_database(db, reference_db)
    # A callback that says 'cancel' stops the build with BuildCancelled, or it was too short.
    try:
        db = p.build(method=method, kernel=kernel, cancel=lambda: True)
    except BuildCancelled:
        pass
    else:
        assert_same_database(db, reference_db)
    # Nothing is left in a bad state: the next build is the same as before.
    assert_same_database(p.build(method=method, kernel=kernel), reference_db)


@pytest.mark.parametrize('engine', ENGINES, ids=['-'.join(e) for e in ENGINES])
def test_raising_callbacks_on_a_real_build(engine):
    # A build with many layers polls cancel: its exception escapes unchanged, every engine.
    method, kernel = engine
    free = np.ones((6, 6), bool)
    costs = np.arange(36).reshape(6, 6) % 5
    error = CallbackError('stop')

    def cancel():
        raise error

    with pytest.raises(CallbackError) as info:
        build_database(free, costs, [(0, 0)], method=method, kernel=kernel, cancel=cancel)
    assert info.value is error
    # cancel returning something whose truth value raises: the caller's error, unchanged.
    with pytest.raises(ValueError, match='truth value'):
        build_database(free, costs, [(0, 0)], method=method, kernel=kernel,
                       cancel=lambda: np.array([True, False]))
    # A callback with the wrong signature: the TypeError of the call, unchanged.
    with pytest.raises(TypeError):
        build_database(free, costs, [(0, 0)], method=method, kernel=kernel,
                       progress=lambda: None)
    # Truthy non-bool values cancel.
    with pytest.raises(BuildCancelled):
        build_database(free, costs, [(0, 0)], method=method, kernel=kernel, cancel=lambda: 1)


@fuzz(60)
@given(st.data())
def test_progress_reports_python_ints_up_to_the_total(data):
    p = data.draw(problems(max_side=5, max_layers=2), label='problem')
    method, kernel = data.draw(st.sampled_from(ENGINES), label='engine')
    seen = []
    db = p.build(method=method, kernel=kernel, progress=seen.append)
    assert seen and all(type(n) is int for n in seen)
    assert seen == sorted(seen) and seen[-1] == db.num_labels


# -- hostile input: namoa_star -----------------------------------------------------------


@fuzz(400)
@given(st.data())
def test_namoa_refuses_exactly_what_the_rules_refuse(data):
    args = data.draw(build_arguments(), label='arguments')
    ef = expect_free(args['free'])
    ec = expect_costs(args['costs'], ef) if ef is not None else None
    start = data.draw(cell_values(ef), label='start')
    heuristic = data.draw(PARAM_ODDITIES if data.draw(st.integers(0, 9)) == 0
                          else st.sampled_from(['dijkstra', 'octile']), label='heuristic')
    reduction = data.draw(st.sampled_from([1, 'yes', np.float64(1)])
                          if data.draw(st.integers(0, 9)) == 0
                          else st.sampled_from([None] * 4 + [True, False, np.bool_(False)]),
                          label='dimensionality_reduction')
    max_labels = args['max_labels']
    goals_verdict, goals = expect_cells(args['goals'], ef) if ef is not None else (None, None)
    start_verdict, starts = expect_cells(start, ef) if ef is not None else (None, None)
    allowed = []
    if ec is None:
        allowed.append((InvalidGrid, True))
    if not (valid_step(args['straight']) and valid_step(args['diagonal'])):
        allowed.append((InvalidParameter, True))
    allowed.extend(_cell_errors('goal', goals_verdict))
    allowed.extend(_cell_errors('start', start_verdict))
    one_layer = ec is not None and ec.shape[0] == 1
    if not (valid_max_labels(max_labels, optional=True)
            and valid_choice(heuristic, ('dijkstra', 'octile'))
            and (reduction is None or (isinstance(reduction, (bool, np.bool_))
                                       and (not reduction or one_layer)))):
        allowed.append((InvalidParameter, True))
    try:
        front, routes = namoa_star(args['free'], args['costs'], start, args['goals'],
                                   straight=args['straight'], diagonal=args['diagonal'],
                                   max_labels=max_labels, heuristic=heuristic,
                                   dimensionality_reduction=reduction)
    except DatabaseTooLarge:
        event('namoa: DatabaseTooLarge')
        assert not allowed and max_labels is not None
        return
    except PlannerError as exc:
        event(f'namoa: {type(exc).__name__}')
        assert allowed, f'refused valid inputs: {type(exc).__name__}: {exc}'
        _assert_allowed(exc, allowed)
        return
    event('namoa: accepted')
    assert not allowed, f'accepted inputs that must be refused with {allowed}'
    p = Problem(ef, ec, goals, int(args['straight']), int(args['diagonal']))
    db = p.build()
    assert front.dtype == np.int64 and front.tolist() == db.front(starts).tolist()
    for route, row in zip(routes, front.tolist()):
        assert reference.walk_route(ef, ec, goals, route, p.straight, p.diagonal,
                                    start=starts) == tuple(row)


# -- valid random problems ---------------------------------------------------------------


@fuzz(150)
@given(st.data())
def test_engines_build_identical_databases_with_consistent_answers(data):
    p = data.draw(problems(max_side=6), label='problem')
    dbs = [p.build(method=m, kernel=k) for m, k in ENGINES]
    for other in dbs[1:]:
        assert_same_database(dbs[0], other)
    assert_database(dbs[0], p)
    start = data.draw(starts_of(p), label='start')
    answers = [assert_query(p.build(kernel=k), p, start) for k in QUERY_KERNELS]
    for q in answers[1:]:
        assert q.front.tolist() == answers[0].front.tolist()
        assert q.counts == answers[0].counts
        assert np.array_equal(q.coverage, answers[0].coverage)
        assert [r.tolist() for r in q.routes] == [r.tolist() for r in answers[0].routes]
    # An unreachable start has an empty front, not an error (a free cell cut off by walls).
    for cell in p.free_cells():
        if len(dbs[0].labels(cell)) == 0:
            q = dbs[0].query(cell)
            assert q.front.shape == (0, dbs[0].num_objectives) and q.counts == ()
            assert q.routes == () and not q.coverage.any()
            break


@fuzz(200)
@given(st.data())
def test_tiny_problems_equal_brute_force(data):
    p = data.draw(problems(max_side=4, max_free=9), label='problem')
    dbs = {k: p.build(kernel=k) for k in QUERY_KERNELS}
    starts = [[c] for c in p.free_cells()] + [data.draw(starts_of(p), label='area')]
    for start in starts:
        cells = _cells_of(start)
        truth = reference.brute_force(p.free, p.costs, cells, p.goals, p.straight, p.diagonal)
        for db in dbs.values():
            q = db.query(cells)
            assert q.front.tolist() == truth.front.tolist()
            assert list(q.counts) == truth.counts
            assert np.array_equal(q.coverage, truth.coverage)
        front, routes = namoa_star(p.free, p.costs, cells, p.goals, straight=p.straight,
                                   diagonal=p.diagonal)
        assert front.tolist() == truth.front.tolist()
        for route, row in zip(routes, truth.front.tolist()):
            assert reference.walk_route(p.free, p.costs, p.goals, route, p.straight,
                                        p.diagonal, start=cells) == tuple(row)


HUGE_STEPS = st.one_of(
    st.sampled_from([(1, MAX_STEP), (MAX_STEP, 1), (MAX_STEP - 1, MAX_STEP),
                     (MAX_STEP, MAX_STEP), (999_983, 1_000_003), (1, 2 ** 16),
                     (2 ** 16 - 1, 2 ** 16)]),
    st.tuples(st.integers(1, MAX_STEP), st.integers(1, MAX_STEP)))


@fuzz(4, long=30)
@given(problems(max_side=3, max_free=5, max_layers=2, steps=HUGE_STEPS))
def test_huge_step_lengths_equal_brute_force(p):
    dbs = [p.build(method=m, kernel=k) for m, k in ENGINES]
    for other in dbs[1:]:
        assert_same_database(dbs[0], other)
    for cell in p.free_cells():
        truth = reference.brute_force(p.free, p.costs, cell, p.goals, p.straight, p.diagonal)
        assert dbs[0].front(cell).tolist() == truth.front.tolist()
        assert dbs[0].path_counts(cell) == truth.counts


# -- save and load ---------------------------------------------------------------------


@fuzz(30)
@given(problems(max_side=5))
def test_save_load_round_trip(p):
    db = p.build()
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, 'db.npz')
        db.save(path)
        for kernel in QUERY_KERNELS:
            back = ParetoDatabase.load(path, fingerprint=db.fingerprint, kernel=kernel)
            assert_same_database(db, back)
            assert back.method == db.method and back.kernel == kernel
            cell = p.free_cells()[-1]
            assert back.query(cell).front.tolist() == db.query(cell).front.tolist()
        other = database_fingerprint(p.free, p.costs, p.goals, p.straight + 1, p.diagonal)
        with pytest.raises(StaleDatabase):
            ParetoDatabase.load(path, fingerprint=other)


_SAVED = {}


def _saved_database():
    """Return ``(db, bytes of its file)`` of one small database, built once."""
    if not _SAVED:
        free = np.ones((3, 4), bool)
        free[1, 1] = False
        costs = np.stack([np.arange(12).reshape(3, 4) % 3, np.arange(12).reshape(3, 4) % 2])
        db = build_database(free, costs, [(0, 3), (2, 0)])
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, 'db.npz')
            db.save(path)
            with open(path, 'rb') as f:
                _SAVED['db'], _SAVED['bytes'] = db, f.read()
    return _SAVED['db'], _SAVED['bytes']


@st.composite
def damaged_bytes(draw, good):
    """Draw a damaged copy of a file: truncated, bytes flipped, inserted or cut, or noise."""
    how = draw(st.sampled_from(['truncate', 'flip', 'insert', 'cut', 'noise', 'empty']))
    data = bytearray(good)
    if how == 'truncate':
        return bytes(data[:draw(st.integers(0, len(data) - 1))])
    if how == 'flip':
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
        return bytes(data)
    if how == 'insert':
        i = draw(st.integers(0, len(data)))
        return bytes(data[:i]) + draw(st.binary(min_size=1, max_size=16)) + bytes(data[i:])
    if how == 'cut':
        i = draw(st.integers(0, len(data) - 1))
        return bytes(data[:i]) + bytes(data[i + draw(st.integers(1, 64)):])
    if how == 'noise':
        return draw(st.binary(min_size=1, max_size=300))
    return b''


@fuzz(300)
@given(st.data())
def test_damaged_files_are_refused(data):
    db, good = _saved_database()
    damaged = data.draw(damaged_bytes(good), label='file')
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, 'db.npz')
        with open(path, 'wb') as f:
            f.write(damaged)
        try:
            back = ParetoDatabase.load(path, fingerprint=data.draw(
                st.sampled_from([None, db.fingerprint]), label='fingerprint'))
        except CorruptDatabase:
            event('damaged file: CorruptDatabase')
            return
        event('damaged file: loaded')
        # A change the format does not care about (zip metadata): the same database.
        assert_same_database(db, back)


#: Arrays of a saved file and how a hostile writer might replace them (digest recomputed).
CRAFTED = {
    'columns': st.sampled_from(['negate', 'reverse', 'zero', 'huge', 'transpose', 'drop',
                                'float', 'bool', 'uint8', 'fortran']),
    'offsets': st.sampled_from(['shift', 'reverse', 'short', 'zero', 'negative', 'float',
                                'int8']),
    'free': st.sampled_from(['flip', 'int', '1d', 'scalar', 'transpose']),
    'costs': st.sampled_from(['plus one', 'negative', 'float', 'drop layer', 'huge']),
    'goals': st.sampled_from(['shift', 'float', 'huge', 'negative', 'empty', '2d']),
    'steps': st.sampled_from(['swap', 'zero', 'three', 'float', 'huge']),
    'format': st.sampled_from(['two', 'array', 'string']),
    'fingerprint': st.sampled_from(['other', 'array', 'empty']),
    'method': st.sampled_from(['other', 'array']),
    'successors': st.sampled_from(['every move', 'zero', 'roll', 'one move', 'uint8', 'float']),
}


def _craft(arrays, key, how):
    a = arrays[key]
    changes = {
        'negate': lambda: -a, 'reverse': lambda: a[..., ::-1].copy(),
        'float': lambda: a.astype(float) + (0.5 if key in ('costs', 'steps') else 0.0),
        'bool': lambda: a.astype(bool), 'uint8': lambda: a.astype(np.uint8),
        'int8': lambda: a.astype(np.int8), 'zero': lambda: np.zeros_like(a),
        'huge': lambda: a.astype(np.int64) + 2 ** 61, 'transpose': lambda: a.T.copy(),
        'drop': lambda: a[:, :-1].copy(), 'fortran': lambda: np.asfortranarray(a),
        'shift': lambda: a + 1, 'short': lambda: a[:-1].copy(),
        'negative': lambda: a - 10 ** 6, 'flip': lambda: ~a, 'int': lambda: a.astype(int),
        '1d': lambda: a.ravel(), 'scalar': lambda: np.array(True),
        'plus one': lambda: a + 1, 'drop layer': lambda: a[:1].copy(),
        'empty': lambda: a[:0].copy(), '2d': lambda: a.reshape(-1, 1),
        'swap': lambda: a[::-1].copy(), 'three': lambda: np.array([10, 14, 1]),
        'two': lambda: np.array(2), 'array': lambda: np.array([1, 2]),
        'string': lambda: np.array('1'), 'other': lambda: np.array('x' * 64),
    }
    if key == 'successors' and how in ('every move', 'zero', 'roll', 'one move'):
        # Hints of the right kind that no build writes: queries refuse or ignore them.
        return {'every move': lambda: np.full_like(a, 255), 'zero': lambda: np.zeros_like(a),
                'roll': lambda: np.roll(a, 1),
                'one move': lambda: np.where(a != 0, np.uint8(2), np.uint8(0))}[how]()
    if key == 'fingerprint' and how == 'empty':
        return np.array('')
    if key == 'goals' and how == 'huge':
        return a + 2 ** 40
    if key == 'steps' and how == 'huge':
        return np.array([2 ** 40, 14])
    return changes[how]()


@fuzz(250)
@given(st.data())
def test_crafted_files_are_refused_or_harmless(data):
    from cellmap_planner.store.storage import file_digest as _digest  # the format's checksum
    db, good = _saved_database()
    with np.load(io.BytesIO(good)) as archive:
        arrays = {k: archive[k] for k in archive.files if k != 'digest'}
    keys = data.draw(st.lists(st.sampled_from(sorted(CRAFTED)), min_size=1, max_size=2,
                              unique=True), label='arrays')
    for key in keys:
        arrays[key] = _craft(arrays, key, data.draw(CRAFTED[key], label=key))
    buf = io.BytesIO()
    np.savez(buf, digest=np.array(_digest(arrays)), **arrays)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, 'db.npz')
        with open(path, 'wb') as f:
            f.write(buf.getvalue())
        try:
            back = ParetoDatabase.load(path)
        except DatabaseFileError as exc:
            event(f'crafted file: {type(exc).__name__}')
            return
        event('crafted file: loaded')
        # Accepted: whatever it answers, it answers with typed errors only.
        for cell in [(0, 0), (2, 3), (1, 1), [(0, 0), (2, 2)]]:
            for name in QUERIES:
                try:
                    getattr(back, name)(cell)
                except PlannerError:
                    pass
        try:
            back.labels((2, 2))
        except PlannerError:
            pass


def test_load_refuses_what_is_not_a_database(tmp_path):
    db, _ = _saved_database()
    path = tmp_path / 'x.npz'
    db.save(path)
    assert ParetoDatabase.load(path).fingerprint == db.fingerprint
    # Loading what is not a file: a DatabaseFileError.
    for bad in (tmp_path, tmp_path / 'missing.npz', str(tmp_path / 'missing.npz')):
        with pytest.raises(DatabaseFileError):
            ParetoDatabase.load(bad)
    # A zip archive that is not a database.
    other = tmp_path / 'other.npz'
    with zipfile.ZipFile(other, 'w') as z:
        z.writestr('readme.txt', 'hello')
    with pytest.raises(CorruptDatabase):
        ParetoDatabase.load(other)


# -- regressions of validation gaps fixed in cellmap_planner/grid.py ---------------------


FREE3 = np.ones((3, 3), bool)
COSTS3 = np.ones((3, 3), int)


def test_timedelta_arrays_are_not_numbers():
    # np.issubdtype(timedelta64, np.integer) is True: these used to be accepted.
    with pytest.raises(InvalidGrid, match='expected a boolean array, got dtype timedelta64'):
        build_database(FREE3.astype(int).astype('m8[s]'), COSTS3, [(0, 0)])
    with pytest.raises(InvalidGrid, match='expected integer costs, got dtype timedelta64'):
        build_database(FREE3, COSTS3.astype('m8[s]'), [(0, 0)])
    with pytest.raises(InvalidGoal, match='must be integers'):
        build_database(FREE3, COSTS3, np.array([[1, 1]], dtype='m8[s]'))
    db = build_database(FREE3, COSTS3, [(0, 0)])
    with pytest.raises(InvalidStart, match='must be integers'):
        db.front(np.array([1, 1], dtype='m8'))


def test_huge_integer_beside_an_integral_float_is_outside():
    # Found by the long profile: numpy makes an object array of (-2**63 - 1, 0.0), whose
    # float was refused as "not an integer" although 0.0 is accepted everywhere else.
    db = build_database(FREE3, COSTS3, [(0, 0)])
    with pytest.raises(StartOutsideMap):
        db.labels((-2 ** 63 - 1, 0.0))
    with pytest.raises(GoalOutsideMap):
        build_database(FREE3, COSTS3, [(2 ** 64, 1.0)])
    with pytest.raises(InvalidStart, match='must be integers'):
        db.front((2 ** 64, 1.5))
    # Also from the long profile: numpy counts timedelta64 as numbers.Integral.
    with pytest.raises(InvalidParameter, match='must be integers'):
        db.labels((0, np.timedelta64(3, 's')))
    with pytest.raises(InvalidGoal, match='must be integers'):
        build_database(FREE3, COSTS3, [(2 ** 64, np.timedelta64(1, 's'))])


def test_float16_costs_cause_no_overflow_warning():
    # The 2**62 bound was compared in float16 (inf): a RuntimeWarning, an error under -W error.
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        db = build_database(FREE3, COSTS3.astype(np.float16), [(0, 0)])
        with pytest.raises(InvalidGrid, match='too large'):
            build_database(FREE3, COSTS3 * 1e19, [(0, 0)])
    assert db.costs.dtype == np.int64 and db.costs.sum() == 9


def test_masked_values_are_refused():
    # np.asarray drops the mask: a masked value used to count as data.
    masked = np.ma.masked_array(COSTS3, mask=COSTS3 == 0)
    masked[1, 1] = np.ma.masked
    with pytest.raises(InvalidGrid, match='costs: masked values are not supported'):
        build_database(FREE3, masked, [(0, 0)])
    with pytest.raises(InvalidGrid, match='free: masked values'):
        build_database(np.ma.masked_array(FREE3, mask=~FREE3 | np.eye(3, dtype=bool)),
                       COSTS3, [(0, 0)])
    with pytest.raises(InvalidGoal, match='goals: masked values'):
        build_database(FREE3, COSTS3, np.ma.masked_array([1, 1], mask=[0, 1]))
    # Nothing masked: the plain values.
    db = build_database(np.ma.masked_array(FREE3), np.ma.masked_array(COSTS3),
                        np.ma.masked_array([1, 1]))
    assert db.goals.tolist() == [[1, 1]]


def test_bools_among_cell_coordinates_are_refused():
    # numpy turns [(True, 1)] into the integers [[1, 1]]: it used to be cell (1, 1).
    for goals in ([(True, 1)], [(1, np.bool_(False))], ((0, 0), (True, True))):
        with pytest.raises(InvalidGoal, match='must be integers'):
            build_database(FREE3, COSTS3, goals)
    db = build_database(FREE3, COSTS3, [(0, 0)])
    with pytest.raises(InvalidStart, match='must be integers'):
        db.front([(2, 2), (False, 1)])
    with pytest.raises(InvalidStart, match='must be integers'):
        namoa_star(FREE3, COSTS3, (True, 2), [(0, 0)])


def test_integers_beyond_64_bits_are_cells_outside_the_map():
    # They used to be refused as 'not integers' (numpy keeps them as Python ints).
    with pytest.raises(GoalOutsideMap, match=r'cell \(1180591620717411303424, 0\) is outside'):
        build_database(FREE3, COSTS3, [(2 ** 70, 0)])
    with pytest.raises(StartOutsideMap, match=r'cell \(1, -1180591620717411303424\)'):
        build_database(FREE3, COSTS3, [(0, 0)]).front((1, -2 ** 70))
    # Too long to print in full: the message stays readable.
    with pytest.raises(GoalOutsideMap, match=r'cell \(10{10,}\.\.\.0+, 0\)') as info:
        build_database(FREE3, COSTS3, [(10 ** 400, 0)])
    assert len(str(info.value)) < 200
    # An object array of small integers is an array of cells like any other.
    db = build_database(FREE3, COSTS3, np.array([[2, 1]], dtype=object))
    assert db.goals.tolist() == [[2, 1]]


def test_containers_that_are_not_sequences_are_named_in_the_error():
    # These used to say 'got an array of shape ()'.
    cases = [({(0, 0), (1, 1)}, 'set'), (frozenset({(0, 0)}), 'frozenset'),
             ((c for c in [(0, 0)]), 'generator'), ({(0, 0): 1}, 'dict'), (None, 'NoneType'),
             (np.int64(3), 'int64'), (True, 'bool'), ('00', 'str')]
    for goals, type_name in cases:
        with pytest.raises(InvalidGoal, match=f'goals: expected a .* got {type_name} '):
            build_database(FREE3, COSTS3, goals)
    with pytest.raises(InvalidStart, match='start: expected a .* got set'):
        build_database(FREE3, COSTS3, [(0, 0)]).query({(2, 2)})
    # A huge argument is cut short in the message.
    with pytest.raises(InvalidGoal) as info:
        build_database(FREE3, COSTS3, [(0, 'x' * 10_000)])
    assert len(str(info.value)) < 300


# -- regressions: bugs the fuzzing found outside this file, each fixed -------------------


# Was: database.build_database, label_setting.resolve_kernel and namoa_star test `x in
# (...)` / `x == str` on the parameter: an ndarray value raises numpy ValueError instead
# of InvalidParameter
@pytest.mark.parametrize('call', ['method', 'kernel', 'load-kernel', 'heuristic'])
def test_regression_array_parameter(call, tmp_path):
    value = np.array(['numpy', 'numba'])
    db, _ = _saved_database()
    db.save(tmp_path / 'db.npz')
    with pytest.raises(InvalidParameter):
        if call == 'method':
            build_database(FREE3, COSTS3, [(0, 0)], method=value)
        elif call == 'kernel':
            build_database(FREE3, COSTS3, [(0, 0)], kernel=value)
        elif call == 'load-kernel':
            ParetoDatabase.load(tmp_path / 'db.npz', kernel=value)
        else:
            namoa_star(FREE3, COSTS3, (2, 2), [(0, 0)], heuristic=value)


# Was: ParetoDatabase.labels catches TypeError/ValueError of int(), not the OverflowError
# of int(inf)
@pytest.mark.parametrize('cell', [(float('inf'), 0), np.array([0, -np.inf])])
def test_regression_labels_infinite_coordinate(cell):
    with pytest.raises(InvalidParameter):
        build_database(FREE3, COSTS3, [(0, 0)]).labels(cell)


# Was: ParetoDatabase.labels checks int(v) == float(v): an integer beyond 2**53 is refused
# as "not an integer" (InvalidParameter) instead of being outside the map
# (StartOutsideMap)
def test_regression_labels_large_integer_is_not_outside():
    with pytest.raises(StartOutsideMap):
        build_database(FREE3, COSTS3, [(0, 0)]).labels((0, 2 ** 53 + 1))


# Was: ParetoDatabase.labels reads any 2-iterable with int(): the string '12' is cell (1,
# 2), (True, False) is cell (1, 0) and the dict {0: 0, 1: 1} is cell (0, 1), while every
# other method refuses strings, bools and dicts as cells
@pytest.mark.parametrize('cell', ['12', (True, False), (np.timedelta64(1), 1), {0: 0, 1: 1},
                                  (0, np.complex64(1))],
                         ids=['str', 'bools', 'timedelta', 'dict', 'complex'])
@pytest.mark.filterwarnings('ignore::numpy.exceptions.ComplexWarning')
def test_regression_labels_strings_and_bools_are_coordinates(cell):
    with pytest.raises(InvalidParameter):
        build_database(FREE3, COSTS3, [(0, 0)]).labels(cell)


# Was: ParetoDatabase.query caches its last ParetoQuery and hands out the cached arrays: a
# caller writing into query().front or a routes() array changes every later answer for
# that start
@pytest.mark.parametrize('target', ['front', 'routes', 'coverage'])
def test_regression_query_cache_is_writable(target):
    db = build_database(np.ones((3, 4), bool), np.arange(12).reshape(3, 4) % 3, [(0, 0)])
    before = db.query((2, 3))
    front, routes = before.front.tolist(), [r.tolist() for r in before.routes]
    coverage = before.coverage.copy()
    try:
        if target == 'front':
            db.query((2, 3)).front[0, 0] = -5
        elif target == 'routes':
            db.routes((2, 3))[0][0, 0] = 99
        else:
            db.query((2, 3)).coverage[:] = False
    except ValueError:  # read-only arrays: the fix
        pass
    after = db.query((2, 3))
    assert after.front.tolist() == front
    assert [r.tolist() for r in after.routes] == routes
    assert np.array_equal(after.coverage, coverage)


# Was: ParetoDatabase.save/load pass a bad path (None) to os.path and a failed write
# (missing folder) raises the OSError as it is; suggested: DatabaseFileError naming the
# path
@pytest.mark.parametrize('case', ['save None', 'save missing folder', 'load None'])
def test_regression_save_load_path_errors(case, tmp_path):
    db, _ = _saved_database()
    with pytest.raises(DatabaseFileError):
        if case == 'save None':
            db.save(None)
        elif case == 'save missing folder':
            db.save(tmp_path / 'no' / 'such' / 'folder' / 'db.npz')
        else:
            ParetoDatabase.load(None)


# Was: ParetoDatabase.load checks the shapes of offsets/columns but not their dtypes,
# layout or build_seconds: with a valid digest, string columns crash the numba queries
# (TypingError), float offsets and a non-numeric build_seconds raise TypeError/ValueError,
# and other dtypes or a Fortran layout are used as they are (a numba compile of several
# seconds at the first query)
@pytest.mark.parametrize('change', ['str columns', 'float columns', 'bool columns',
                                    'uint8 columns', 'fortran columns', 'float offsets',
                                    'int8 offsets', 'text build_seconds',
                                    'array build_seconds'])
def test_regression_crafted_file_with_odd_dtypes(change, tmp_path):
    from cellmap_planner.store.storage import file_digest as _digest
    _, good = _saved_database()
    with np.load(io.BytesIO(good)) as archive:
        arrays = {k: archive[k] for k in archive.files if k != 'digest'}
    what, key = change.split()
    if key == 'build_seconds':
        arrays[key] = np.array('x') if what == 'text' else np.array([1.0, 2.0])
    elif what == 'fortran':
        arrays[key] = np.asfortranarray(arrays[key])
    else:
        arrays[key] = arrays[key].astype(what)
    path = tmp_path / 'db.npz'
    np.savez(path, digest=np.array(_digest(arrays)), **arrays)
    try:
        back = ParetoDatabase.load(path)
    except CorruptDatabase:
        return  # refused: one good fix
    # Or accepted in the engine's own form (the other good fix): integer, C-ordered.
    assert back.offsets.dtype == np.int64 and back.columns.dtype in (np.int32, np.int64)
    assert back.columns.flags['C_CONTIGUOUS'] and isinstance(back.build_seconds, float)
    for name in QUERIES:
        try:
            getattr(back, name)((2, 3))
        except PlannerError:
            pass


# Was: ParetoDatabase.load lets np.load open the file: when the zip directory of a damaged
# file cannot be read, numpy leaves the file open until garbage collection
# (ResourceWarning)
def test_regression_load_of_a_damaged_file_leaves_it_open(tmp_path):
    _, good = _saved_database()
    path = tmp_path / 'db.npz'
    path.write_bytes(good[:len(good) // 2])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always', ResourceWarning)
        with pytest.raises(CorruptDatabase):
            ParetoDatabase.load(path)
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


# Was: compiled._build_multi (and _build_bi) allocate a ring of (longest step + 1) x 1024
# slots per value up front: 8 wide cost layers and a step of 2**20 ask for 64 GiB and
# raise MemoryError (3 layers: 24 GiB), where the numpy kernel builds in 0.5 s
def test_regression_numba_ring_grows_with_step_length():
    if not compiled.AVAILABLE:
        pytest.skip('numba is not available')
    try:
        reserved = np.empty((MAX_STEP + 1, 1024, 8), dtype=np.int64)
    except MemoryError:
        pass
    else:
        del reserved
        pytest.skip('this machine reserves 64 GiB lazily: the bug does not show here')
    free = np.ones((1, 2), bool)
    costs = np.full((8, 1, 2), 2 ** 30)
    expected = build_database(free, costs, [(0, 0)], diagonal=MAX_STEP, kernel='numpy')
    db = build_database(free, costs, [(0, 0)], diagonal=MAX_STEP, kernel='numba')
    assert_same_database(db, expected)


# Was: label_setting (numpy kernel) polls cancel and checks max_labels only after a layer
# of labels: a build that settles only the goal cells ignores both, while the numba kernel
# and the iterative method stop
@pytest.mark.parametrize('kw', [{'cancel': lambda: True}, {'max_labels': 1}],
                         ids=['cancel', 'max_labels'])
def test_regression_numpy_kernel_skips_watch_without_layers(kw):
    free = np.array([[True, True, False, True]])
    with pytest.raises((BuildCancelled, DatabaseTooLarge)):
        build_database(free, [[1, 2, 3, 4]], [(0, 0), (0, 1)], kernel='numpy', **kw)
