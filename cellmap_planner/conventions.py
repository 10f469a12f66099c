"""
The one place for every convention of the package.

Cells are ``(row, col)``; a grid is a numpy array of shape ``(height, width)``
and the flat index of a cell is ``row * width + col``.  In a
``nav_msgs/OccupancyGrid`` the row is the y index and the column the x index,
so ``data[row * width + col]`` is the cell at ``(row, col)`` and its centre in
the grid frame is ``origin + (index + 0.5) * resolution`` (the convention of
Nav2's ``costmap_2d``).

The values of an occupancy grid (-1 unknown, 0..100) and of a Nav2 costmap
are named here; what they mean for paths (free cells, costs) is
:mod:`cellmap_planner.grid_values`.  Where a grid lies in the world (a
yawed origin) is :mod:`cellmap_planner.geometry`, built on the two
un-rotated primitives here.

The motion model is the paper's: 8-connected, a move may go to any free
neighbour, a straight move has length ``STRAIGHT`` and a diagonal one
``DIAGONAL`` (integers, so that every objective stays exact).
"""

import math

import numpy as np

__all__ = [
    'DEFAULT_DIAGONAL', 'DEFAULT_OCCUPIED_THRESHOLD', 'DEFAULT_STRAIGHT', 'DIAGONAL_MOVES',
    'MOTIONS', 'NAV2_COSTMAP_INSCRIBED', 'NAV2_COSTMAP_LETHAL', 'NAV2_FREE_SPACE',
    'NAV2_INSCRIBED_INFLATED_OBSTACLE', 'NAV2_LETHAL_OBSTACLE', 'NAV2_NO_INFORMATION',
    'OCCUPANCY_FREE', 'OCCUPANCY_OCCUPIED', 'OCCUPANCY_UNKNOWN',
    'cell_to_world', 'flat_index', 'label_dtype', 'motion_steps', 'step_length',
    'unflat_index', 'world_to_cell',
]

#: Length of a straight (horizontal or vertical) move, in tenths of a cell.
DEFAULT_STRAIGHT = 10
#: Length of a diagonal move, in tenths of a cell (the paper rounds sqrt(2) * 10 down).
DEFAULT_DIAGONAL = 14

#: The eight moves ``(d_row, d_col)``: the four straight ones first, then the diagonals.
MOTIONS = ((-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1))
#: ``DIAGONAL_MOVES[k]`` is True when ``MOTIONS[k]`` is a diagonal move.
DIAGONAL_MOVES = (False, False, False, False, True, True, True, True)

#: ``nav_msgs/OccupancyGrid`` values.
OCCUPANCY_FREE = 0
OCCUPANCY_OCCUPIED = 100
OCCUPANCY_UNKNOWN = -1
#: Occupancy values at or above this are obstacles (map_server's ``occupied_thresh`` 0.65).
DEFAULT_OCCUPIED_THRESHOLD = 65

#: Nav2 costmap values (``nav2_costmap_2d/cost_values.hpp``).
NAV2_FREE_SPACE = 0
NAV2_INSCRIBED_INFLATED_OBSTACLE = 253
NAV2_LETHAL_OBSTACLE = 254
NAV2_NO_INFORMATION = 255
#: The same costmap published as an OccupancyGrid (``nav2_costmap_2d``'s translation
#: table): 100 lethal, 99 inscribed, 1..98 inflation, 0 free, -1 unknown.
NAV2_COSTMAP_LETHAL = 100
NAV2_COSTMAP_INSCRIBED = 99


def label_dtype(top):
    """
    Return the dtype that stores labels whose largest value is ``top``.

    int32 whenever every value fits (``top <= 2**31 - 1``), else int64: the
    one storage rule of every kernel, so that all engines give identical
    databases.
    """
    return np.int32 if top <= np.iinfo(np.int32).max else np.int64


def motion_steps(straight=DEFAULT_STRAIGHT, diagonal=DEFAULT_DIAGONAL):
    """Return the motion table as arrays ``(d_row, d_col, step)``, each of length 8."""
    d_row = np.array([m[0] for m in MOTIONS], dtype=np.int64)
    d_col = np.array([m[1] for m in MOTIONS], dtype=np.int64)
    step = np.where(np.array(DIAGONAL_MOVES), diagonal, straight).astype(np.int64)
    return d_row, d_col, step


def step_length(a, b, straight=DEFAULT_STRAIGHT, diagonal=DEFAULT_DIAGONAL):
    """
    Return the length of the move from cell ``a`` to cell ``b``.

    Raises
    ------
    ValueError
        If the two cells are not 8-neighbours.

    """
    dr, dc = abs(int(b[0]) - int(a[0])), abs(int(b[1]) - int(a[1]))
    if max(dr, dc) != 1:
        raise ValueError(f'cells {tuple(a)} and {tuple(b)} are not neighbours')
    return diagonal if dr == dc == 1 else straight


def flat_index(row, col, width):
    """Return the flat index ``row * width + col`` of a cell."""
    return row * width + col


def unflat_index(index, width):
    """Return ``(row, col)`` of a flat index (works on scalars and arrays)."""
    return index // width, index % width


def cell_to_world(row, col, origin_x, origin_y, resolution):
    """
    Return the world ``(x, y)`` [m] of the centre of cell ``(row, col)``.

    ``origin_x, origin_y`` [m] is the corner of cell ``(0, 0)`` and
    ``resolution`` [m/cell] the side of a cell (an OccupancyGrid's ``info``),
    for a grid aligned with its frame; :class:`~cellmap_planner.geometry.GridGeometry`
    adds the origin's yaw.  ``row`` and ``col`` may be numpy arrays.
    """
    return (origin_x + (col + 0.5) * resolution,
            origin_y + (row + 0.5) * resolution)


def world_to_cell(x, y, origin_x, origin_y, resolution):
    """
    Return the cell ``(row, col)`` that contains the world point ``(x, y)`` [m].

    For a grid aligned with its frame (see :func:`cell_to_world`).  The
    result may lie outside the grid; callers check the bounds.  Raises
    ``ValueError`` for a non-finite point.
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f'point ({x}, {y}) is not finite')
    return (math.floor((y - origin_y) / resolution),
            math.floor((x - origin_x) / resolution))
