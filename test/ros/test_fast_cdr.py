"""
The hand-written CDR of paths and markers, its start-up check and the fallback to objects.

The bytes are compared with rclpy's own serialisation (all but the alignment
padding, which a middleware leaves unset); the check is forced to fail by a
writer that emits one wrong byte, a writer that raises and a middleware that
writes big-endian CDR, and the fallback then gives the same messages.
"""

import inspect

from cellmap_planner import errors
from cellmap_planner.answer import database_tag
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.ros import convert, fast_cdr
from cellmap_planner.ros.convert import route_markers, route_to_path
from cellmap_planner.ros.fast_cdr import (cdr_difference, serialize_markers, serialize_path,
                                          verify, Writers)
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

pytestmark = pytest.mark.ros


def sample(seed, m=3, frame='map', yaw=0.7):
    rng = np.random.default_rng(seed)
    g = GridGeometry(30, 20, 0.05 + rng.random(), float(rng.normal(0, 50)),
                     float(rng.normal(0, 50)), yaw, frame)
    routes = [rng.integers(0, 20, (int(rng.integers(1, 30)), 2)) for _ in range(m)]
    front = np.sort(rng.integers(0, 10 ** 6, (m, 3)), axis=0)
    counts = [int(rng.integers(1, 2 ** 62)) * 1000 for _ in range(m)]   # beyond int64
    stamp = Header().stamp
    stamp.sec, stamp.nanosec = int(rng.integers(-2 ** 31, 2 ** 31)), int(rng.integers(10 ** 9))
    return g, routes, front, counts, stamp, database_tag('cd' * 32, int(rng.integers(10 ** 6)))


class FieldError(Exception):
    pass


def flip_last_byte(writer):
    def wrong(*args, **kwargs):
        data = bytearray(writer(*args, **kwargs))
        data[-1] ^= 0x01
        return bytes(data)
    return wrong


# --------------------------------------------------------------------------- the bytes

@pytest.mark.parametrize('frame', ['map', 'ab', 'odom_x', '', 'a' * 13, 'kört'])
@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.5])
def test_written_bytes_are_rclpys_but_the_padding(frame, yaw):
    for seed, m in ((0, 0), (1, 1), (2, 4)):
        g, routes, front, counts, stamp, tag = sample([seed, len(frame)], m, frame, yaw)
        for route in routes + [np.zeros((0, 2), dtype=np.int64)]:
            data = serialize_path(route, g, stamp)
            assert cdr_difference(data, route_to_path(route, g, stamp)) is None
            assert deserialize_message(data, Path) == route_to_path(route, g, stamp)
        data = serialize_markers(routes, front, counts, g, 10, stamp, database=tag)
        expected = route_markers(routes, front, counts, g, 10, stamp, database=tag)
        assert cdr_difference(data, expected) is None
        # Through rclpy both ways: the colours are float32 on the wire.
        assert deserialize_message(data, MarkerArray) == \
            deserialize_message(serialize_message(expected), MarkerArray)


def test_the_comparison_sees_every_data_byte_and_ignores_only_padding():
    g, routes, front, counts, stamp, tag = sample(7, 2)
    cases = [(serialize_path(routes[0][:3], g, stamp), route_to_path(routes[0][:3], g, stamp)),
             (serialize_markers(routes[:1], front[:1], counts[:1], g, 10, stamp, database=tag),
              route_markers(routes[:1], front[:1], counts[:1], g, 10, stamp, database=tag))]
    for data, message in cases:
        walker = fast_cdr._PaddingWalker(data)
        walker.message(type(message))
        assert walker.pos == len(data) and walker.padding
        assert all(data[i] == 0 for i in walker.padding)      # the writers pad with zeros
        for i in range(len(data)):
            changed = bytearray(data)
            changed[i] ^= 0x40
            why = cdr_difference(bytes(changed), message)
            if i in walker.padding:
                assert why is None, i
            else:
                assert why is not None and f'byte {i} ' in why, i
        assert 'bytes written' in cdr_difference(data + b'\x00', message)


# --------------------------------------------------------------------------- the check

def test_verify_passes_on_this_system():
    ok, detail = verify()
    assert ok, detail
    assert 'nav_msgs/msg/Path' in detail and 'visualization_msgs/msg/MarkerArray' in detail
    writers = Writers.checked()
    assert writers.verified and writers.detail == detail
    g, routes, front, counts, stamp, tag = sample(3)
    assert writers.path(routes[0], g, stamp) == serialize_path(routes[0], g, stamp)
    assert writers.markers(routes, front, counts, g, 10, stamp, 'pareto', tag) == \
        serialize_markers(routes, front, counts, g, 10, stamp, database=tag)


