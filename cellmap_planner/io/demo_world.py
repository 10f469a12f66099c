"""
The built-in demo world, synthetic terrain and the paper's binary scene.

The demo world is the paper's setting: a 117 x 117 terrain at 0.1 m per
cell (11.7 m square, origin (0, 0, 0)) whose cost is the terrain height
scaled to 0..100, with a few obstacle walls and clusters, a goal near the
top right and a start near the bottom left.  :func:`generate_demo_world`
builds it deterministically; the same world is shipped as files in
``config/demo_world/`` (a map_server map, a raw-mode cost image and
``demo_world_info.yaml`` with the goal and start), and
:func:`load_demo_world` reads those files, so every tool uses the files and
a test checks that they equal the generator's output.

Regenerate the files with ``python -m cellmap_planner.io.demo_world DIR``.
"""

from dataclasses import dataclass
import os
import sys

import numpy as np
import yaml

from .maps import GridMap, load_cost, load_map, MapFileError, save_map
from ..conventions import OCCUPANCY_FREE, OCCUPANCY_OCCUPIED
from ..errors import InvalidParameter

__all__ = [
    'DEMO_SEED', 'DEMO_SIZE', 'DemoWorld', 'binary_scene', 'demo_world_dir',
    'generate_demo_world', 'load_demo_world', 'smooth_terrain', 'write_demo_world',
]

#: Side of the demo world in cells (the paper's 117 x 117).
DEMO_SIZE = 117
#: Seed of the demo world's terrain and obstacle clusters.
DEMO_SEED = 6
#: Side of a demo world cell [m].
DEMO_RESOLUTION = 0.1

_INFO_FILE = 'demo_world_info.yaml'
_MAP_FILE = 'demo_world.yaml'
_COST_FILE = 'demo_cost.yaml'


@dataclass(frozen=True, eq=False)
class DemoWorld:
    """
    A map with one terrain cost layer, a goal and a start.

    Attributes
    ----------
    grid : GridMap
        The occupancy grid (row 0 = lowest y).
    cost : ndarray of int64, shape (H, W)
        Terrain cost 0..100 of every free cell (0 on obstacles).
    goal_cell, start_cell : tuple of int
        ``(row, col)`` of the default goal and start.
    goal_xy, start_xy : tuple of float
        The same cells' centres in world coordinates [m].
    name : str
        A short description.

    """

    grid: GridMap
    cost: np.ndarray
    goal_cell: tuple
    start_cell: tuple
    goal_xy: tuple
    start_xy: tuple
    name: str = 'demo world'

    @property
    def free(self):
        """Return the free cells of the grid with its default threshold, bool (H, W)."""
        return self.grid.free()


def _centre(grid, cell):
    # Rounded to 1e-9 m so that the value survives a round trip through YAML unchanged.
    return tuple(round(v, 9) for v in grid.cell_to_world(*cell))


def smooth_terrain(shape, seed=0, max_cost=100, hills=14):
    """
    Return a smooth synthetic terrain: int64 heights 0..max_cost of shape ``shape``.

    A sum of ``hills`` Gaussian hills and hollows with random centres, widths
    and heights (``np.random.default_rng(seed)``), scaled to 0..max_cost and
    rounded.  Deterministic for a given seed.
    """
    try:
        height, width = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise InvalidParameter(f'shape: expected (H, W), got {shape!r}') from None
    if height < 1 or width < 1:
        raise InvalidParameter(f'shape: expected positive (H, W), got {shape!r}')
    if isinstance(max_cost, bool) or not isinstance(max_cost, (int, np.integer)) \
            or max_cost < 0:
        raise InvalidParameter(f'max_cost: expected a non-negative integer, got {max_cost!r}')
    rng = np.random.default_rng(seed)
    rows = np.arange(height, dtype=np.float64)[:, None]
    cols = np.arange(width, dtype=np.float64)[None, :]
    size = float(max(height, width))
    z = np.zeros((height, width))
    for _ in range(int(hills)):
        r0, c0 = rng.uniform(0, height), rng.uniform(0, width)
        sigma = rng.uniform(0.06, 0.22) * size
        amp = rng.uniform(0.3, 1.0) * (1.0 if rng.uniform() < 0.75 else -1.0)
        z += amp * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / (2.0 * sigma ** 2))
    z -= z.min()
    top = z.max()
    if top > 0:
        z /= top
    return np.rint(z * max_cost).astype(np.int64)


