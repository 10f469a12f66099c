"""
The database cache (cellmap_planner.store.db_cache): naming, checks, eviction, bound.

No ROS here: the cache is part of the core.  Every database read back is
compared array by array with the one saved; every damaged file must be
reported, removed and never returned; the directory's size is checked after
every operation against its bound.
"""

import os
import shutil

from cellmap_planner import build_database
from cellmap_planner.errors import (CorruptDatabase, DatabaseFileError, DatabaseTooLarge,
                                    InvalidParameter, StaleDatabase)
from cellmap_planner.store.db_cache import (cache_file_name, DatabaseCache, estimate_file_bytes,
                                            TEMP_MAX_AGE)
from cellmap_planner.store.storage import is_temp_name, TEMP_PREFIX, TEMP_SUFFIX
import numpy as np
import pytest


def make_db(seed, n=10):
    """Return a small database: an n x n grid, 10 % obstacles, costs 0..50, one goal."""
    rng = np.random.default_rng(seed)
    free = rng.random((n, n)) >= 0.1
    free[n - 1, n - 1] = True
    cost = rng.integers(0, 51, (n, n))
    return build_database(free, cost, [(n - 1, n - 1)])


def same(a, b):
    return (a.fingerprint == b.fingerprint and np.array_equal(a.offsets, b.offsets)
            and np.array_equal(a.columns, b.columns))


def files(cache):
    return sorted(os.path.basename(p) for p, _, _ in cache.entries())


def set_mtime(path, t):
    os.utime(path, (t, t))


# --------------------------------------------------------------------------- naming

def test_file_name_is_made_from_the_fingerprint():
    fp = make_db(0).fingerprint
    assert cache_file_name(fp) == f'pareto-{fp}.npz'


@pytest.mark.parametrize('bad', ['', '../../etc/passwd', 'A' * 64, 'a' * 63, 'g' * 64, None, 7,
                                 'a' * 64 + '/x'])
def test_file_name_refuses_anything_but_a_fingerprint(bad):
    with pytest.raises(InvalidParameter, match='fingerprint'):
        cache_file_name(bad)


@pytest.mark.parametrize('max_bytes', [0, -5, True, 1.5, '100', None])
def test_bad_bound_is_refused(tmp_path, max_bytes):
    with pytest.raises(InvalidParameter, match='max_bytes'):
        DatabaseCache(tmp_path, max_bytes)


def test_bad_directory_is_refused(tmp_path):
    with pytest.raises(InvalidParameter, match='directory'):
        DatabaseCache('', 1000)
    with pytest.raises(InvalidParameter, match='directory'):
        DatabaseCache(None, 1000)
    plain = tmp_path / 'a_file'
    plain.write_text('x')
    with pytest.raises(DatabaseFileError, match='a_file'):
        DatabaseCache(plain, 1000)
    with pytest.raises(DatabaseFileError, match='a_file'):
        DatabaseCache(plain / 'below', 1000)


def test_missing_directory_is_created(tmp_path):
    cache = DatabaseCache(tmp_path / 'a' / 'b', 10 ** 6)
    assert (tmp_path / 'a' / 'b').is_dir()
    assert cache.entries() == [] and cache.total_bytes() == 0


# --------------------------------------------------------------------------- round trip

