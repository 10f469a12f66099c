"""
Where a grid lies in its frame: cell <-> world with a yawed origin, and headings.

The one home of this geometry (ROS-free: numpy and math).  A grid of
``width x height`` cells of side ``resolution`` [m] has the outer corner of
cell ``(0, 0)`` at ``(origin_x, origin_y)`` and is rotated by
``origin_yaw`` [rad] about z around that corner, as a
``nav_msgs/OccupancyGrid`` whose ``info.origin`` has a yaw (a map_server
``origin: [x, y, yaw]``).  Cell ``(row, col)`` spans ``col`` along the grid's
x axis and ``row`` along its y axis; its centre in the grid's own axes is
``((col + 0.5) * resolution, (row + 0.5) * resolution)``
(:func:`cellmap_planner.conventions.cell_to_world`, the un-rotated primitive
every method here is built on).

The scalar and the vectorised methods perform the same floating-point
operations, so they give identical values.  Quaternions here are plain
``(x, y, z, w)`` tuples; the ROS adapter turns them into messages.
"""

from dataclasses import dataclass
import functools
import itertools
import math

import numpy as np

from .conventions import cell_to_world, world_to_cell
from .errors import InvalidGrid

__all__ = ['GridGeometry', 'normalize_yaw', 'quaternion_of_yaw', 'yaw_of_quaternion']

# A quaternion counts as a rotation about z when its x and y parts are below this.
_PLANAR_TOLERANCE = 1e-6
# ... and as a unit quaternion when its norm is within this of 1.
_UNIT_TOLERANCE = 1e-3
# A yaw [rad] this close to 0 is an unrotated grid.
_ZERO_YAW = 1e-12


def normalize_yaw(yaw):
    """Return ``yaw`` [rad] in (-pi, pi], and exactly 0.0 for a yaw within 1e-12 of a full turn."""
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return 0.0 if abs(yaw) < _ZERO_YAW else yaw


