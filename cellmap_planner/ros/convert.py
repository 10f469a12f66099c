"""
Conversions between ROS 2 messages and the planner core.

The only module besides :mod:`cellmap_planner.ros.node` and
:mod:`cellmap_planner.ros.fast_cdr` that imports message packages.
Everything that goes into the core passes here: an ``nav_msgs/OccupancyGrid``
becomes a :class:`Grid` (its geometry and its int8 cells), a pose becomes a
cell; everything the core answers goes out here as message objects: routes
become ``nav_msgs/Path``, the front a labelled ``std_msgs/Float64MultiArray``,
the Pareto set an ``OccupancyGrid``.  The layout and the texts of an answer
are :mod:`cellmap_planner.answer` (ROS-free, what clients read answers
with); the messages are built here.  :mod:`cellmap_planner.ros.fast_cdr`
writes the two large answers (paths and markers) as CDR bytes instead, and
checks at start-up that its bytes are the ones rclpy would send for the
messages built here.

Conventions: where a grid lies, cell centres and headings are
:class:`cellmap_planner.geometry.GridGeometry` (a grid whose origin is rotated
about z, a map_server ``origin`` with a yaw, is handled; an origin tilted out
of the plane, roll or pitch, is refused); what grid values mean
(free cells, costs) is :mod:`cellmap_planner.grid_values`, applied by the
planning service; the errors of a bad start or goal are
:data:`cellmap_planner.errors.ROLE_ERRORS`.

Every bad input raises a typed error from :mod:`cellmap_planner.errors`
whose message names the argument and the offending values.
"""

import array
from dataclasses import dataclass
import math
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
from std_msgs.msg import ColorRGBA, Float64MultiArray, Header, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from ..answer import front_layout, route_label
from ..conventions import OCCUPANCY_FREE, OCCUPANCY_OCCUPIED, OCCUPANCY_UNKNOWN
from ..errors import (FrameMismatch, GoalOccupied, GridTooLarge, InvalidGoal, InvalidGrid,
                      InvalidParameter, ROLE_ERRORS)
from ..geometry import (GridGeometry, normalize_yaw, quaternion_of_yaw, yaw_of_quaternion)

__all__ = [
    'DEFAULT_MAX_CELLS', 'Grid', 'MarkerPart', 'clear_markers', 'coverage_to_grid',
    'decode_grid', 'diagnostic_array', 'encode_grid', 'front_to_array', 'goal_cells',
    'grid_from_array', 'marker_parts', 'marker_scales', 'path_to_cells', 'pose_to_cell',
    'quaternion_to_yaw', 'route_markers', 'route_to_path', 'stamp_or_zero',
    'yaw_to_quaternion',
]

#: Default limit on ``width * height`` of a received grid (checked before anything is
#: allocated): 4096 x 4096 cells.
DEFAULT_MAX_CELLS = 4096 * 4096


# --------------------------------------------------------------------------- geometry

def yaw_to_quaternion(yaw):
    """Return the ``geometry_msgs/Quaternion`` of a rotation by ``yaw`` [rad] about z."""
    x, y, z, w = quaternion_of_yaw(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)


def quaternion_to_yaw(q, name='orientation'):
    """
    Return the yaw [rad] of a ``geometry_msgs/Quaternion`` that rotates about z only.

    See :func:`cellmap_planner.geometry.yaw_of_quaternion`.

    Raises
    ------
    InvalidGrid
        If the quaternion is not finite, not of unit length or tilts out of
        the plane (roll or pitch).

    """
    return yaw_of_quaternion(q.x, q.y, q.z, q.w, name)


@dataclass(frozen=True, eq=False)
class Grid:
    """
    A decoded occupancy or cost grid.

    Attributes
    ----------
    geometry : GridGeometry
        Where the grid lies.
    data : ndarray of int8, shape (height, width)
        The cell values exactly as in ``OccupancyGrid.data`` (-1 or 0..100); row 0
        is the lowest y.  Read-only.

    """

    geometry: GridGeometry
    data: np.ndarray

    def same_as(self, other):
        """Return True when ``other`` has the same geometry and the same values."""
        return (other is not None and self.geometry.same_as(other.geometry)
                and np.array_equal(self.data, other.data))


def _check_size(width, height, name, max_cells):
    if width < 1 or height < 1:
        raise InvalidGrid(f'{name}: the grid is empty ({width} x {height} cells)')
    if max_cells is not None and width * height > max_cells:
        raise GridTooLarge(f'{name}: {width} x {height} = {width * height} cells exceed the '
                           f'max_cells limit of {max_cells}')


