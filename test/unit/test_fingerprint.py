"""
The fingerprint by blocks of rows, and validation against the previous inputs.

``Problem.fingerprint`` hashes each block of whole rows on its own and then
the header (sizes, steps, goals) with the block digests; a problem validated
against a previous one (``validate_problem(..., previous=)``, what a costmap
update does) checks only the cells that changed and takes the digests of the
unchanged blocks from it.  Here: equal inputs give equal fingerprints however
they were validated, any changed input changes it, the incremental
validation gives the problem (and every error) of a full one, and a repaired
database carries the fingerprint of its inputs.  The block size is made
small so that small grids hold many blocks.
"""

from cellmap_planner import build_database, database_fingerprint, InvalidGrid
from cellmap_planner import grid
from cellmap_planner.grid import validate_problem
import numpy as np
import pytest


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch):
    """Blocks of about 24 cells: a 12-wide grid digests two rows a block."""
    monkeypatch.setattr(grid, '_BLOCK_CELLS', 24)


def _world(rng, h=17, w=12, layers=1):
    free = rng.random((h, w)) >= 0.2
    free[0, 0] = True
    costs = rng.integers(0, 50, (layers, h, w))
    return free, costs


def _change(rng, free, costs):
    """Return a copy with a box of new costs, new obstacles or new free cells."""
    free, costs = free.copy(), costs.copy()
    h, w = free.shape
    r, c = int(rng.integers(h)), int(rng.integers(w))
    r1, c1 = r + int(rng.integers(1, 4)), c + int(rng.integers(1, 4))
    kind = int(rng.integers(3))
    if kind == 0:
        costs[int(rng.integers(costs.shape[0])), r:r1, c:c1] += int(rng.integers(1, 9))
    else:
        free[r:r1, c:c1] = kind == 2
    free[0, 0] = True
    return free, costs


def _same_problem(a, b):
    assert np.array_equal(a.free, b.free) and np.array_equal(a.costs, b.costs)
    assert a.costs.dtype == b.costs.dtype == np.int64 and not a.costs.flags.writeable
    assert np.array_equal(a.goals, b.goals)
    # The overflow check's bound of each layer's costs: at least its largest cost.
    assert all(x >= int(c.max()) for x, c in zip(a._memo['cost_bound'], a.costs))


@pytest.mark.parametrize('layers', [1, 3])
def test_sequences_of_changes_fingerprint_as_fresh_problems(layers):
    rng = np.random.default_rng(layers)
    free, costs = _world(rng, layers=layers)
    first = prev = validate_problem(free, costs, [(0, 0)])
    seen = {first.fingerprint(): (free, costs)}
    for _ in range(40):
        free, costs = _change(rng, free, costs)
        inc = validate_problem(free, costs, [(0, 0)], previous=prev)
        fresh = validate_problem(free, costs, [(0, 0)])
        _same_problem(inc, fresh)
        assert inc.fingerprint() == fresh.fingerprint()
        assert inc.fingerprint(0.1) == fresh.fingerprint(0.1) != inc.fingerprint()
        # Equal fingerprints only for equal inputs (obstacle costs are stored as 0).
        for f, (f_free, f_costs) in seen.items():
            same = np.array_equal(f_free, free) and np.array_equal(
                np.where(f_free, f_costs, 0), np.where(free, costs, 0))
            assert (f == inc.fingerprint()) == same
        seen[inc.fingerprint()] = (free, costs)
        prev = inc
    # Back to the first inputs, validated against the last ones: the first fingerprint.
    back = validate_problem(first.free, first.costs, [(0, 0)], previous=prev)
    assert back.fingerprint() == first.fingerprint()


def test_every_single_input_change_changes_the_fingerprint():
    rng = np.random.default_rng(5)
    free, costs = _world(rng, layers=2)
    base = validate_problem(free, costs, [(0, 0)])
    fp = base.fingerprint()
    for r in range(free.shape[0]):
        for c in range(free.shape[1]):
            f = free.copy()
            f[r, c] = not f[r, c]
            if (r, c) != (0, 0):
                assert validate_problem(f, costs, [(0, 0)], previous=base).fingerprint() != fp
            if free[r, c]:
                for k in range(2):
                    cc = costs.copy()
                    cc[k, r, c] += 1
                    assert validate_problem(free, cc, [(0, 0)],
                                            previous=base).fingerprint() != fp
    other = tuple(int(v) for v in np.argwhere(free)[5])
    assert validate_problem(free, costs, [other], previous=base).fingerprint() != fp
    assert validate_problem(free, costs, [(0, 0)], 10, 15).fingerprint() != fp
    assert validate_problem(free, costs[:1], [(0, 0)]).fingerprint() != fp
    # The same cells in another shape (the same bytes, row by row) are other inputs.
    flat = np.ones((4, 6), bool), np.zeros((4, 6), np.int64)
    assert validate_problem(*flat, [(0, 0)]).fingerprint() != validate_problem(
        flat[0].reshape(6, 4), flat[1].reshape(6, 4), [(0, 0)]).fingerprint()