def quaternion_of_yaw(yaw):
    """Return the quaternion ``(x, y, z, w)`` of a rotation by ``yaw`` [rad] about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def yaw_of_quaternion(x, y, z, w, name='orientation'):
    """
    Return the yaw [rad] of a quaternion that rotates about z only (see :func:`normalize_yaw`).

    Raises
    ------
    InvalidGrid
        If the quaternion is not finite, not of unit length (within 1e-3) or
        tilts out of the plane (roll or pitch); ``name`` starts the message.

    """
    values = (x, y, z, w)
    if not all(math.isfinite(v) for v in values):
        raise InvalidGrid(f'{name}: quaternion {values} is not finite')
    norm = math.sqrt(sum(v * v for v in values))
    if abs(norm - 1.0) > _UNIT_TOLERANCE:
        raise InvalidGrid(f'{name}: quaternion {values} is not a unit quaternion '
                          f'(norm {norm:.6g})')
    x, y, z, w = (v / norm for v in values)
    if abs(x) > _PLANAR_TOLERANCE or abs(y) > _PLANAR_TOLERANCE:
        raise InvalidGrid(f'{name}: quaternion {values} tilts the grid out of the plane '
                          '(only a rotation about z is supported)')
    return normalize_yaw(2.0 * math.atan2(z, w))


@functools.lru_cache(maxsize=8)
def _step_quaternions(origin_yaw):
    """
    Return ``(qz, qw)``, float (9,): the heading of each step ``(drow, dcol)``.

    Indexed ``3 * (drow + 1) + (dcol + 1)``.  A step's heading is the world
    direction of the grid step (the grid's rotation applied to
    ``(dcol, drow)``); a zero step faces along world x.
    """
    c, s = math.cos(origin_yaw), math.sin(origin_yaw)
    qz, qw = np.empty(9), np.empty(9)
    for k, (dr, dc) in enumerate(itertools.product((-1, 0, 1), repeat=2)):
        yaw = math.atan2(s * dc + c * dr, c * dc - s * dr) if (dr, dc) != (0, 0) else 0.0
        qz[k], qw[k] = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
    qz.setflags(write=False)
    qw.setflags(write=False)
    return qz, qw


@dataclass(frozen=True)
class GridGeometry:
    """
    Where a grid lies: its size, cell side and origin pose in its frame.

    The values are taken as given (the decoders normalise the yaw with
    :func:`normalize_yaw` and check the rest).

    Attributes
    ----------
    width, height : int
        Number of columns and rows.
    resolution : float
        Side of a cell [m].
    origin_x, origin_y : float
        Position [m] of the outer corner of cell ``(0, 0)``.
    origin_yaw : float
        Rotation [rad] of the grid about z (0 for a grid aligned with its frame).
    frame_id : str
        Frame of the grid.

    """

    width: int
    height: int
    resolution: float
    origin_x: float
    origin_y: float
    origin_yaw: float
    frame_id: str

    @property
    def shape(self):
        """Return ``(height, width)``."""
        return (self.height, self.width)

    def contains(self, row, col):
        """Return True when ``(row, col)`` lies inside the grid."""
        return 0 <= row < self.height and 0 <= col < self.width

    def _centre(self, row, col):
        # Scalars or arrays alike: the one formula of cell_centre and cell_centres.
        if self.origin_yaw == 0.0:
            return cell_to_world(row, col, self.origin_x, self.origin_y, self.resolution)
        gx, gy = cell_to_world(row, col, 0.0, 0.0, self.resolution)
        c, s = math.cos(self.origin_yaw), math.sin(self.origin_yaw)
        return self.origin_x + c * gx - s * gy, self.origin_y + s * gx + c * gy

    def cell_centre(self, row, col):
        """Return the ``(x, y)`` [m] in ``frame_id`` of the centre of cell ``(row, col)``."""
        return self._centre(row, col)

    def cell_centres(self, rows, cols):
        """
        Return the centres of many cells: two float64 arrays ``(xs, ys)`` [m].

        ``rows`` and ``cols`` are integer arrays of one shape; the values equal
        :meth:`cell_centre` of each cell exactly.
        """
        rows = np.asarray(rows, dtype=np.int64).astype(np.float64)
        cols = np.asarray(cols, dtype=np.int64).astype(np.float64)
        xs, ys = self._centre(rows, cols)
        return np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)

    def _grid_axes(self, x, y):
        """Return ``(x, y)`` relative to the origin in the grid's own axes (scalars or arrays)."""
        c, s = math.cos(self.origin_yaw), math.sin(self.origin_yaw)
        dx, dy = x - self.origin_x, y - self.origin_y
        return c * dx + s * dy, -s * dx + c * dy

    def cell_of(self, x, y):
        """
        Return the cell ``(row, col)`` containing the point ``(x, y)`` [m] of ``frame_id``.

        The cell may lie outside the grid; a non-finite point raises
        ``ValueError``, a point so far that ``(x - origin) / resolution``
        overflows raises ``OverflowError``.
        """
        if self.origin_yaw == 0.0:
            return world_to_cell(x, y, self.origin_x, self.origin_y, self.resolution)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f'point ({x}, {y}) is not finite')
        gx, gy = self._grid_axes(x, y)
        if not (math.isfinite(gx) and math.isfinite(gy)):
            # x - origin_x overflowed: as floor(inf) does in the unrotated case.
            raise OverflowError(f'point ({x}, {y}) is too far from the grid')
        return world_to_cell(gx, gy, 0.0, 0.0, self.resolution)

    def cells_of(self, xs, ys):
        """
        Return the cells containing many points: two int64 arrays ``(rows, cols)``.

        The vectorised :meth:`cell_of` (the same operations, the same cells).

        Raises
        ------
        ValueError
            If a point is not finite.
        OverflowError
            If a cell index does not fit in int64 (a point astronomically far away).

        """
        xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        if not (np.isfinite(xs).all() and np.isfinite(ys).all()):
            bad = np.argwhere(~(np.isfinite(xs) & np.isfinite(ys)))[0]
            where = tuple(int(i) for i in bad)
            raise ValueError(f'point {where} ({xs[where]}, {ys[where]}) is not finite')
        # A far point overflows to inf here, as in cell_of; the bound below reports it.
        with np.errstate(over='ignore', invalid='ignore'):
            if self.origin_yaw == 0.0:
                gx, gy = xs - self.origin_x, ys - self.origin_y
            else:
                gx, gy = self._grid_axes(xs, ys)
            rows, cols = np.floor(gy / self.resolution), np.floor(gx / self.resolution)
        limit = float(2 ** 63)
        if not ((np.abs(rows) < limit).all() and (np.abs(cols) < limit).all()):
            raise OverflowError('a point lies too far from the grid for an int64 cell index')
        return rows.astype(np.int64), cols.astype(np.int64)

    def step_headings(self, cells):
        """
        Return the heading of each pose of a route: ``(qz, qw)``, float64 (L,).

        The z and w parts of the quaternion of each cell's pose: it faces the
        next cell (the world direction of the step) and the last keeps the
        heading of the step before it; a one-cell route faces along the grid's
        x axis.  ``cells`` is int (L, 2) of ``(row, col)``, any cells (the
        8-connected steps of a route come from a table).
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        yaw = self.origin_yaw
        if len(cells) < 2:
            return (np.full(len(cells), math.sin(yaw / 2.0)),
                    np.full(len(cells), math.cos(yaw / 2.0)))
        d = np.diff(cells, axis=0)
        if np.abs(d).max() <= 1:                    # the 8-connected steps of every route
            table = _step_quaternions(yaw)
            k = 3 * (d[:, 0] + 1) + (d[:, 1] + 1)
            k = np.append(k, k[-1])
            return table[0][k], table[1][k]
        c, s = math.cos(yaw), math.sin(yaw)         # any other sequence of cells
        world = np.arctan2(s * d[:, 1] + c * d[:, 0], c * d[:, 1] - s * d[:, 0])
        world = np.append(world, world[-1])
        return np.sin(world / 2.0), np.cos(world / 2.0)

    def same_as(self, other):
        """
        Return True when ``other`` describes the same cells (size, resolution, origin, frame).

        Resolution and origin are compared to a millionth of a cell, so that a
        float32 resolution from one publisher and a float64 one from another agree.
        """
        if (self.width, self.height, self.frame_id) != \
                (other.width, other.height, other.frame_id):
            return False
        tol = 1e-6 * self.resolution
        return (abs(self.resolution - other.resolution) <= 1e-6 * self.resolution
                and abs(self.origin_x - other.origin_x) <= tol
                and abs(self.origin_y - other.origin_y) <= tol
                and abs(self.origin_yaw - other.origin_yaw) <= 1e-9)

    def describe(self):
        """Return a short text for log lines: size, resolution, origin and frame."""
        text = (f'{self.width} x {self.height} cells of {self.resolution:g} m, origin '
                f'({self.origin_x:g}, {self.origin_y:g})')
        if self.origin_yaw:
            text += f' yaw {self.origin_yaw:g} rad'
        return f"{text} in frame '{self.frame_id}'"