def _demo_obstacles(size, rng):
    """Return the demo world's obstacles, bool (size, size), row 0 at the bottom."""
    blocked = np.zeros((size, size), dtype=bool)
    # Three walls across the diagonal from the start to the goal, each with a gap,
    # so that routes choose between going through a gap and around a wall end.
    blocked[33:36, 12:78] = True
    blocked[33:36, 40:46] = False
    blocked[44:104, 82:85] = True
    blocked[68:74, 82:85] = False
    blocked[60:63, 38:72] = True
    blocked[60:63, 52:56] = False
    # Clusters of round boulders.
    rows = np.arange(size)[:, None]
    cols = np.arange(size)[None, :]
    clusters = ((90, 30, 10, 7), (50, 100, 8, 6), (18, 55, 7, 5), (80, 60, 6, 4))
    for r0, c0, spread, count in clusters:
        for _ in range(count):
            r = r0 + rng.normal(0, spread)
            c = c0 + rng.normal(0, spread)
            radius = rng.uniform(1.5, 3.5)
            blocked |= (rows - r) ** 2 + (cols - c) ** 2 <= radius ** 2
    return blocked


def generate_demo_world(seed=DEMO_SEED):
    """
    Build the demo world from scratch (deterministic for a given seed).

    Returns
    -------
    DemoWorld
        With the shipped world's goal ``(105, 105)`` and start ``(10, 8)``.

    """
    size = DEMO_SIZE
    rng = np.random.default_rng(seed)
    heights = smooth_terrain((size, size), seed=rng.integers(2 ** 31), max_cost=100, hills=30)
    blocked = _demo_obstacles(size, rng)
    goal_cell, start_cell = (105, 105), (10, 8)
    for cell in (goal_cell, start_cell):
        blocked[cell[0] - 2:cell[0] + 3, cell[1] - 2:cell[1] + 3] = False
    occupancy = np.where(blocked, OCCUPANCY_OCCUPIED, OCCUPANCY_FREE).astype(np.int8)
    grid = GridMap(occupancy, DEMO_RESOLUTION, (0.0, 0.0, 0.0))
    cost = np.where(blocked, 0, heights).astype(np.int64)
    return DemoWorld(grid, cost, goal_cell, start_cell, _centre(grid, goal_cell),
                     _centre(grid, start_cell), name=f'demo world (seed {seed})')