def _check_resolution(resolution, name):
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise InvalidGrid(f'{name}: resolution must be a positive number [m], got {resolution}')


def _check_values(data, name):
    bad = (data < OCCUPANCY_UNKNOWN) | (data > OCCUPANCY_OCCUPIED)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        raise InvalidGrid(f'{name}: cell values must be -1 (unknown) or 0..100; cell '
                          f'({row}, {col}) holds {int(data[row, col])}')


def decode_grid(msg, name='map', max_cells=DEFAULT_MAX_CELLS):
    """
    Decode a ``nav_msgs/OccupancyGrid`` into a :class:`Grid`.

    The size is checked against ``max_cells`` before the data is touched, then
    the data length, the resolution, the origin and the values.

    Raises
    ------
    GridTooLarge
        If ``width * height`` exceeds ``max_cells``.
    InvalidGrid
        For an empty grid, a data length other than ``width * height``, a
        resolution that is not a positive number, a non-finite origin, an origin
        orientation that is not a rotation about z, or values outside -1..100.

    """
    info = msg.info
    width, height = int(info.width), int(info.height)
    _check_size(width, height, name, max_cells)
    if len(msg.data) != width * height:
        raise InvalidGrid(f'{name}: data holds {len(msg.data)} values, width x height is '
                          f'{width} x {height} = {width * height}')
    resolution = float(info.resolution)
    _check_resolution(resolution, name)
    pos = info.origin.position
    if not all(math.isfinite(v) for v in (pos.x, pos.y, pos.z)):
        raise InvalidGrid(f'{name}: origin position ({pos.x}, {pos.y}, {pos.z}) is not finite')
    yaw = quaternion_to_yaw(info.origin.orientation, f'{name}: origin orientation')
    try:
        data = np.array(np.asarray(msg.data, dtype=np.int8), dtype=np.int8, copy=True)
    except (OverflowError, ValueError, TypeError) as exc:
        raise InvalidGrid(f'{name}: data is not a sequence of int8 values ({exc})') from None
    data = data.reshape(height, width)
    _check_values(data, name)
    data.setflags(write=False)
    geometry = GridGeometry(width, height, resolution, float(pos.x), float(pos.y), yaw,
                            str(msg.header.frame_id))
    return Grid(geometry, data)


def grid_from_array(data, resolution, origin, frame_id='map', name='map',
                    max_cells=DEFAULT_MAX_CELLS):
    """
    Make a :class:`Grid` from an int array (H, W) of -1/0..100 and its placement.

    ``origin`` is ``(x [m], y [m], yaw [rad])`` as in a map_server YAML file
    (and :class:`cellmap_planner.io.maps.GridMap`).
    """
    arr = np.asarray(data)
    if arr.ndim != 2:
        raise InvalidGrid(f'{name}: expected a 2-D array (H, W), got shape {arr.shape}')
    height, width = arr.shape
    _check_size(width, height, name, max_cells)
    if not np.issubdtype(arr.dtype, np.integer):
        raise InvalidGrid(f'{name}: expected integer cell values, got dtype {arr.dtype}')
    _check_values(arr, name)
    resolution = float(resolution)
    _check_resolution(resolution, name)
    try:
        ox, oy, yaw = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise InvalidGrid(f'{name}: origin must be (x, y, yaw), got {origin!r}') from None
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise InvalidGrid(f'{name}: origin ({ox}, {oy}, {yaw}) is not finite')
    data = np.array(arr, dtype=np.int8, copy=True)
    data.setflags(write=False)
    return Grid(GridGeometry(width, height, resolution, ox, oy, normalize_yaw(yaw),
                             str(frame_id)), data)


def _grid_info(msg, geometry, stamp):
    msg.header.frame_id = geometry.frame_id
    msg.header.stamp = stamp_or_zero(stamp)
    msg.info.map_load_time = msg.header.stamp
    msg.info.width = geometry.width
    msg.info.height = geometry.height
    msg.info.resolution = geometry.resolution
    msg.info.origin.position.x = geometry.origin_x
    msg.info.origin.position.y = geometry.origin_y
    msg.info.origin.orientation = yaw_to_quaternion(geometry.origin_yaw)
    return msg


