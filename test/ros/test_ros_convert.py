"""
Conversions between messages and the core (no ROS graph: messages are plain objects).

Hand-built grids with exact expected cells, poses and values; every error
type the module raises is provoked once at least.
"""

import math

from cellmap_planner import conventions
from cellmap_planner.answer import decode_front, front_answer, front_columns, Stamp
from cellmap_planner.errors import (FrameMismatch, GoalOccupied, GoalOutsideMap, GridTooLarge,
                                    InvalidGoal, InvalidGrid, InvalidParameter, InvalidStart,
                                    NAV2_TF_ERROR, PlannerError, StartOccupied,
                                    StartOutsideMap)
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.ros.convert import (clear_markers, coverage_to_grid, decode_grid,
                                         diagnostic_array, encode_grid, front_to_array,
                                         goal_cells, grid_from_array, path_to_cells,
                                         pose_to_cell, quaternion_to_yaw, route_markers,
                                         route_to_path, yaw_to_quaternion)
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Pose, Quaternion
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from visualization_msgs.msg import Marker

pytestmark = pytest.mark.ros


def geometry(width=5, height=4, resolution=0.5, x=-1.0, y=2.0, yaw=0.0, frame='map'):
    return GridGeometry(width, height, resolution, x, y, yaw, frame)


def pose(x, y):
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    return p


def grid_msg(width=3, height=2, data=None, resolution=0.5):
    msg = OccupancyGrid()
    msg.header.frame_id = 'map'
    msg.info.width, msg.info.height, msg.info.resolution = width, height, resolution
    msg.info.origin.position.x, msg.info.origin.position.y = 1.0, -2.0
    msg.data = list(range(width * height)) if data is None else data
    return msg


def yaw_of(q):
    return 2.0 * math.atan2(q.z, q.w)


# --------------------------------------------------------------------------- grids

def test_decode_grid_keeps_rows_columns_and_unknown_as_int8():
    msg = grid_msg(3, 2, [0, 100, -1, 50, 64, 65])
    grid = decode_grid(msg)
    assert grid.data.dtype == np.int8
    # data[row * width + col]: row 0 is the first `width` values (the lowest y).
    assert grid.data.tolist() == [[0, 100, -1], [50, 64, 65]]
    g = grid.geometry
    assert (g.width, g.height, g.resolution, g.origin_x, g.origin_y, g.origin_yaw,
            g.frame_id) == (3, 2, 0.5, 1.0, -2.0, 0.0, 'map')
    assert not grid.data.flags.writeable


def test_encode_then_decode_is_the_identity():
    g = geometry(yaw=0.3)
    data = np.arange(-1, 19).reshape(4, 5).astype(np.int8)
    back = decode_grid(encode_grid(data, g))
    assert np.array_equal(back.data, data)
    assert back.geometry.same_as(g)
    assert math.isclose(back.geometry.origin_yaw, 0.3, abs_tol=1e-12)


def test_decode_grid_refuses_a_data_length_other_than_width_times_height():
    with pytest.raises(InvalidGrid, match=r'data holds 5 values, width x height is 3 x 2 = 6'):
        decode_grid(grid_msg(3, 2, [0] * 5))


def test_max_cells_is_checked_before_the_data_is_touched():
    class Untouchable:
        def __len__(self):
            raise AssertionError('data read before the size check')

    msg = grid_msg(3, 2)
    msg.info.width, msg.info.height = 100000, 100000
    fake = type('Msg', (), {'info': msg.info, 'header': msg.header, 'data': Untouchable()})
    with pytest.raises(GridTooLarge, match=r'100000 x 100000 = 10000000000 cells exceed the '
                                           r'max_cells limit of 1000'):
        decode_grid(fake, max_cells=1000)
    assert issubclass(GridTooLarge, InvalidGrid)


@pytest.mark.parametrize('resolution', [0.0, -0.5, float('nan'), float('inf')])
def test_decode_grid_refuses_a_bad_resolution(resolution):
    with pytest.raises(InvalidGrid, match='resolution must be a positive number'):
        decode_grid(grid_msg(resolution=resolution))


def test_decode_grid_refuses_an_empty_grid_and_a_non_finite_origin():
    with pytest.raises(InvalidGrid, match=r'empty \(0 x 2 cells\)'):
        decode_grid(grid_msg(0, 2, []))
    msg = grid_msg()
    msg.info.origin.position.y = float('nan')
    with pytest.raises(InvalidGrid, match='origin position .* is not finite'):
        decode_grid(msg)