def test_store_then_load_gives_the_same_database(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    db = make_db(1)
    stored = cache.store(db)
    assert stored.path == cache.path(db.fingerprint)
    assert stored.nbytes == os.path.getsize(stored.path) <= estimate_file_bytes(db)
    assert stored.evicted == ()
    got = cache.load(db.fingerprint)
    assert got.rejected is None and got.path == stored.path
    assert same(got.database, db)
    start = tuple(int(v) for v in np.argwhere(db.free)[0])
    q, r = db.query(start), got.database.query(start)
    assert np.array_equal(q.front, r.front) and q.counts == r.counts
    assert np.array_equal(q.coverage, r.coverage)
    assert all(np.array_equal(a, b) for a, b in zip(q.routes, r.routes))


def test_miss_returns_nothing(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    got = cache.load(make_db(2).fingerprint)
    assert got.database is None and got.rejected is None
    assert cache.entries() == []


def test_estimate_is_an_upper_bound_of_the_file_size(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 8)
    for seed, n in ((3, 4), (4, 17), (5, 40)):
        db = make_db(seed, n)
        assert cache.store(db).nbytes <= estimate_file_bytes(db)
    two = build_database(np.ones((9, 9), bool), np.stack([np.arange(81).reshape(9, 9) % 7,
                                                          np.arange(81).reshape(9, 9) % 5]),
                         [(0, 0)])
    assert cache.store(two).nbytes <= estimate_file_bytes(two)


# --------------------------------------------------------------------------- damaged files

def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _flip_middle_byte(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _garbage(path):
    path.write_bytes(b'not a database at all' * 10)


def _empty(path):
    path.write_bytes(b'')


@pytest.mark.parametrize('damage', [_truncate, _flip_middle_byte, _garbage, _empty])
def test_damaged_file_is_reported_removed_and_never_used(tmp_path, damage):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    db = make_db(6)
    path = tmp_path / os.path.basename(cache.store(db).path)
    damage(path)
    got = cache.load(db.fingerprint)
    assert got.database is None
    assert isinstance(got.rejected, CorruptDatabase)
    assert str(path) in str(got.rejected)
    assert not path.exists()
    # Saved again, it is good again.
    cache.store(db)
    assert same(cache.load(db.fingerprint).database, db)


def test_file_of_other_inputs_is_stale(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    db, other = make_db(7), make_db(8)
    src = cache.store(other).path
    shutil.copy(src, cache.path(db.fingerprint))     # the wrong database under db's name
    got = cache.load(db.fingerprint)
    assert got.database is None and isinstance(got.rejected, StaleDatabase)
    assert not os.path.exists(cache.path(db.fingerprint))
    assert same(cache.load(other.fingerprint).database, other)   # the other one is untouched


def test_database_above_max_labels_is_refused_and_kept(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    db = make_db(9)
    cache.store(db)
    with pytest.raises(DatabaseTooLarge) as info:
        cache.load(db.fingerprint, max_labels=db.num_labels - 1)
    assert info.value.labels == db.num_labels
    assert info.value.max_labels == db.num_labels - 1
    assert os.path.exists(cache.path(db.fingerprint))
    assert same(cache.load(db.fingerprint, max_labels=db.num_labels).database, db)


def test_unwritable_target_raises_a_typed_error(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    db = make_db(10)
    os.mkdir(cache.path(db.fingerprint))     # a directory where the file should go
    with pytest.raises(DatabaseFileError, match='cannot save'):
        cache.store(db)
    assert [n for n in os.listdir(tmp_path) if is_temp_name(n)] == []


# --------------------------------------------------------------------------- the bound

def test_least_recently_used_files_are_evicted(tmp_path):
    dbs = [make_db(20 + i, 30) for i in range(3)]
    scratch = DatabaseCache(tmp_path / 'scratch', 10 ** 8)
    sizes = [scratch.store(d).nbytes for d in dbs]
    # Room for the first two and the estimate of the third, less one byte.
    bound = sizes[0] + sizes[1] + estimate_file_bytes(dbs[2]) - 1
    cache = DatabaseCache(tmp_path / 'cache', bound)
    t = 1_000_000.0
    paths = []
    for db in dbs[:2]:
        paths.append(cache.store(db).path)
        set_mtime(paths[-1], t)
        t += 10
    # A hit on the older one makes it the most recently used.
    assert cache.load(dbs[0].fingerprint).database is not None
    assert os.path.getmtime(paths[0]) > t
    stored = cache.store(dbs[2])
    assert stored.evicted == (paths[1],)
    assert files(cache) == sorted(os.path.basename(p) for p in (paths[0], stored.path))
    assert cache.total_bytes() <= cache.max_bytes


def test_database_larger_than_the_bound_is_not_saved(tmp_path):
    db = make_db(30, 20)
    cache = DatabaseCache(tmp_path, estimate_file_bytes(db) - 1)
    stored = cache.store(db)
    assert stored.path is None and stored.nbytes == 0
    assert cache.entries() == []


def test_the_bound_holds_after_every_operation(tmp_path):
    rng = np.random.default_rng(40)
    dbs = [make_db(40 + i, int(rng.integers(4, 30))) for i in range(12)]
    bound = 3 * int(np.median([estimate_file_bytes(d) for d in dbs]))
    cache = DatabaseCache(tmp_path, bound)
    saved = set()
    for step in range(60):
        db = dbs[int(rng.integers(len(dbs)))]
        if rng.random() < 0.6:
            stored = cache.store(db)
            if stored.path is not None:
                saved.add(db.fingerprint)
                assert os.path.exists(stored.path)
        else:
            got = cache.load(db.fingerprint)
            assert got.rejected is None
            assert got.database is None or same(got.database, db)
        assert cache.total_bytes() <= bound, f'step {step}'
    assert saved, 'nothing was ever saved'


def test_temporary_files_count_and_old_ones_are_removed(tmp_path):
    cache = DatabaseCache(tmp_path, 10 ** 7)
    # Named as a save names its temporary file (the one rule of store.storage).
    fresh = tmp_path / f'{TEMP_PREFIX}fresh{TEMP_SUFFIX}'
    stale = tmp_path / f'{TEMP_PREFIX}crashed{TEMP_SUFFIX}'
    foreign = tmp_path / 'notes.txt'
    assert is_temp_name(fresh.name) and not is_temp_name(foreign.name)
    assert not is_temp_name(TEMP_PREFIX[:-1] + TEMP_SUFFIX)
    for p in (fresh, stale, foreign):
        p.write_bytes(b'x' * 1000)
    set_mtime(stale, os.path.getmtime(fresh) - TEMP_MAX_AGE - 60)
    assert cache.total_bytes() == 2000          # both temporaries, not the foreign file
    cache.store(make_db(50))
    assert fresh.exists() and not stale.exists() and foreign.exists()


def test_foreign_files_are_never_touched(tmp_path):
    db = make_db(51)
    cache = DatabaseCache(tmp_path, estimate_file_bytes(db))
    foreign = tmp_path / 'pareto-notours.npz'
    foreign.write_bytes(b'y' * 10 ** 6)
    cache.store(db)
    cache.store(make_db(52))
    assert foreign.exists()
    assert all(os.path.basename(p) != foreign.name for p, _, _ in cache.entries())