def encode_grid(data, geometry, stamp=None):
    """Return a ``nav_msgs/OccupancyGrid`` holding ``data`` (int (H, W), -1/0..100)."""
    arr = np.asarray(data)
    if arr.shape != geometry.shape:
        raise InvalidGrid(f'data: shape {arr.shape} does not match the grid '
                          f'{geometry.shape} (H, W)')
    msg = _grid_info(OccupancyGrid(), geometry, stamp)
    msg.data = array.array('b', np.ascontiguousarray(arr, dtype=np.int8).tobytes())
    return msg


# --------------------------------------------------------------------------- poses -> cells

def _check_frame(frame_id, geometry, name):
    if frame_id not in ('', geometry.frame_id):
        raise FrameMismatch(f"{name}: frame '{frame_id}' is not the map frame "
                            f"'{geometry.frame_id}' (no tf lookups here: send poses in the "
                            'map frame or with an empty frame_id)')


def pose_to_cell(pose, frame_id, geometry, role='start', name=None, free=None):
    """
    Return the cell ``(row, col)`` of a ``geometry_msgs/Pose`` given in ``frame_id``.

    ``role`` (``'start'`` or ``'goal'``) picks the error types.  With
    ``free`` (bool (H, W)) the cell must also be free.  The orientation of the
    pose is ignored.

    Raises
    ------
    FrameMismatch
        If ``frame_id`` is neither empty nor the grid's frame.
    InvalidStart, InvalidGoal
        If the position is not finite.
    StartOutsideMap, GoalOutsideMap
        If the point is outside the grid.
    StartOccupied, GoalOccupied
        If ``free`` is given and the cell is an obstacle.

    """
    invalid, outside, occupied = ROLE_ERRORS[role]
    name = name or role
    _check_frame(frame_id, geometry, name)
    x, y = pose.position.x, pose.position.y
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(pose.position.z)):
        raise invalid(f'{name}: position ({x}, {y}, {pose.position.z}) is not finite')
    try:
        row, col = geometry.cell_of(x, y)
    except OverflowError:
        # (x - origin) / resolution overflows: the point is astronomically far away.
        raise outside(f'{name}: point ({x:g}, {y:g}) is outside the grid '
                      f'({geometry.describe()})') from None
    if not geometry.contains(row, col):
        raise outside(f'{name}: point ({x:g}, {y:g}) is cell ({row}, {col}), outside the '
                      f'grid ({geometry.describe()})')
    if free is not None and not free[row, col]:
        raise occupied(f'{name}: point ({x:g}, {y:g}) is cell ({row}, {col}), an obstacle')
    return row, col


def goal_cells(poses, frame_id, geometry, free, radius=0.0, name='goal'):
    """
    Return the goal set of some poses: a sorted list of free cells ``(row, col)``.

    Each pose contributes its own cell and every cell whose centre lies within
    ``radius`` [m] of the pose's position; obstacles and cells outside the grid
    are left out.

    Raises
    ------
    InvalidGoal
        If there is no pose or a position is not finite.
    GoalOutsideMap
        If a pose lies outside the grid.
    GoalOccupied
        If a pose's area holds no free cell.
    FrameMismatch
        If ``frame_id`` is neither empty nor the grid's frame.

    """
    if not (math.isfinite(radius) and radius >= 0.0):
        raise InvalidParameter(f'goal_radius: expected a non-negative number [m], got {radius}')
    if len(poses) == 0:
        raise InvalidGoal(f'{name}: no pose given (empty goal set)')
    cells = set()
    for i, pose in enumerate(poses):
        label = name if len(poses) == 1 else f'{name}[{i}]'
        row, col = pose_to_cell(pose, frame_id, geometry, 'goal', label)
        found = set()
        if free[row, col]:
            found.add((row, col))
        if radius > 0.0:
            found.update(_cells_near(geometry, free, pose.position.x, pose.position.y, radius,
                                     row, col))
        if not found:
            x, y = pose.position.x, pose.position.y
            where = 'an obstacle' if radius == 0.0 else \
                f'an obstacle with no free cell within {radius:g} m'
            raise GoalOccupied(f'{label}: point ({x:g}, {y:g}) is cell ({row}, {col}), '
                               f'{where}')
        cells |= found
    return sorted(cells)