def test_decode_grid_refuses_values_outside_occupancy_range():
    with pytest.raises(InvalidGrid, match=r'cell \(1, 0\) holds -7'):
        decode_grid(grid_msg(3, 2, [0, 0, 0, -7, 0, 0]))
    with pytest.raises(InvalidGrid, match=r'cell \(0, 2\) holds 101'):
        decode_grid(grid_msg(3, 2, [0, 0, 101, 0, 0, 0]))


def test_rotated_origin_is_handled_and_tilted_or_broken_orientation_refused():
    msg = grid_msg()
    msg.info.origin.orientation = yaw_to_quaternion(math.pi / 2)
    assert math.isclose(decode_grid(msg).geometry.origin_yaw, math.pi / 2)
    msg.info.origin.orientation = Quaternion(x=0.3826834, y=0.0, z=0.0, w=0.9238795)
    with pytest.raises(InvalidGrid, match='out of the plane'):
        decode_grid(msg)
    msg.info.origin.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
    with pytest.raises(InvalidGrid, match='not a unit quaternion'):
        decode_grid(msg)
    msg.info.origin.orientation = Quaternion(x=0.0, y=0.0, z=float('nan'), w=1.0)
    with pytest.raises(InvalidGrid, match='not finite'):
        decode_grid(msg)


def test_quaternion_yaw_round_trip():
    for yaw in (0.0, 0.5, -2.0, math.pi / 2, 3.0):
        assert math.isclose(quaternion_to_yaw(yaw_to_quaternion(yaw)), yaw, abs_tol=1e-12)


def test_grid_from_array_checks_like_decode_grid():
    grid = grid_from_array(np.array([[0, -1], [100, 7]]), 0.25, (1.0, 2.0, 2 * math.pi))
    assert grid.geometry.origin_yaw == 0.0          # a full turn is no rotation
    assert grid.data.tolist() == [[0, -1], [100, 7]]
    with pytest.raises(InvalidGrid, match='values must be -1'):
        grid_from_array(np.array([[0, 200]]), 1.0, (0, 0, 0))
    with pytest.raises(InvalidGrid, match='origin'):
        grid_from_array(np.zeros((2, 2), dtype=int), 1.0, (0, float('inf'), 0))
    with pytest.raises(GridTooLarge):
        grid_from_array(np.zeros((10, 10), dtype=int), 1.0, (0, 0, 0), max_cells=99)
    with pytest.raises(InvalidGrid, match='integer'):
        grid_from_array(np.zeros((2, 2)), 1.0, (0, 0, 0))


def test_same_geometry_tolerates_float32_resolution_but_not_a_shift():
    a = geometry(resolution=0.05)
    b = GridGeometry(5, 4, float(np.float32(0.05)), -1.0, 2.0, 0.0, 'map')
    assert a.same_as(b)
    assert not a.same_as(geometry(resolution=0.05, x=-0.95))
    assert not a.same_as(geometry(resolution=0.05, frame='odom'))
    assert not a.same_as(geometry(width=6, resolution=0.05))


# --------------------------------------------------------------------------- poses -> cells

def test_every_cell_centre_maps_back_to_its_cell():
    g = geometry()
    for row in range(g.height):
        for col in range(g.width):
            x, y = g.cell_centre(row, col)
            assert (x, y) == conventions.cell_to_world(row, col, -1.0, 2.0, 0.5)
            assert pose_to_cell(pose(x, y), 'map', g) == (row, col)


def test_pose_on_a_cell_border_belongs_to_the_upper_cell():
    g = geometry()
    # x = origin + 2 * resolution is the left border of column 2; y = origin_y + 1 * res.
    assert pose_to_cell(pose(-1.0 + 2 * 0.5, 2.0 + 0.5), '', g) == (1, 2)


def test_rotated_grid_cells_and_centres():
    g = geometry(resolution=0.5, x=1.0, y=2.0, yaw=math.pi / 2)
    # The grid's x axis points along world +y: cell (0, 0)'s centre, local (0.25, 0.25),
    # is at world (1 - 0.25, 2 + 0.25); cell (1, 3), local (1.75, 0.75), at (0.25, 3.75).
    for cell, (x, y) in (((0, 0), (0.75, 2.25)), ((1, 3), (0.25, 3.75))):
        cx, cy = g.cell_centre(*cell)
        assert math.isclose(cx, x) and math.isclose(cy, y)
        assert pose_to_cell(pose(x, y), 'map', g) == cell
    with pytest.raises(StartOutsideMap):
        pose_to_cell(pose(1.25, 2.25), 'map', g)    # local x 0.25, local y -0.25


