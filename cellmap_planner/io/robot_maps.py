"""
Nav2-like robot maps: a warehouse floor with an inflation cost layer (numpy only, no ROS).

A Nav2 map has 0.05 m cells, and the cost a planner sees is an inflation
layer: 0 in open space, rising steeply near obstacles.  The generator here
makes such maps for benchmarks and tests, deterministically from a seed:

- :func:`warehouse_map`: outer walls, rows of racks 1 m deep with aisles of
  about 2.5 m between them, cross aisles between rack segments, pillars and
  some clutter (pallets, boxes) in the open areas;
- :func:`inflation_cost`: the cost of every cell from its Euclidean distance
  ``d`` [m] to the nearest obstacle, the rule of Nav2's inflation layer on
  the 0..100 scale: 100 up to the inscribed radius (0.25 m),
  ``floor(99 * exp(-3 (d - 0.25)))`` beyond (Nav2 truncates too), 0 past
  the inflation radius (Nav2's default 0.55 m; a parameter, ``None`` for
  none).  Lethal cells are obstacles (not free);
- :func:`nav2_costmap_grid`: what Nav2 publishes of such a costmap as an
  OccupancyGrid (100 lethal, 99 inscribed, 0..98 inflation);
- :func:`distance_to_obstacles`: that distance, exact up to a cut-off.

Rows are map rows (row 0 at the lowest y, as everywhere in the package).
"""

from dataclasses import dataclass
import math

import numpy as np

from ..conventions import NAV2_COSTMAP_INSCRIBED, NAV2_COSTMAP_LETHAL
from ..errors import InvalidParameter

__all__ = ['RobotMap', 'distance_to_obstacles', 'inflation_cost', 'nav2_costmap_grid',
           'office_map', 'warehouse_map']

#: Cell side of a Nav2 map [m].
NAV2_RESOLUTION = 0.05
#: Inscribed radius of the robot [m]: cost 100 up to it.
INSCRIBED_RADIUS = 0.25
#: Decay of the inflation cost beyond the inscribed radius [1/m] (Nav2's default).
COST_SCALING = 3.0
#: Distance beyond which the inflation cost is 0 [m] (Nav2's default).
INFLATION_RADIUS = 0.55


@dataclass(frozen=True, eq=False)
class RobotMap:
    """
    A generated robot map with its inflation cost and two far-apart open cells.

    Attributes
    ----------
    free : ndarray of bool, shape (H, W)
        True where the robot may be (everything but lethal cells).
    cost : ndarray of int64, shape (H, W)
        Inflation cost 0..100 of every free cell (0 on obstacles).
    resolution : float
        Cell side [m].
    goal, start : tuple of int
        ``(row, col)`` of a free cell in the loading area near one corner
        and of one near the opposite corner, both at zero cost.
    name : str
        What the map is (kind, size, seed).

    """

    free: np.ndarray
    cost: np.ndarray
    resolution: float
    goal: tuple
    start: tuple
    name: str


def distance_to_obstacles(obstacles, max_cells):
    """
    Return the Euclidean distance [cells] of every cell to the nearest obstacle cell.

    Exact wherever it is at most ``max_cells``; elsewhere some value above
    ``max_cells`` (cells farther away need not be told apart).  Outside the
    grid counts as free.  Separable: the vertical distance per column by two
    sweeps, then the minimum over the horizontal offsets within the cut-off.
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    h, w = obstacles.shape
    far = max_cells + 1
    vertical = np.where(obstacles, 0, far).astype(np.int64)
    for r in range(1, h):
        np.minimum(vertical[r], vertical[r - 1] + 1, out=vertical[r])
    for r in range(h - 2, -1, -1):
        np.minimum(vertical[r], vertical[r + 1] + 1, out=vertical[r])
    np.minimum(vertical, far, out=vertical)
    square = vertical ** 2
    best = np.full((h, w), far * far, dtype=np.int64)
    for dx in range(-min(max_cells, w - 1), min(max_cells, w - 1) + 1):
        lo, hi = max(0, -dx), min(w, w - dx)
        np.minimum(best[:, lo:hi], square[:, lo + dx:hi + dx] + dx * dx, out=best[:, lo:hi])
    return np.sqrt(best.astype(np.float64))


def inflation_cost(obstacles, resolution=NAV2_RESOLUTION, *, inscribed_radius=INSCRIBED_RADIUS,
                   cost_scaling=COST_SCALING, inflation_radius=INFLATION_RADIUS):
    """
    Return the Nav2-like inflation cost 0..100 of every cell (int64, 0 on obstacles).

    100 where the distance ``d`` [m] to the nearest obstacle is at most
    ``inscribed_radius``, ``floor(99 * exp(-cost_scaling * (d - inscribed_radius)))``
    up to ``inflation_radius`` and 0 beyond it, as Nav2's inflation layer
    does (``None``: no cut-off; the cost then truncates to 0 from about
    1.78 m on with the default scaling).
    """
    if not (resolution > 0 and inscribed_radius >= 0 and cost_scaling > 0
            and (inflation_radius is None or inflation_radius >= inscribed_radius)):
        raise InvalidParameter(f'inflation_cost: resolution {resolution!r} and cost_scaling '
                               f'{cost_scaling!r} must be positive, inscribed_radius '
                               f'{inscribed_radius!r} not negative and inflation_radius '
                               f'{inflation_radius!r} None or not below it')
    obstacles = np.asarray(obstacles, dtype=bool)
    # Beyond this distance the cost is 0: cut off, or truncated.
    reach = inscribed_radius + math.log(99.0) / cost_scaling
    if inflation_radius is not None:
        reach = min(reach, inflation_radius)
    d = distance_to_obstacles(obstacles, int(math.ceil(reach / resolution)) + 1) * resolution
    decayed = np.floor(99.0 * np.exp(-cost_scaling * np.maximum(d - inscribed_radius, 0.0)))
    cost = np.where(d <= inscribed_radius, 100, np.where(d <= reach, decayed, 0))
    cost = cost.astype(np.int64)
    cost[obstacles] = 0
    return cost


def nav2_costmap_grid(obstacles, resolution=NAV2_RESOLUTION, **inflation):
    """
    Return the OccupancyGrid values Nav2 publishes of the costmap of ``obstacles`` (int8).

    Obstacles are lethal (100), cells within the inscribed radius inscribed
    (99), the others their :func:`inflation_cost` (0..98; ``inflation`` are
    its keyword arguments).  The node's ``cost_format: nav2_costmap`` reads
    it back as obstacles and terrain cost.
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    cost = inflation_cost(obstacles, resolution, **inflation)
    return np.where(obstacles, NAV2_COSTMAP_LETHAL,
                    np.where(cost >= 100, NAV2_COSTMAP_INSCRIBED, cost)).astype(np.int8)


