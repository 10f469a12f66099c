"""
Validation of the planning inputs: the map, the cost layers, cells and parameters.

Public functions validate, private kernels compute: everything a kernel
receives has been through :func:`validate_problem` (or :func:`as_cells`),
so kernels never check their arguments again.
"""

from dataclasses import dataclass, field
import hashlib
import math
import numbers
import reprlib

import numpy as np

from .conventions import DEFAULT_DIAGONAL, DEFAULT_STRAIGHT
from .errors import InvalidGrid, InvalidParameter, ROLE_ERRORS

__all__ = ['Problem', 'as_cells', 'as_costs', 'as_free', 'validate_problem', 'validate_steps']

# Every objective of every path must stay below this bound, so that sums and
# differences of objective values can never overflow int64.
_OBJECTIVE_LIMIT = 2 ** 62
# Cells of a block of whole rows the fingerprint digests on its own (about; at least one row).
_BLOCK_CELLS = 2 ** 16


@dataclass(frozen=True, eq=False)
class Problem:
    """
    Validated inputs of a build.

    Attributes
    ----------
    free : ndarray of bool, shape (H, W)
        True on cells a path may use.  Read-only.
    costs : ndarray of int64, shape (K, H, W)
        Terrain cost layers; zero on obstacles.  Read-only.
    goals : ndarray of int64, shape (G,)
        Sorted, distinct flat indices of the goal cells.
    straight, diagonal : int
        Step lengths of straight and diagonal moves.

    """

    free: np.ndarray
    costs: np.ndarray
    goals: np.ndarray
    straight: int
    diagonal: int
    # What validation and the fingerprint know of these arrays: the block digests ('digests',
    # a list, None where not computed) and a bound of each layer's costs ('cost_bound': at
    # least its largest cost; exactly that after a full validation).
    _memo: dict = field(default_factory=dict, repr=False)

    @property
    def shape(self):
        """Return ``(H, W)``."""
        return self.free.shape

    @property
    def num_objectives(self):
        """Return ``1 + K``: the path length and one objective per cost layer."""
        return 1 + self.costs.shape[0]

    def fingerprint(self, epsilon=0.0):
        """
        Return the fingerprint of a database built from these inputs: a hex digest.

        It identifies map, costs, goals and step lengths; a database built
        with ``epsilon > 0`` (approximate) has one of its own, derived from
        the exact one and ``epsilon``, which ``epsilon == 0`` keeps unchanged.
        The one home of the database fingerprint: the facade, the file
        format and the cache all take it from here.

        It is the SHA-256 of the sizes, step lengths and goals followed by
        the SHA-256 of each block of whole rows (about 65,536 cells) (the
        free cells as bytes, then the int64 costs of every layer on those
        rows).  So it is a function of the inputs alone (the blocks follow
        from the shape), and inputs that differ anywhere differ in a block
        or in the header, so their fingerprints differ unless SHA-256
        collides.  A problem validated against a previous one
        (``validate_problem(..., previous=)``) hashes only the blocks whose
        cells changed and takes the others' digests from it: the same value.
        """
        h = hashlib.sha256()
        rows = _fingerprint_rows(self.free.shape[1])
        h.update(np.array([*self.free.shape, self.costs.shape[0], self.straight,
                           self.diagonal, rows], dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(self.goals, dtype=np.int64).tobytes())
        for digest in self._block_digests():
            h.update(digest)
        exact = h.hexdigest()
        if epsilon == 0:
            return exact
        return hashlib.sha256(f'{exact};epsilon={float(epsilon)!r}'.encode()).hexdigest()

    def _block_digests(self):
        """Return the digest of every block of rows, computing those not known yet."""
        rows = _fingerprint_rows(self.free.shape[1])
        count = -(-self.free.shape[0] // rows)
        digests = self._memo.get('digests')
        if digests is None or len(digests) != count:
            digests = [None] * count
        for b, known in enumerate(digests):
            if known is None:
                r0, r1 = b * rows, (b + 1) * rows
                h = hashlib.sha256(np.ascontiguousarray(self.free[r0:r1]).view(np.uint8))
                h.update(np.ascontiguousarray(self.costs[:, r0:r1], dtype=np.int64))
                digests[b] = h.digest()
        # Threads may fill it at once: each writes the same values, the list is never shared.
        self._memo['digests'] = digests
        return digests


def _fingerprint_rows(width):
    """Return the rows of a block the fingerprint of a grid ``width`` cells wide digests."""
    return max(1, _BLOCK_CELLS // int(width))


# numpy dtype kinds accepted as numbers: bool, signed and unsigned integers, floats.
# (np.issubdtype(timedelta64, np.integer) is True, so kinds are tested, not the hierarchy.)
_INTEGER_KINDS = 'iu'
_NUMBER_KINDS = 'iuf'


def _readonly(array):
    array.setflags(write=False)
    return array


# Reprs of offending arguments in messages, cut to a readable length (an argument may be huge).
_REPR = reprlib.Repr()
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxdict = 4
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlong = 40
_short = _REPR.repr


def _as_array(value, error, name):
    """
    Return ``np.asarray(value)``, or raise ``error`` naming ``name``.

    A masked array is refused when anything is masked: ``np.asarray`` would
    silently use the values under the mask.
    """
    if np.ma.isMaskedArray(value) and np.ma.getmaskarray(value).any():
        raise error(f'{name}: masked values are not supported (fill them first, e.g. with '
                    'numpy.ma.filled)')
    try:
        return np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise error(f'{name}: not an array ({exc})') from None


def as_free(free, name='free'):
    """
    Return ``free`` as a read-only boolean array of shape (H, W).

    Accepts a boolean array or a numeric array holding only 0 and 1 (1 = free).
    """
    arr = _as_array(free, InvalidGrid, name)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InvalidGrid(f'{name}: expected a 2-D array of shape (H, W), got shape {arr.shape}')
    if arr.dtype != np.bool_:
        if arr.dtype.kind not in _NUMBER_KINDS:
            raise InvalidGrid(f'{name}: expected a boolean array, got dtype {arr.dtype}')
        bad = ~((arr == 0) | (arr == 1))
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InvalidGrid(f'{name}: a numeric map must hold only 0 and 1 (1 = free); '
                              f'cell ({r}, {c}) holds {arr[r, c]!r}')
        arr = arr == 1
    return _readonly(np.array(arr, dtype=bool, copy=True))


def as_costs(costs, free, name='costs'):
    """
    Return the cost layers as a read-only int64 array of shape (K, H, W).

    ``costs`` is one layer of shape (H, W) or K layers of shape (K, H, W).
    Values on free cells must be finite, non-negative integers (integral
    floats and booleans are accepted); values on obstacles are ignored and
    stored as 0.
    """
    return _as_costs(costs, free, name)[0]


def _as_costs(costs, free, name='costs'):
    """Return :func:`as_costs` and the largest cost of each layer (Python ints)."""
    arr = _as_array(costs, InvalidGrid, name)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != free.shape:
        raise InvalidGrid(f'{name}: expected shape {free.shape} or (K, *{free.shape}) to match '
                          f'the map, got shape {np.shape(costs)}')
    if arr.shape[0] < 1:
        raise InvalidGrid(f'{name}: at least one cost layer is needed, got shape {arr.shape}')
    mask = np.broadcast_to(free, arr.shape)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.int64)
    elif arr.dtype.kind == 'f':
        vals = arr[mask]
        if not np.isfinite(vals).all():
            k, r, c = np.argwhere(mask & ~np.isfinite(arr))[0]
            raise InvalidGrid(f'{name}: cost of free cell ({r}, {c}) in layer {k} is '
                              f'{arr[k, r, c]!r}; costs must be finite integers')
        frac = mask & (arr != np.floor(arr))
        if frac.any():
            k, r, c = np.argwhere(frac)[0]
            raise InvalidGrid(f'{name}: cost of free cell ({r}, {c}) in layer {k} is '
                              f'{arr[k, r, c]!r}; costs must be integers')
        # A float64 bound: a Python int bound would be cast to float16 (overflow warning).
        too_big = mask & (np.abs(arr) >= np.float64(_OBJECTIVE_LIMIT))
        if too_big.any():
            k, r, c = np.argwhere(too_big)[0]
            raise InvalidGrid(f'{name}: cost of free cell ({r}, {c}) in layer {k} is '
                              f'{arr[k, r, c]!r}, too large')
        arr = np.where(mask, arr, 0).astype(np.int64)
    elif arr.dtype.kind in _INTEGER_KINDS:
        if arr.dtype == np.uint64 and (arr[mask] >= _OBJECTIVE_LIMIT).any():
            raise InvalidGrid(f'{name}: costs of {_OBJECTIVE_LIMIT} or more are too large')
        arr = arr.astype(np.int64)
    else:
        raise InvalidGrid(f'{name}: expected integer costs, got dtype {arr.dtype}')
    arr = np.where(mask, arr, 0)
    neg = arr < 0
    if neg.any():
        k, r, c = np.argwhere(neg)[0]
        raise InvalidGrid(f'{name}: cost of free cell ({r}, {c}) in layer {k} is '
                          f'{arr[k, r, c]}; costs must be non-negative')
    # A path visits each free cell at most once, so this bounds every objective.
    top = tuple(int(v) for v in arr.reshape(arr.shape[0], -1).max(axis=1))
    if any(t * int(free.sum()) >= _OBJECTIVE_LIMIT for t in top):
        raise InvalidGrid(f'{name}: costs up to {int(arr.max())} on {int(free.sum())} free cells '
                          'could overflow 64-bit path sums')
    return _readonly(np.ascontiguousarray(arr, dtype=np.int64)), top


def _changed_costs(costs, free, previous):
    """
    Return :func:`_as_costs` of ``costs`` computed from ``previous``, the changed cells, or None.

    The fast path of a costmap update: ``costs`` int64 of the previous
    problem's shape.  Only the cells whose obstacle state or cost differs
    from ``previous`` (a valid :class:`Problem`) are checked and written into
    a copy of its costs; cells unchanged hold values already checked.  The
    overflow check uses a bound of each layer's costs: the larger of the
    previous bound and the changed cells' costs (at least the true largest;
    a bound that fails it sends the inputs to the full validation, which
    computes the exact one again).  None when it does not
    apply or any check fails: the caller then validates everything (and
    raises the same error a full validation does).
    """
    top = previous._memo.get('cost_bound')
    # A plain array only: a subclass (masked, matrix) takes the full path, which handles it.
    if top is None or type(costs) is not np.ndarray or costs.dtype != np.int64:
        return None
    arr = costs[None] if costs.ndim == 2 else costs
    if arr.shape != previous.costs.shape or free.shape != previous.free.shape:
        return None
    differs = arr != previous.costs
    cells = (differs.any(axis=0) if arr.shape[0] > 1 else differs[0]) & free
    cells |= free != previous.free
    flat = np.flatnonzero(cells)
    values = arr.reshape(arr.shape[0], -1)[:, flat] * free.ravel()[flat]
    if values.size and values.min() < 0:
        return None
    if values.size:
        top = tuple(max(t, int(v)) for t, v in zip(top, values.max(axis=1)))
    if any(t * int(free.sum()) >= _OBJECTIVE_LIMIT for t in top):
        return None
    out = previous.costs.copy()
    out.reshape(out.shape[0], -1)[:, flat] = values
    return (_readonly(out), top), flat


def validate_steps(straight, diagonal):
    """Return ``(straight, diagonal)`` as positive Python ints, or raise InvalidParameter."""
    out = []
    for name, value in (('straight', straight), ('diagonal', diagonal)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise InvalidParameter(f'{name}: step length must be an integer, got {value!r}')
        if not 1 <= int(value) <= 2 ** 20:
            raise InvalidParameter(f'{name}: step length must be in 1..{2 ** 20}, got {value}')
        out.append(int(value))
    return tuple(out)


def as_cells(cells, free, role, name=None):
    """
    Return cells as a sorted array of distinct flat indices into ``free``.

    ``cells`` is one ``(row, col)`` or a sequence of them; ``role`` is
    ``'start'`` or ``'goal'`` and picks the error types
    (:data:`cellmap_planner.errors.ROLE_ERRORS`): ``Invalid<Role>`` for a
    malformed or empty argument, ``<Role>OutsideMap`` and ``<Role>Occupied``
    naming the offending cell.  Role ``'cell'`` raises InvalidParameter and
    StartOutsideMap, and accepts obstacles.
    """
    invalid, outside, occupied = ROLE_ERRORS[role]
    name = name or role
    expected = f'{name}: expected a (row, col) cell or a sequence of cells'
    arr = _as_array(cells, invalid, name)
    if arr.ndim == 0:
        # A scalar, None, or a container numpy does not unpack (set, dict, generator).
        raise invalid(f'{expected}, got {type(cells).__name__} {_short(cells)}')
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None]
    if arr.size == 0:
        raise invalid(f'{name}: no cell given (empty {role} set)')
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise invalid(f'{expected}, got an array of shape {arr.shape}')
    not_integers = f'{name}: cell coordinates must be integers, got {_short(cells)}'
    if arr.dtype == object:
        # Integers beyond 64 bits stay Python ints: the bounds check below compares them
        # exactly and reports them outside the grid.
        if not all(_is_integer(v) or _is_integral_float(v) for v in arr.flat):
            raise invalid(not_integers)
    elif arr.dtype.kind not in _NUMBER_KINDS or _holds_bool(cells):
        raise invalid(not_integers)
    elif arr.dtype.kind == 'f':
        bad = ~np.isfinite(arr) | (arr != np.round(arr))
        if bad.any():
            raise invalid(f'{name}: cell coordinates must be integers, '
                          f'got {tuple(arr[np.argwhere(bad)[0][0]].tolist())}')
    h, w = free.shape
    for row, col in arr:
        if not (0 <= row < h and 0 <= col < w):
            raise outside(f'{name}: cell ({_short(_num(row))}, {_short(_num(col))}) is '
                          f'outside the {h} x {w} grid')
    arr = arr.astype(np.int64)
    blocked = ~free[arr[:, 0], arr[:, 1]]
    if occupied is not None and blocked.any():
        row, col = arr[np.argmax(blocked)]
        raise occupied(f'{name}: cell ({row}, {col}) is an obstacle')
    return np.unique(arr[:, 0] * w + arr[:, 1])


def _is_integer(value):
    # numpy registers timedelta64 (a signed integer type) as numbers.Integral: not a count.
    return isinstance(value, numbers.Integral) and not isinstance(
        value, (bool, np.bool_, np.timedelta64, np.datetime64))


def _is_integral_float(value):
    """Return True for a finite float with an integer value (accepted as a coordinate)."""
    return isinstance(value, (float, np.floating)) and math.isfinite(value) \
        and float(value).is_integer()


def _holds_bool(cells):
    """
    Return True when the numeric array of ``cells`` came from a sequence holding a bool.

    numpy turns ``[(True, 1)]`` into the integers ``[[1, 1]]``; a boolean is
    not a cell coordinate, so the sequence itself is inspected.
    """
    if isinstance(cells, np.ndarray):
        return False
    try:
        leaves = np.asarray(cells, dtype=object)
    except (TypeError, ValueError):
        return False
    return any(isinstance(v, (bool, np.bool_)) for v in leaves.flat)


def _num(value):
    value = value.item() if hasattr(value, 'item') else value
    if isinstance(value, numbers.Integral):
        return int(value)
    return int(value) if float(value).is_integer() else value


def validate_problem(free, costs, goals, straight=DEFAULT_STRAIGHT, diagonal=DEFAULT_DIAGONAL,
                     previous=None):
    """
    Validate the inputs of a build and return them as a :class:`Problem`.

    ``previous``: a :class:`Problem` these inputs may differ little from (the
    one of the database a costmap update repairs).  Int64 costs of its shape
    are then checked on the cells that differ from it only, and the
    fingerprint's digests of the blocks of rows without a changed cell are
    taken from it.  The result, and every error, is the one without it.
    """
    free = as_free(free)
    fast = None
    if isinstance(previous, Problem):
        fast = _changed_costs(costs, free, previous)
    if fast is None:
        costs, top = _as_costs(costs, free)
        digests = None
    else:
        (costs, top), flat = fast
        digests = _inherited_digests(previous, flat)
    straight, diagonal = validate_steps(straight, diagonal)
    goals = _readonly(as_cells(goals, free, 'goal', 'goals'))
    memo = {'cost_bound': top}
    if digests is not None:
        memo['digests'] = digests
    return Problem(free, costs, goals, straight, diagonal, memo)


def _inherited_digests(previous, flat):
    """Return ``previous``'s block digests, None on the blocks holding a cell of ``flat``."""
    known = previous._memo.get('digests')
    if known is None:
        return None
    digests = list(known)
    rows = _fingerprint_rows(previous.free.shape[1])
    for b in np.unique(flat // (rows * previous.free.shape[1])):
        digests[int(b)] = None
    return digests