def test_pose_frame_must_be_empty_or_the_map_frame():
    g = geometry()
    assert pose_to_cell(pose(-0.75, 2.25), '', g) == (0, 0)
    with pytest.raises(FrameMismatch, match="frame 'odom' is not the map frame 'map'") as info:
        pose_to_cell(pose(-0.75, 2.25), 'odom', g)
    assert info.value.error_code == NAV2_TF_ERROR
    assert isinstance(info.value, PlannerError)


def test_pose_errors_follow_the_role():
    g = geometry()
    free = np.ones(g.shape, dtype=bool)
    free[1, 2] = False
    with pytest.raises(StartOutsideMap, match=r'cell \(-1, 0\), outside the grid \(5 x 4 cells'):
        pose_to_cell(pose(-0.75, 1.9), 'map', g)
    with pytest.raises(GoalOutsideMap):
        pose_to_cell(pose(10.0, 2.25), 'map', g, role='goal')
    with pytest.raises(InvalidStart, match='not finite'):
        pose_to_cell(pose(float('nan'), 2.25), 'map', g)
    with pytest.raises(InvalidGoal, match='not finite'):
        pose_to_cell(pose(0.0, float('inf')), 'map', g, role='goal')
    x, y = g.cell_centre(1, 2)
    with pytest.raises(StartOccupied, match=r'cell \(1, 2\), an obstacle'):
        pose_to_cell(pose(x, y), 'map', g, free=free)
    assert pose_to_cell(pose(x, y), 'map', g) == (1, 2)     # without `free`: no check


def test_goal_cells_grow_by_the_radius_and_skip_obstacles():
    g = geometry(width=5, height=5, resolution=1.0, x=0.0, y=0.0)
    free = np.ones(g.shape, dtype=bool)
    free[2, 3] = False
    centre = pose(*g.cell_centre(2, 2))
    assert goal_cells([centre], 'map', g, free) == [(2, 2)]
    # Radius 1: the four straight neighbours (distance 1), not the diagonals (1.41).
    assert goal_cells([centre], 'map', g, free, radius=1.0) == [(1, 2), (2, 1), (2, 2), (3, 2)]
    two = [centre, pose(*g.cell_centre(0, 0))]
    assert goal_cells(two, 'map', g, free) == [(0, 0), (2, 2)]
    blocked = pose(*g.cell_centre(2, 3))
    with pytest.raises(GoalOccupied, match=r'cell \(2, 3\), an obstacle'):
        goal_cells([blocked], 'map', g, free)
    assert goal_cells([blocked], 'map', g, free, radius=1.0) == [(1, 3), (2, 2), (2, 4), (3, 3)]
    with pytest.raises(InvalidGoal, match='empty goal set'):
        goal_cells([], 'map', g, free)
    with pytest.raises(GoalOutsideMap, match=r'goal\[1\]'):
        goal_cells([centre, pose(-3.0, 0.5)], 'map', g, free)
    with pytest.raises(FrameMismatch):
        goal_cells([centre], 'base_link', g, free)
    with pytest.raises(InvalidParameter, match='goal_radius'):
        goal_cells([centre], 'map', g, free, radius=-1.0)


def test_goal_area_with_no_free_cell_is_occupied():
    g = geometry(width=3, height=3, resolution=1.0, x=0.0, y=0.0)
    free = np.zeros(g.shape, dtype=bool)
    with pytest.raises(GoalOccupied, match='no free cell within 1.5 m'):
        goal_cells([pose(1.5, 1.5)], 'map', g, free, radius=1.5)


# --------------------------------------------------------------------------- core -> messages

def test_route_to_path_poses_at_centres_facing_the_next_cell():
    g = geometry(resolution=1.0, x=10.0, y=20.0)
    route = np.array([[0, 0], [0, 1], [1, 2], [2, 2]])
    stamp = OccupancyGrid().header.stamp
    stamp.sec, stamp.nanosec = 7, 9
    path = route_to_path(route, g, stamp)
    assert path.header.frame_id == 'map'
    assert (path.header.stamp.sec, path.header.stamp.nanosec) == (7, 9)
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == \
        [(10.5, 20.5), (11.5, 20.5), (12.5, 21.5), (12.5, 22.5)]
    yaws = [yaw_of(p.pose.orientation) for p in path.poses]
    expected = [0.0, math.pi / 4, math.pi / 2, math.pi / 2]   # the last keeps the heading
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(yaws, expected))
    assert all((p.header.stamp.sec, p.header.frame_id) == (7, 'map') for p in path.poses)
    assert path_to_cells(path, g).tolist() == route.tolist()