def warehouse_map(shape=(400, 400), *, seed=0, resolution=NAV2_RESOLUTION, rack_depth=1.0,
                  aisle_width=2.5, segment_length=8.0, cross_aisle=3.0, margin=2.5,
                  wall=0.2, pillar_spacing=10.0, clutter_per_100m2=1.5,
                  inflation_radius=INFLATION_RADIUS):
    """
    Return a warehouse floor as a :class:`RobotMap` (deterministic for a seed).

    Parameters
    ----------
    shape : (int, int)
        Rows and columns of the map.
    seed : int
        Seed of the random parts (segment offsets, gaps, clutter).
    resolution : float
        Cell side [m].
    rack_depth, aisle_width : float
        Depth of a rack row and width of the aisle between two rows [m].
    segment_length, cross_aisle : float
        Mean length of a rack segment and width of the cross aisles
        between segments [m].
    margin : float
        Open loading area along the walls [m].
    wall : float
        Thickness of the outer walls [m].
    pillar_spacing : float
        Distance between the building's pillars (0.4 m square) [m].
    clutter_per_100m2 : float
        Pallets and boxes (0.3 to 1.2 m) dropped in the open areas, per 100 m2.
    inflation_radius : float or None
        Cut-off of the inflation cost [m] (see :func:`inflation_cost`).

    """
    h, w, rng, cells, obstacles, t = _walled_floor('warehouse_map', shape, seed, resolution,
                                                   wall)
    m = cells(margin) + t
    depth, period = cells(rack_depth), cells(rack_depth) + cells(aisle_width)
    # Rack rows run along the columns, between the loading areas.
    for top in range(m, h - m - depth + 1, period):
        c = m + int(rng.integers(0, cells(cross_aisle)))
        while c < w - m:
            length = cells(segment_length * rng.uniform(0.6, 1.4))
            obstacles[top:top + depth, c:min(c + length, w - m)] = True
            c += length + cells(cross_aisle * rng.uniform(0.8, 1.2))
    side = cells(0.4)
    step = cells(pillar_spacing)
    for r in range(t + step // 2, h - t - side, step):
        for c in range(t + step // 2, w - t - side, step):
            obstacles[r:r + side, c:c + side] = True
    # Clutter only where it leaves the aisles passable: open cells far from racks.
    open_space = _far_from(obstacles, cells(1.5))
    area = h * w * resolution ** 2
    for _ in range(int(rng.poisson(clutter_per_100m2 * area / 100.0))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        if not open_space[r, c]:
            continue
        bh, bw = (cells(rng.uniform(0.3, 1.2)) for _ in range(2))
        obstacles[r:r + bh, c:c + bw] = True
    free = ~obstacles
    cost = inflation_cost(obstacles, resolution, inflation_radius=inflation_radius)
    goal = _open_cell_near(free, cost, (h - 1 - m // 2, m // 2))
    start = _open_cell_near(free, cost, (m // 2, w - 1 - m // 2))
    return RobotMap(free, cost, float(resolution), goal, start,
                    f'warehouse {h} x {w} cells of {resolution:g} m, seed {seed}')


def office_map(shape=(400, 400), *, seed=0, resolution=NAV2_RESOLUTION, room=(4.0, 5.0),
               corridor=2.0, wall=0.15, door=0.9, connecting_doors=0.4, desks_per_room=2,
               inflation_radius=INFLATION_RADIUS):
    """
    Return an office floor as a :class:`RobotMap` (deterministic for a seed).

    Rows of rooms ``room`` = (depth, width) [m] on both sides of corridors
    ``corridor`` [m] wide, walls ``wall`` [m] thick; every room has a door
    ``door`` [m] wide to its corridor, and a door to the next room of its
    row with probability ``connecting_doors``; corridors of the same width
    along the left and right walls join them all.  Desks (0.8 x 1.6 m) stand
    in the middle part of a room, away from its walls, so doors stay passable.
    The cost is :func:`inflation_cost`; goal and start are open cells near
    opposite corners (in the corridors or rooms there).
    """
    h, w, rng, cells, obstacles, t = _walled_floor('office_map', shape, seed, resolution, wall)
    depth, width, hall, gap = cells(room[0]), cells(room[1]), cells(corridor), cells(door)
    # Down the map: a row of rooms (doors in its bottom wall), a corridor, a row of rooms
    # (doors in its top wall), and again.
    top = t
    while top + 2 * depth + hall <= h - t:
        for band, door_at_bottom in ((top, True), (top + depth + hall, False)):
            obstacles[band:band + t] = True
            obstacles[band + depth - t:band + depth] = True
            wall_row = band + depth - t if door_at_bottom else band
            for c in range(t, w - t, width):
                right = min(c + width, w - t)
                obstacles[band:band + depth, c:c + t] = True
                if right - c > gap + 2 * t:
                    d = c + t + int(rng.integers(0, right - c - gap - 2 * t + 1))
                    obstacles[wall_row:wall_row + t, d:d + gap] = False
                if c > t and rng.random() < connecting_doors and depth > gap + 2 * t:
                    r = band + t + int(rng.integers(0, depth - gap - 2 * t + 1))
                    obstacles[r:r + gap, c:c + t] = False
                for _ in range(int(desks_per_room)):
                    dh, dw = (cells(0.8), cells(1.6)) if rng.random() < 0.5 else \
                        (cells(1.6), cells(0.8))
                    lo_r, hi_r = band + cells(1.0), band + depth - cells(1.0) - dh
                    lo_c, hi_c = c + cells(1.0), right - cells(1.0) - dw
                    if hi_r > lo_r and hi_c > lo_c:
                        r0 = int(rng.integers(lo_r, hi_r))
                        c0 = int(rng.integers(lo_c, hi_c))
                        obstacles[r0:r0 + dh, c0:c0 + dw] = True
        top += 2 * depth + hall
    # Side corridors join the corridors (and the rooms cut by them) on both ends.
    obstacles[t:h - t, t:t + hall] = False
    obstacles[t:h - t, w - t - hall:w - t] = False
    free = ~obstacles
    cost = inflation_cost(obstacles, resolution, inflation_radius=inflation_radius)
    goal = _open_cell_near(free, cost, (h - 1 - t, t))
    start = _open_cell_near(free, cost, (t, w - 1 - t))
    return RobotMap(free, cost, float(resolution), goal, start,
                    f'office {h} x {w} cells of {resolution:g} m, seed {seed}')


def _walled_floor(name, shape, seed, resolution, wall):
    """
    Return ``(h, w, rng, cells, obstacles, t)``: an empty floor with its outer walls.

    ``cells(metres)`` converts a length to cells (at least one), ``t`` is the
    wall thickness in cells, ``rng`` the generator of ``seed`` (nothing drawn
    yet); ``name`` names the generator in the error of a map under 40 x 40.
    """
    h, w = (int(v) for v in shape)
    if h < 40 or w < 40:
        raise InvalidParameter(f'{name}: shape {shape!r} is too small (40 x 40 at least)')
    rng = np.random.default_rng(seed)

    def cells(metres):
        return max(1, int(round(metres / resolution)))

    obstacles = np.zeros((h, w), dtype=bool)
    t = cells(wall)
    obstacles[:t], obstacles[-t:], obstacles[:, :t], obstacles[:, -t:] = True, True, True, True
    return h, w, rng, cells, obstacles, t


def _far_from(obstacles, cells):
    """Return the cells at least ``cells`` away from every obstacle (Chebyshev)."""
    near = obstacles.copy()
    for _ in range(cells):
        grown = near.copy()
        grown[1:] |= near[:-1]
        grown[:-1] |= near[1:]
        grown[:, 1:] |= near[:, :-1]
        grown[:, :-1] |= near[:, 1:]
        near = grown
    return ~near


def _open_cell_near(free, cost, target):
    """Return the free zero-cost cell nearest ``target`` (else the nearest free cell)."""
    for mask in (free & (cost == 0), free):
        cells = np.argwhere(mask)
        if len(cells):
            i = int(np.argmin(((cells - np.asarray(target)) ** 2).sum(axis=1)))
            return tuple(int(v) for v in cells[i])
    raise InvalidParameter('warehouse_map: the map has no free cell')