def _cells_near(geometry, free, x, y, radius, row, col):
    """Return the free cells whose centre lies within ``radius`` [m] of ``(x, y)``."""
    # A radius of more cells than the grid has (or one that overflows) covers the grid.
    cells = radius / geometry.resolution
    span = max(geometry.width, geometry.height)
    reach = span if not cells < span else int(math.ceil(cells)) + 1
    rows = np.arange(max(0, row - reach), min(geometry.height, row + reach + 1))
    cols = np.arange(max(0, col - reach), min(geometry.width, col + reach + 1))
    rr, cc = np.meshgrid(rows, cols, indexing='ij')
    wx, wy = geometry.cell_centres(rr, cc)
    near = (np.hypot(wx - x, wy - y) <= radius) & free[rr, cc]
    return {(int(r), int(k)) for r, k in zip(rr[near], cc[near])}


# --------------------------------------------------------------------------- core -> messages

def stamp_or_zero(stamp):
    """Return ``stamp`` (a ``builtin_interfaces/Time``), or a zero stamp for None."""
    # A zero stamp without importing builtin_interfaces: a fresh Header holds one.
    return stamp if stamp is not None else Header().stamp


def _centres(cells, geometry):
    """Return the cell centres of ``cells`` (int (L, 2)) as two lists of floats ``(xs, ys)``."""
    xs, ys = geometry.cell_centres(cells[:, 0], cells[:, 1])
    return xs.tolist(), ys.tolist()


def route_to_path(route, geometry, stamp=None):
    """
    Return a route (int (L, 2) of ``(row, col)``) as a ``nav_msgs/Path``.

    The poses lie at the cell centres, from the first cell to the last, in the
    grid's frame; each faces the next cell (the direction of travel) and the
    last keeps the heading of the step before it (a one-cell route faces
    along the grid's x axis).  The poses share the path's header.
    """
    cells = np.asarray(route, dtype=np.int64).reshape(-1, 2)
    path = Path()
    path.header.frame_id = geometry.frame_id
    path.header.stamp = stamp_or_zero(stamp)
    xs, ys = _centres(cells, geometry)
    qz, qw = geometry.step_headings(cells)
    for x, y, z, w in zip(xs, ys, qz.tolist(), qw.tolist()):
        pose = PoseStamped()
        pose.header = path.header
        pose.pose.position.x = x
        pose.pose.position.y = y
        pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=z, w=w)
        path.poses.append(pose)
    return path


def path_to_cells(path, geometry):
    """
    Return the cells of a ``nav_msgs/Path`` as an int64 array (L, 2) of ``(row, col)``.

    The inverse of :func:`route_to_path`; raises :class:`FrameMismatch` for a
    path in another frame and ``StartOutsideMap`` for a pose outside the grid.
    """
    _check_frame(path.header.frame_id, geometry, 'path')
    cells = [pose_to_cell(p.pose, p.header.frame_id or path.header.frame_id, geometry,
                          'start', f'path pose {i}') for i, p in enumerate(path.poses)]
    return np.array(cells, dtype=np.int64).reshape(-1, 2)


def front_to_array(front, counts, straight, resolution, tag=None, num_costs=None, **more):
    """
    Return a front as the ``pareto_front`` answer, a ``std_msgs/Float64MultiArray``.

    The layout (one row per route: ``length_m``, ``cost_1 .. cost_K``,
    ``path_count``; labelled dimensions; with ``tag`` the inputs and the
    exact counts; the request stamp, the number of Paths that follow...) is
    :func:`cellmap_planner.answer.front_layout`'s, whose arguments these
    are; :func:`cellmap_planner.answer.front_answer` reads it back.
    """
    layout = front_layout(front, counts, straight, resolution, tag, num_costs, **more)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in layout.dims]
    msg.layout.data_offset = 0
    msg.data = array.array('d', layout.table.tobytes())
    return msg


def _front_colour(i, m):
    """Colour of route ``i`` of ``m``: blue (shortest) through green to red (last)."""
    t = i / (m - 1) if m > 1 else 0.0
    return ColorRGBA(r=float(min(1.0, 2.0 * t)), g=float(1.0 - abs(2.0 * t - 1.0)),
                     b=float(max(0.0, 1.0 - 2.0 * t)), a=1.0)


def clear_markers(frame_id, stamp=None, database=''):
    """
    Return a MarkerArray holding one DELETEALL marker (an empty answer).

    ``database`` (the answer's tag, :func:`cellmap_planner.answer.answer_tag`, or '')
    becomes the marker's text.
    """
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp_or_zero(stamp)
    clear.action = Marker.DELETEALL
    clear.text = database
    return MarkerArray(markers=[clear])