def test_route_to_path_in_a_rotated_grid_faces_along_the_world_direction():
    g = geometry(resolution=1.0, x=0.0, y=0.0, yaw=math.pi / 2)
    path = route_to_path([[0, 0], [0, 1]], g)     # along the grid's x axis = world +y
    assert math.isclose(yaw_of(path.poses[0].pose.orientation), math.pi / 2)
    assert path_to_cells(path, g).tolist() == [[0, 0], [0, 1]]


@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.5, math.pi])
def test_every_pose_faces_the_world_direction_of_its_next_step(yaw):
    # Every 8-connected step (a lookup table) and jumps between far cells (computed): the
    # heading is the direction from this pose's position to the next one's.
    g = geometry(width=40, height=40, resolution=0.3, yaw=yaw)
    steps = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    route = np.cumsum([[20, 20]] + steps + steps[::-1], axis=0)
    jumps = np.array([[3, 4], [10, 30], [0, 0], [39, 1]])
    for cells in (route, jumps):
        path = route_to_path(cells, g)
        xy = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
        for i, p in enumerate(path.poses):
            a, b = (xy[i], xy[i + 1]) if i + 1 < len(xy) else (xy[i - 1], xy[i])
            expected = math.atan2(b[1] - a[1], b[0] - a[0])
            got = yaw_of(p.pose.orientation)
            assert abs(math.remainder(got - expected, 2 * math.pi)) < 1e-9
            assert math.isclose(p.pose.orientation.z ** 2 + p.pose.orientation.w ** 2, 1.0)


def test_one_cell_route_has_one_pose():
    path = route_to_path([[1, 1]], geometry())
    assert len(path.poses) == 1
    assert path.poses[0].pose.orientation.w == 1.0


def test_path_in_another_frame_is_refused():
    g = geometry()
    path = route_to_path([[0, 0]], g)
    path.header.frame_id = 'odom'
    with pytest.raises(FrameMismatch):
        path_to_cells(path, g)


def test_front_array_layout_and_values():
    front = np.array([[30, 7], [34, 2]])
    msg = front_to_array(front, [1, 2 ** 60], straight=10, resolution=0.05)
    assert [d.label for d in msg.layout.dim] == ['routes', 'length_m,cost_1,path_count']
    assert [(d.size, d.stride) for d in msg.layout.dim] == [(2, 6), (3, 3)]
    columns, table = decode_front(msg)
    assert columns == ['length_m', 'cost_1', 'path_count']
    # f1 / straight * resolution: 30 -> three straight cells of 0.05 m.
    assert np.allclose(table[:, 0], [0.15, 0.17])
    assert table[:, 1].tolist() == [7.0, 2.0]
    assert table[:, 2].tolist() == [1.0, float(2 ** 60)]


def test_front_array_with_two_cost_layers_and_empty():
    msg = front_to_array(np.array([[10, 1, 2]]), [3], 10, 1.0)
    assert decode_front(msg)[0] == front_columns(2) == ['length_m', 'cost_1', 'cost_2',
                                                        'path_count']
    empty = front_to_array(np.zeros((0, 2), dtype=np.int64), [], 10, 1.0)
    columns, table = decode_front(empty)
    assert columns == ['length_m', 'cost_1', 'path_count'] and table.shape == (0, 3)
    with pytest.raises(InvalidParameter, match='counts'):
        front_to_array(np.array([[10, 1]]), [], 10, 1.0)
    # An approximate database counts no paths: NaN.
    columns, table = decode_front(front_to_array(np.array([[10, 1], [12, 0]]), None, 10, 1.0))
    assert table[:, 1].tolist() == [1.0, 0.0] and np.isnan(table[:, 2]).all()