def test_only_the_changed_blocks_are_digested_again():
    rng = np.random.default_rng(2)
    free, costs = _world(rng, h=20)
    base = validate_problem(free, costs, [(0, 0)])
    base.fingerprint()
    costs = costs.copy()
    costs[0, 7, 3] += 1 if free[7, 3] else 0
    free = free.copy()
    free[13, 11] = not free[13, 11]
    inc = validate_problem(free, costs, [(0, 0)], previous=base)
    digests = inc._memo['digests']
    # Two rows a block: rows 6-7 and 12-13 are digested again, the other 8 blocks reused.
    stale = [b for b, d in enumerate(digests) if d is None]
    assert stale == ([3] if free[7, 3] else []) + [6]
    assert [d for b, d in enumerate(digests) if b not in stale] == [
        d for b, d in enumerate(base._memo['digests']) if b not in stale]
    assert inc.fingerprint() == validate_problem(free, costs, [(0, 0)]).fingerprint()
    # The previous problem keeps its own digests (the list is not shared).
    assert None not in base._memo['digests']


def test_costs_on_obstacles_do_not_count_and_other_dtypes_validate_fully():
    rng = np.random.default_rng(3)
    free, costs = _world(rng)
    base = validate_problem(free, costs, [(0, 0)])
    noisy = costs.copy()
    noisy[0][~free] = -7    # ignored on obstacles, as a full validation does
    inc = validate_problem(free, noisy, [(0, 0)], previous=base)
    _same_problem(inc, base)
    assert inc.fingerprint() == base.fingerprint()
    for other in (costs.astype(np.int32), costs.astype(float), costs[0].tolist(),
                  np.ma.masked_array(costs, mask=False)):
        _same_problem(validate_problem(free, other, [(0, 0)], previous=base), base)
    masked = np.ma.masked_array(costs, mask=np.zeros(costs.shape, bool))
    masked.mask[0, 1, 1] = True
    with pytest.raises(InvalidGrid, match='masked'):
        validate_problem(free, masked, [(0, 0)], previous=base)


def test_a_bad_changed_cell_raises_what_a_full_validation_raises():
    rng = np.random.default_rng(4)
    free, costs = _world(rng)
    base = validate_problem(free, costs, [(0, 0)])
    bad = costs.copy()
    cell = tuple(int(v) for v in np.argwhere(free)[7])
    bad[(0, *cell)] = -3
    with pytest.raises(InvalidGrid) as full:
        validate_problem(free, bad, [(0, 0)])
    with pytest.raises(InvalidGrid) as inc:
        validate_problem(free, bad, [(0, 0)], previous=base)
    assert str(inc.value) == str(full.value) and f'({cell[0]}, {cell[1]})' in str(inc.value)
    # A cost that could overflow a path sum: the bound of the changed cells sends it to the
    # full check, which raises as always; a large one that still fits is taken.
    huge = costs.copy()
    huge[(0, *cell)] = -(-2 ** 62 // int(free.sum()))
    with pytest.raises(InvalidGrid, match='overflow') as full:
        validate_problem(free, huge, [(0, 0)])
    with pytest.raises(InvalidGrid, match='overflow') as inc:
        validate_problem(free, huge, [(0, 0)], previous=base)
    assert str(inc.value) == str(full.value)
    huge[(0, *cell)] -= 1
    fits = validate_problem(free, huge, [(0, 0)], previous=base)
    _same_problem(fits, validate_problem(free, huge, [(0, 0)]))
    # The huge cost goes again: the bound stays (it may exceed the largest cost) ...
    back = validate_problem(free, costs, [(0, 0)], previous=fits)
    assert back._memo['cost_bound'][0] == huge[(0, *cell)] > int(costs.max())
    # ... until it fails the check (one more free cell): the full validation takes it, exactly.
    wider = free.copy()
    wider[tuple(np.argwhere(~free)[0])] = True
    again = validate_problem(wider, costs, [(0, 0)], previous=back)
    _same_problem(again, validate_problem(wider, costs, [(0, 0)]))
    assert again._memo['cost_bound'] == (int(np.where(wider, costs[0], 0).max()),)
    # The previous problem is unchanged by all of it.
    _same_problem(base, validate_problem(free, costs, [(0, 0)]))


def test_a_database_built_with_previous_carries_the_fingerprint_of_its_inputs():
    rng = np.random.default_rng(6)
    free, costs = _world(rng, h=14, w=16)
    db = build_database(free, costs[0], [(0, 0)], kernel='numpy')
    for _ in range(4):
        free, costs = _change(rng, free, costs)
        new = build_database(free, costs[0], [(0, 0)], previous=db, kernel='numpy')
        assert new.fingerprint == database_fingerprint(free, costs[0], [(0, 0)])
        assert new.same_labels(build_database(free, costs[0], [(0, 0)], kernel='numpy'))
        db = new