def binary_scene(size=40, seed=2):
    """
    Return a scene like the paper's binary example: cost 1 on marked cells, 0 elsewhere.

    A ``size`` x ``size`` grid (1 m cells) with a few rectangular obstacles,
    rectangular patches of cost 1 (the paper's magenta cells) between the
    start (bottom left) and the goal (top right), and cost 0 elsewhere.  On the
    default scene shorter routes cross more cost-1 cells: a front of several
    vectors.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 12:
        raise InvalidParameter(f'size: expected an integer of at least 12, got {size!r}')
    rng = np.random.default_rng(seed)
    blocked = np.zeros((size, size), dtype=bool)
    marked = np.zeros((size, size), dtype=bool)
    for _ in range(max(2, size // 8)):
        h, w = rng.integers(2, max(3, size // 5), size=2)
        r, c = rng.integers(0, size - h), rng.integers(0, size - w)
        blocked[r:r + h, c:c + w] = True
    for _ in range(max(3, 2 * size // 5)):
        h, w = rng.integers(2, max(3, size // 4), size=2)
        r, c = rng.integers(0, size - h), rng.integers(0, size - w)
        marked[r:r + h, c:c + w] = True
    goal_cell, start_cell = (size - 3, size - 3), (2, 2)
    for cell in (goal_cell, start_cell):
        blocked[cell[0] - 1:cell[0] + 2, cell[1] - 1:cell[1] + 2] = False
    occupancy = np.where(blocked, OCCUPANCY_OCCUPIED, OCCUPANCY_FREE).astype(np.int8)
    grid = GridMap(occupancy, 1.0, (0.0, 0.0, 0.0))
    cost = np.where(marked & ~blocked, 1, 0).astype(np.int64)
    return DemoWorld(grid, cost, goal_cell, start_cell, _centre(grid, goal_cell),
                     _centre(grid, start_cell), name=f'binary scene {size} x {size}')


def write_demo_world(folder, world=None):
    """
    Write a demo world as files in ``folder`` (created if needed).

    ``demo_world.yaml`` + ``.pgm`` (trinary map), ``demo_cost.yaml`` +
    ``.pgm`` (raw mode: the pixel value is the cost 0..100) and
    ``demo_world_info.yaml`` (goal and start in cells and metres).
    Returns the list of files written.
    """
    world = generate_demo_world() if world is None else world
    os.makedirs(folder, exist_ok=True)
    written = [os.path.join(folder, _MAP_FILE)]
    written.append(save_map(written[0], world.grid, mode='trinary'))
    cost_grid = GridMap(world.cost.astype(np.int8), world.grid.resolution, world.grid.origin,
                        world.grid.frame_id)
    written.append(os.path.join(folder, _COST_FILE))
    written.append(save_map(written[-1], cost_grid, mode='raw'))
    info = {
        'name': world.name,
        'generator': 'cellmap_planner.io.demo_world.generate_demo_world',
        'map': _MAP_FILE,
        'cost': _COST_FILE,
        'cost_encoding': 'raw: pixel value = terrain cost 0..100',
        'goal': {'cell': [int(v) for v in world.goal_cell],
                 'xy': [float(v) for v in world.goal_xy]},
        'start': {'cell': [int(v) for v in world.start_cell],
                  'xy': [float(v) for v in world.start_xy]},
    }
    written.append(os.path.join(folder, _INFO_FILE))
    with open(written[-1], 'w', encoding='utf-8') as stream:
        stream.write('# The built-in demo world (written by cellmap_planner.io.demo_world).\n'
                     '# Cells are (row, col) with row 0 at the lowest y; xy are cell centres'
                     ' [m].\n')
        yaml.safe_dump(info, stream, sort_keys=False, default_flow_style=None)
    return written


def _candidate_dirs():
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('cellmap_planner')
        dirs.append(os.path.join(share, 'config', 'demo_world'))
    except (ImportError, LookupError, OSError, ValueError):
        # Not in an ament prefix on AMENT_PREFIX_PATH (a plain pip install, or none).
        pass
    # `pip install .` puts setup.py's data_files under the environment's prefix.
    dirs.append(os.path.join(sys.prefix, 'share', 'cellmap_planner', 'config', 'demo_world'))
    # A source checkout (`pip install -e` installs no data files).
    here = os.path.dirname(os.path.abspath(__file__))
    dirs.append(os.path.join(os.path.dirname(os.path.dirname(here)), 'config', 'demo_world'))
    return dirs


def demo_world_dir():
    """
    Return the folder holding the shipped demo world files.

    The installed share folder (found by ``ament_index_python``, or under
    ``sys.prefix`` for a plain pip install) when it has them, else
    ``config/demo_world`` next to the package source.
    """
    dirs = _candidate_dirs()
    for folder in dirs:
        if os.path.isfile(os.path.join(folder, _INFO_FILE)):
            return folder
    raise MapFileError(dirs[-1], None, 'demo world files not found (looked in '
                       f'{", ".join(dirs)})')


def _info_cell(info, path, key):
    try:
        entry = info[key]
        cell = tuple(int(v) for v in entry['cell'])
        xy = tuple(float(v) for v in entry['xy'])
    except (KeyError, TypeError, ValueError):
        raise MapFileError(path, key, 'expected {cell: [row, col], xy: [x, y]}') from None
    if len(cell) != 2 or len(xy) != 2:
        raise MapFileError(path, key, 'expected {cell: [row, col], xy: [x, y]}')
    return cell, xy


def load_demo_world(folder=None):
    """
    Load the shipped demo world (or the one in ``folder``) from its files.

    Returns
    -------
    DemoWorld

    Raises
    ------
    MapFileError
        When the files are missing or malformed.

    """
    folder = demo_world_dir() if folder is None else os.fspath(folder)
    info_path = os.path.join(folder, _INFO_FILE)
    try:
        with open(info_path, 'r', encoding='utf-8') as stream:
            info = yaml.safe_load(stream)
    except FileNotFoundError:
        raise MapFileError(info_path, None, 'file not found') from None
    except (OSError, yaml.YAMLError) as exc:
        raise MapFileError(info_path, None, f'cannot read ({exc})') from None
    if not isinstance(info, dict):
        raise MapFileError(info_path, None, 'expected a YAML mapping')
    for key in ('map', 'cost'):
        if not isinstance(info.get(key), str):
            raise MapFileError(info_path, key, 'expected a file name')
    grid = load_map(os.path.join(folder, info['map']))
    cost = load_cost(os.path.join(folder, info['cost']), grid)
    goal_cell, goal_xy = _info_cell(info, info_path, 'goal')
    start_cell, start_xy = _info_cell(info, info_path, 'start')
    return DemoWorld(grid, cost, goal_cell, start_cell, goal_xy, start_xy,
                     name=str(info.get('name', 'demo world')))


def _main(argv=None):
    import argparse
    parser = argparse.ArgumentParser(description='Write the built-in demo world files.')
    parser.add_argument('folder', help='output folder, e.g. config/demo_world')
    args = parser.parse_args(argv)
    for path in write_demo_world(args.folder):
        print(path)


if __name__ == '__main__':
    _main()