class MarkerPart(NamedTuple):
    """
    What the two markers of one route show (see :func:`marker_parts`).

    Attributes
    ----------
    index : int
        The route's place in the front (the markers' id).
    xs, ys : list of float
        The route's cell centres [m] (at least two points: a one-cell route
        repeats its cell).
    rgba : tuple of float
        Its colour.
    label : str
        The text of its label: length, costs and exact number of paths.

    """

    index: int
    xs: list
    ys: list
    rgba: tuple
    label: str


def marker_parts(routes, front, counts, geometry, straight):
    """
    Yield a :class:`MarkerPart` per route: what its two markers show.

    Shared by :func:`route_markers` and
    :func:`cellmap_planner.ros.fast_cdr.serialize_markers`.
    """
    m = len(routes)
    for i, route in enumerate(routes):
        xs, ys = _centres(np.asarray(route, dtype=np.int64).reshape(-1, 2), geometry)
        if len(xs) == 1:
            xs, ys = xs * 2, ys * 2
        c = _front_colour(i, m)
        label = route_label(i, front[i], straight, geometry.resolution,
                            None if counts is None else counts[i])
        yield MarkerPart(i, xs, ys, (c.r, c.g, c.b, c.a), label)


def marker_scales(geometry):
    """Return (line width, text height) [m] of the markers."""
    return max(0.3 * geometry.resolution, 1e-3), max(2.0 * geometry.resolution, 1e-3)


def route_markers(routes, front, counts, geometry, straight, stamp=None, ns='pareto',
                  database=''):
    """
    Return the routes of an answer as one ``visualization_msgs/MarkerArray``.

    The first marker deletes whatever the previous answer showed (DELETEALL)
    and carries ``database`` (the answer's tag) as its text; then, per
    route ``i`` in front order, a LINE_STRIP (``ns + '_routes'``, id ``i``)
    through the cell centres, coloured from blue (shortest) to red (the far
    end of the front), and a TEXT_VIEW_FACING marker (``ns + '_labels'``, id
    ``i``) at the middle of the route with its length, costs and exact number
    of optimal paths.
    """
    stamp = stamp_or_zero(stamp)
    out = clear_markers(geometry.frame_id, stamp, database)
    width, height = marker_scales(geometry)
    for i, xs, ys, rgba, label in marker_parts(routes, front, counts, geometry, straight):
        points = [Point(x=x, y=y, z=0.0) for x, y in zip(xs, ys)]
        colour = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        line = Marker()
        line.header.frame_id = geometry.frame_id
        line.header.stamp = stamp
        line.ns = f'{ns}_routes'
        line.id = i
        line.type = Marker.LINE_STRIP
        line.action = Marker.ADD
        line.pose.orientation.w = 1.0
        line.scale.x = width
        line.color = colour
        line.points = points
        out.markers.append(line)
        text = Marker()
        text.header = line.header
        text.ns = f'{ns}_labels'
        text.id = i
        text.type = Marker.TEXT_VIEW_FACING
        text.action = Marker.ADD
        mid = points[len(points) // 2]
        text.pose.position = Point(x=mid.x, y=mid.y, z=2.0 * geometry.resolution)
        text.pose.orientation.w = 1.0
        text.scale.z = height
        text.color = colour
        text.text = label
        out.markers.append(text)
    return out


def coverage_to_grid(coverage, geometry, stamp=None):
    """Return the Pareto set (bool (H, W)) as an ``OccupancyGrid``: 100 on covered cells."""
    cov = np.asarray(coverage, dtype=bool)
    # In int8 from the start: np.where of two Python ints wrote an int64 grid first (3.0 ms
    # against 0.2 ms a 1000 x 1000 grid, for every answer whose Pareto set changed).
    values = cov.view(np.int8) * np.int8(OCCUPANCY_OCCUPIED - OCCUPANCY_FREE)
    values += np.int8(OCCUPANCY_FREE)
    return encode_grid(values, geometry, stamp)


def diagnostic_array(statuses, stamp=None):
    """
    Return a ``diagnostic_msgs/DiagnosticArray``.

    ``statuses`` is a sequence of ``(level, name, message, values)`` with
    ``level`` one of ``DiagnosticStatus.OK/WARN/ERROR/STALE`` (bytes) and
    ``values`` a mapping whose keys and values become strings.
    """
    msg = DiagnosticArray()
    msg.header.stamp = stamp_or_zero(stamp)
    for level, name, message, values in statuses:
        status = DiagnosticStatus(level=level, name=name, message=message,
                                  hardware_id='cellmap_planner')
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg.status.append(status)
    return msg
