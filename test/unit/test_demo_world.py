"""The built-in demo world: shipped files, generator, locating the files, other scenes."""

import math
import os
import shutil
import sys

from cellmap_planner import build_database
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.io.demo_world import (binary_scene, DEMO_SIZE, demo_world_dir,
                                           generate_demo_world, load_demo_world,
                                           smooth_terrain, write_demo_world)
from cellmap_planner.io.maps import MapFileError
import numpy as np
import pytest
from reference import walk_route

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHIPPED = os.path.join(REPO, 'config', 'demo_world')


def assert_same_world(a, b):
    np.testing.assert_array_equal(a.grid.occupancy, b.grid.occupancy)
    np.testing.assert_array_equal(a.cost, b.cost)
    assert a.cost.dtype == b.cost.dtype == np.int64
    assert a.grid.resolution == b.grid.resolution
    assert a.grid.origin == b.grid.origin
    assert a.goal_cell == b.goal_cell and a.start_cell == b.start_cell
    assert a.goal_xy == b.goal_xy and a.start_xy == b.start_xy


def test_shipped_files_equal_the_generator():
    assert_same_world(load_demo_world(SHIPPED), generate_demo_world())


def test_written_files_round_trip(tmp_path):
    world = generate_demo_world()
    written = write_demo_world(tmp_path / 'w', world)
    assert sorted(os.path.basename(p) for p in written) == [
        'demo_cost.pgm', 'demo_cost.yaml', 'demo_world.pgm', 'demo_world.yaml',
        'demo_world_info.yaml']
    assert_same_world(load_demo_world(tmp_path / 'w'), world)
    # The shipped files are byte for byte what the generator writes.
    for path in written:
        with open(path, 'rb') as a, open(os.path.join(SHIPPED, os.path.basename(path)),
                                         'rb') as b:
            assert a.read() == b.read(), os.path.basename(path)


def test_demo_world_layout():
    world = load_demo_world(SHIPPED)
    grid = world.grid
    assert grid.shape == (DEMO_SIZE, DEMO_SIZE) == (117, 117)
    assert grid.resolution == 0.1 and grid.origin == (0.0, 0.0, 0.0)
    free = world.free
    assert 0.8 * free.size < free.sum() < free.size
    assert world.cost.min() == 0 and world.cost[free].max() == 100
    assert not world.cost[~free].any()
    for cell, xy in ((world.goal_cell, world.goal_xy), (world.start_cell, world.start_xy)):
        assert free[cell]
        assert all(math.isclose(a, b) for a, b in zip(grid.cell_to_world(*cell), xy))
        assert grid.world_to_cell(*xy) == cell
    # Far apart: more than 8 m between start and goal.
    assert math.dist(world.goal_xy, world.start_xy) > 8.0


def test_demo_world_front_is_interesting_and_re_walks():
    world = load_demo_world(SHIPPED)
    db = build_database(world.free, world.cost, [world.goal_cell])
    q = db.query(world.start_cell)
    # Designed for a front of tens to a few hundred vectors.
    assert 30 <= len(q.front) <= 400
    assert all(c >= 1 for c in q.counts)
    for vector, route in zip(q.front, q.routes):
        assert walk_route(world.free, world.cost, [world.goal_cell], route,
                          start=world.start_cell) == tuple(int(v) for v in vector)


def test_generator_is_deterministic_and_seeded():
    a, b = generate_demo_world(), generate_demo_world()
    assert_same_world(a, b)
    other = generate_demo_world(seed=1)
    assert not np.array_equal(other.cost, a.cost)


def _without_ament_index():
    """Return where the files are found with no ament index: a pip install, else the source."""
    pip_share = os.path.join(sys.prefix, 'share', 'cellmap_planner', 'config', 'demo_world')
    return pip_share if os.path.isdir(pip_share) else SHIPPED


def test_finds_the_files_without_an_ament_index(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert os.path.samefile(demo_world_dir(), _without_ament_index())
    assert_same_world(load_demo_world(), generate_demo_world())


def _fake_prefix(root, with_world):
    index = root / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'cellmap_planner').write_text('')
    share = root / 'share' / 'cellmap_planner'
    share.mkdir(parents=True)
    if with_world:
        write_demo_world(share / 'config' / 'demo_world', binary_scene())
    return share


def test_prefers_the_installed_share_folder(tmp_path, monkeypatch):
    pytest.importorskip('ament_index_python')
    share = _fake_prefix(tmp_path, with_world=True)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert os.path.samefile(demo_world_dir(), share / 'config' / 'demo_world')
    assert load_demo_world().name == binary_scene().name


def test_falls_back_when_the_share_folder_has_no_world(tmp_path, monkeypatch):
    pytest.importorskip('ament_index_python')
    _fake_prefix(tmp_path, with_world=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert os.path.samefile(demo_world_dir(), _without_ament_index())


def test_broken_demo_world_files(tmp_path):
    folder = tmp_path / 'w'
    shutil.copytree(SHIPPED, folder)
    info = folder / 'demo_world_info.yaml'
    text = info.read_text()
    info.write_text(text.replace('cell: [105, 105]', 'cell: [105]'))
    with pytest.raises(MapFileError) as err:
        load_demo_world(folder)
    assert err.value.field == 'goal'
    info.write_text(text.replace('map: demo_world.yaml', 'map: gone.yaml'))
    with pytest.raises(MapFileError) as err:
        load_demo_world(folder)
    assert 'gone.yaml' in str(err.value)
    with pytest.raises(MapFileError):
        load_demo_world(tmp_path / 'nothing here')


def test_binary_scene():
    scene = binary_scene()
    assert set(np.unique(scene.cost)) <= {0, 1}
    assert scene.cost.sum() > 0
    assert not scene.cost[~scene.free].any()
    assert scene.free[scene.goal_cell] and scene.free[scene.start_cell]
    np.testing.assert_array_equal(binary_scene().cost, scene.cost)
    q = build_database(scene.free, scene.cost, [scene.goal_cell]).query(scene.start_cell)
    # A real trade-off: shorter routes cross more marked cells.
    assert len(q.front) >= 2
    assert list(q.front[:, 1]) == sorted(q.front[:, 1], reverse=True)
    with pytest.raises(InvalidParameter):
        binary_scene(size=5)


def test_smooth_terrain():
    t = smooth_terrain((30, 40), seed=3, max_cost=20)
    assert t.shape == (30, 40) and t.dtype == np.int64
    assert t.min() == 0 and t.max() == 20
    np.testing.assert_array_equal(t, smooth_terrain((30, 40), seed=3, max_cost=20))
    assert not np.array_equal(t, smooth_terrain((30, 40), seed=4, max_cost=20))
    # Smooth: neighbouring cells differ by a small part of the range.
    assert np.abs(np.diff(smooth_terrain((100, 100), seed=1), axis=0)).max() <= 15
    for bad in ({'shape': (0, 3)}, {'shape': 'big'}, {'shape': (3, 3), 'max_cost': -1}):
        with pytest.raises(InvalidParameter):
            smooth_terrain(**bad)