def test_a_wrong_path_byte_forces_the_fallback(monkeypatch):
    g, routes, front, counts, stamp, tag = sample(4)
    good = serialize_path(routes[1], g, stamp)
    monkeypatch.setattr(fast_cdr, 'serialize_path', flip_last_byte(serialize_path))
    ok, detail = verify()
    assert not ok
    assert 'nav_msgs/msg/Path' in detail and 'byte' in detail
    writers = Writers.checked()
    assert not writers.verified and writers.detail == detail
    out = writers.path(routes[1], g, stamp)
    assert isinstance(out, Path)
    assert deserialize_message(serialize_message(out), Path) == deserialize_message(good, Path)


def test_a_broken_marker_writer_forces_the_fallback(monkeypatch):
    g, routes, front, counts, stamp, tag = sample(5)
    good = serialize_markers(routes, front, counts, g, 10, stamp, database=tag)
    monkeypatch.setattr(fast_cdr, 'serialize_markers', flip_last_byte(serialize_markers))
    ok, detail = verify()
    assert not ok and 'visualization_msgs/msg/MarkerArray' in detail
    out = Writers(False).markers(routes, front, counts, g, 10, stamp, database=tag)
    assert isinstance(out, MarkerArray)
    assert deserialize_message(serialize_message(out), MarkerArray) == \
        deserialize_message(good, MarkerArray)

    def raises(self, *args, **kwargs):
        raise FieldError('a field the writer does not know')

    monkeypatch.setattr(fast_cdr, 'serialize_markers', serialize_markers)
    monkeypatch.setattr(fast_cdr._MarkerWriter, 'write', raises)
    ok, detail = verify()
    assert not ok
    assert 'visualization_msgs/msg/MarkerArray' in detail and 'FieldError' in detail


def test_another_middleware_encoding_forces_the_fallback(monkeypatch):
    # A middleware writing big-endian CDR (or any other encapsulation) is not what the
    # writers write: the first message type checked says so.
    def big_endian(message):
        data = bytearray(serialize_message(message))
        data[1] = 0x00
        return bytes(data)

    monkeypatch.setattr(fast_cdr, '_serialize_message', big_endian)
    ok, detail = verify()
    assert not ok and 'nav_msgs/msg/Path' in detail and 'byte 1 ' in detail


# --------------------------------------------------------------------------- errors

def test_ros_side_errors_are_the_ones_of_errors():
    assert errors.NAV2_TF_ERROR == errors.FrameMismatch.error_code == 202
    from cellmap_planner.ros import executor, node, params
    for module in (convert, executor, fast_cdr, node, params):
        for name, cls in vars(module).items():
            if inspect.isclass(cls) and issubclass(cls, errors.PlannerError):
                assert cls.__module__ == 'cellmap_planner.errors', f'{module.__name__}.{name}'


@pytest.mark.parametrize('frame', ['map', '', 'a_much_longer_frame_name'])
def test_deserialize_path_reads_what_the_writers_and_rclpy_write(frame):
    # The client's reader: the node's CDR and rclpy's (pose headers of other lengths too).
    rng = np.random.default_rng(len(frame))
    g = GridGeometry(40, 30, 0.05, 1.5, -2.0, 0.3, frame)
    for n in (0, 1, 2, 7, 400):
        route = rng.integers(0, 30, (n, 2))
        stamp = Header().stamp
        stamp.sec, stamp.nanosec = int(rng.integers(0, 2 ** 31)), int(rng.integers(10 ** 9))
        msg = route_to_path(route, g, stamp)
        uneven = route_to_path(route, g, stamp)
        for i, pose in enumerate(uneven.poses):
            pose.header = Header(stamp=stamp, frame_id='x' * (i % 4))
        for data, source in ((serialize_path(route, g, stamp), msg),
                             (serialize_message(msg), msg),
                             (serialize_message(uneven), uneven)):
            got = fast_cdr.deserialize_path(data)
            want = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z,
                              p.pose.orientation.x, p.pose.orientation.y,
                              p.pose.orientation.z, p.pose.orientation.w]
                             for p in source.poses]).reshape(-1, 7)
            assert got.stamp == (stamp.sec, stamp.nanosec) and got.frame_id == frame
            assert np.array_equal(got.poses, want)
    with pytest.raises(ValueError):
        fast_cdr.deserialize_path(b'\x00\x01\x00\x00' + b'\x01' * 10)
    with pytest.raises(ValueError):
        fast_cdr.deserialize_path(serialize_path(np.zeros((5, 2), int), g)[:-30])