def test_markers_clear_then_one_line_and_one_label_per_route():
    g = geometry(resolution=1.0, x=0.0, y=0.0)
    routes = [np.array([[0, 0], [1, 1]]), np.array([[0, 0], [0, 1], [1, 1]]),
              np.array([[1, 1]])]
    front = np.array([[14, 9], [20, 4], [0, 1]])
    counts = [1, 2 ** 70, 5]
    out = route_markers(routes, front, counts, g, straight=10)
    assert out.markers[0].action == Marker.DELETEALL
    lines = [m for m in out.markers if m.type == Marker.LINE_STRIP]
    texts = [m for m in out.markers if m.type == Marker.TEXT_VIEW_FACING]
    assert [m.id for m in lines] == [0, 1, 2] and [m.id for m in texts] == [0, 1, 2]
    assert [(p.x, p.y) for p in lines[0].points] == [(0.5, 0.5), (1.5, 1.5)]
    assert len(lines[2].points) == 2            # a one-cell route still draws
    assert lines[0].color != lines[2].color
    assert f'{2 ** 70} paths' in texts[1].text  # the exact count
    assert '1.40 m' in texts[0].text
    assert all(m.header.frame_id == 'map' for m in out.markers)
    assert len(clear_markers('map').markers) == 1
    # Beyond 60 digits (and beyond str()'s 4300) in scientific notation; an approximate
    # database (counts None) names no count.
    big = route_markers(routes, front, [10 ** 60, 123456 * 10 ** 5000, 5], g, straight=10)
    texts = [m.text for m in big.markers if m.type == Marker.TEXT_VIEW_FACING]
    assert texts[0].endswith(', 1.000e60 paths') and texts[1].endswith(', 1.234e5005 paths')
    one = route_markers(routes[:1], front[:1], [10 ** 59], g, straight=10)
    one_text = [m.text for m in one.markers if m.type == Marker.TEXT_VIEW_FACING][0]
    assert texts[2].endswith(', 5 paths') and one_text.endswith(f', {10 ** 59} paths')
    approx = route_markers(routes, front, None, g, straight=10)
    texts = [m.text for m in approx.markers if m.type == Marker.TEXT_VIEW_FACING]
    assert texts[1] == '#1: 2.00 m, cost 4' and not any('paths' in t for t in texts)


def test_coverage_grid():
    g = geometry(width=3, height=2)
    cov = np.array([[True, False, False], [False, True, True]])
    msg = coverage_to_grid(cov, g)
    assert list(msg.data) == [100, 0, 0, 0, 100, 100]
    back = decode_grid(msg)
    assert back.geometry.same_as(g)
    with pytest.raises(InvalidGrid, match='does not match'):
        coverage_to_grid(np.zeros((3, 3), dtype=bool), g)


def test_diagnostic_array_values_are_strings():
    msg = diagnostic_array([(DiagnosticStatus.ERROR, 'cellmap_planner: database', 'boom',
                             {'labels': 12, 'state': 'failed'})])
    status = msg.status[0]
    assert status.level == DiagnosticStatus.ERROR and status.message == 'boom'
    assert {kv.key: kv.value for kv in status.values} == {'labels': '12', 'state': 'failed'}


def test_front_array_announces_its_request_paths_coverage_rows_and_error():
    front = np.array([[10, 5], [12, 3], [20, 1]])
    msg = front_to_array(front, [1, 2 ** 80, 3], 10, 0.5, 'database ab generation 2',
                         request=Stamp(7, 8), paths=3, pareto_set=Stamp(5, 6),
                         rows=[0, 4, 9], front_size=10)
    said = front_answer(msg)
    assert said.columns == front_columns(1) and said.table.shape == (3, 3)
    assert said.counts == [1, 2 ** 80, 3] and said.tag == 'database ab generation 2'
    assert said.request == Stamp(7, 8) and said.paths == 3 and said.pareto_set == Stamp(5, 6)
    assert said.rows == [0, 4, 9] and said.front_size == 10 and said.error is None
    # The older readers still read it (the new dimensions are of size 1, after the others).
    assert decode_front(msg)[0] == front_columns(1)
    empty = front_to_array(np.zeros((0, 2), int), [], 10, 0.5, '', request=Stamp(1, 2),
                           paths=0, error=(205, 'StartOccupied: cell (3, 4)\n is an obstacle'))
    said = front_answer(empty)
    assert said.paths == 0 and said.error == (205, 'StartOccupied: cell (3, 4) is an obstacle')
    assert said.front_size == 0 and said.rows is None
    plain = front_answer(front_to_array(front, None, 10, 0.5))
    assert plain.request is None and plain.paths is None and plain.counts is None
    with pytest.raises(InvalidParameter):
        front_to_array(front, [1, 1, 1], 10, 0.5, 't', rows=[1], front_size=4)
