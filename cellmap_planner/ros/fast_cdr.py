"""
Hand-written CDR of the two large answers (paths and markers), checked against rclpy.

Building ``nav_msgs/Path`` and ``visualization_msgs/MarkerArray`` objects and
having rclpy convert them costs about 25 us per pose; :func:`serialize_path`
and :func:`serialize_markers` write the bytes ``Publisher.publish`` sends
(it sends ``bytes`` as they are) in under 1 us per pose, which matters for
answers of thousands of poses.

The writers hard-code what they write: XCDR1 little endian (the
encapsulation every Jazzy middleware uses) and Jazzy's field lists of
``Path`` and ``Marker``.  A message or distro change would make them write
wrong bytes, so :func:`verify` serialises one sample of each message with
both the writers here and ``rclpy.serialization.serialize_message`` of the
equivalent message objects (:func:`cellmap_planner.ros.convert.route_to_path`
and :func:`~cellmap_planner.ros.convert.route_markers`) and compares the
bytes.  The node checks once at start-up and publishes through
:class:`Writers`: CDR bytes when the check passed, the message objects
(slower, always correct) when it did not.

A middleware leaves the alignment padding of its CDR unset (it holds
whatever the buffer held), the writers here write zeros: :func:`verify`
compares every byte but the padding, which it finds by walking rclpy's bytes
along the installed message definitions
(``get_fields_and_field_types()``), independently of the writers.
"""

from dataclasses import dataclass
import functools
import importlib
import struct

from nav_msgs.msg import Path
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from .convert import marker_parts, marker_scales, route_markers, route_to_path, stamp_or_zero
from ..answer import database_tag
from ..geometry import GridGeometry

__all__ = ['DecodedPath', 'Writers', 'cdr_difference', 'deserialize_path', 'serialize_markers',
           'serialize_path', 'verify']


# CDR (XCDR1, little endian) as the ROS 2 middlewares serialize messages: a 4-byte
# encapsulation header, then each value aligned to its size from the end of that header.
_CDR_LE = b'\x00\x01\x00\x00'


def _cdr_header(stamp, frame_id):
    """Return the CDR of a std_msgs/Header (it starts 4-aligned and needs nothing more)."""
    text = frame_id.encode('utf-8') + b'\x00'
    return (int(stamp.sec).to_bytes(4, 'little', signed=True)
            + int(stamp.nanosec).to_bytes(4, 'little') + len(text).to_bytes(4, 'little') + text)


def serialize_path(route, geometry, stamp=None):
    """
    Return :func:`~cellmap_planner.ros.convert.route_to_path` of the same arguments as CDR.

    The CDR a ROS 2 middleware writes for that ``nav_msgs/Path`` (what
    ``rclpy.serialization.serialize_message`` returns, with zero padding):
    ``Publisher.publish`` sends bytes as they are.  Building the message
    objects and having rclpy convert them costs about 25 us per pose; this
    costs under 1 us, which matters for answers of thousands of poses.
    """
    cells = np.asarray(route, dtype=np.int64).reshape(-1, 2)
    header = _cdr_header(stamp_or_zero(stamp), geometry.frame_id)
    n = len(cells)
    head = bytearray(header)
    head += b'\x00' * (-len(head) % 4) + n.to_bytes(4, 'little')
    if n == 0:
        return _CDR_LE + bytes(head)
    xs, ys = geometry.cell_centres(cells[:, 0], cells[:, 1])
    qz, qw = geometry.step_headings(cells)
    values = np.zeros((n, 7), dtype='<f8')      # position x y z, orientation x y z w
    values[:, 0], values[:, 1], values[:, 5], values[:, 6] = xs, ys, qz, qw
    # The first pose starts 4-aligned; after its 7 doubles every pose starts 8-aligned.
    first_pad = -(len(head) + len(header)) % 8
    pad = -len(header) % 8
    record = len(header) + pad + 56
    layout = np.dtype({'names': ['header', 'pose'], 'formats': [f'V{len(header)}', ('<f8', (7,))],
                       'offsets': [0, len(header) + pad], 'itemsize': record})
    body = np.zeros(n - 1, dtype=layout)
    body['header'] = np.void(header)
    body['pose'] = values[1:]
    return b''.join((_CDR_LE, bytes(head), header, b'\x00' * first_pad, values[0].tobytes(),
                     body.tobytes()))


@dataclass(frozen=True, eq=False)
class DecodedPath:
    """
    A ``nav_msgs/Path`` read from its CDR by :func:`deserialize_path`.

    Attributes
    ----------
    stamp : (int, int)
        ``header.stamp``: seconds and nanoseconds.
    frame_id : str
        ``header.frame_id``.
    poses : ndarray of float64, shape (L, 7)
        Per pose: position x, y, z and orientation x, y, z, w (the poses'
        own headers are not kept).

    """

    stamp: tuple
    frame_id: str
    poses: np.ndarray


def deserialize_path(data):
    """
    Return a serialized ``nav_msgs/Path`` (XCDR1 little endian) as a :class:`DecodedPath`.

    The reader of :func:`serialize_path`'s bytes, for clients that take
    ``pareto_paths`` raw (``create_subscription(..., raw=True)``): a
    thousand poses cost a few microseconds as one numpy view, where rclpy's
    message objects cost about 25 us per pose.  Poses whose headers all have
    the length of the first (what the node writes) are read at once; others
    pose by pose.  Raises ValueError for bytes that are not such a Path.
    """
    b = memoryview(data).cast('B')
    if len(b) < 20 or bytes(b[:4]) != _CDR_LE:
        raise ValueError('not a little-endian XCDR1 message')
    body = b[4:]
    try:
        sec, nsec, text = struct.unpack_from('<iII', body, 0)
        frame_id = bytes(body[12:12 + text]).rstrip(b'\x00').decode('utf-8')
        at = 12 + text
        at += -at % 4
        (n,) = struct.unpack_from('<I', body, at)
        at += 4
        poses = np.empty((n, 7), dtype=np.float64)
        if n and not _uniform_poses(body, at, n, poses):
            for i in range(n):
                (text,) = struct.unpack_from('<I', body, at + 8)
                at += 12 + text
                at += -at % 8
                poses[i] = struct.unpack_from('<7d', body, at)
                at += 56
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'not a serialized nav_msgs/Path ({exc})') from None
    return DecodedPath((sec, nsec), frame_id, poses)


def _uniform_poses(body, at, n, poses):
    """Read ``n`` poses at ``at`` when their headers share one length; return whether so."""
    (text,) = struct.unpack_from('<I', body, at + 8)
    first = at + 12 + text
    first += -first % 8
    head = 12 + text
    record = head + (-head % 8) + 56
    end = first + 56 + (n - 1) * record
    if end > len(body):
        raise ValueError(f'a Path of {n} poses needs {end} bytes, got {len(body)}')
    if n > 1:
        # The frame_id length of every later pose header, read in place.
        lengths = np.ndarray((n - 1,), dtype='<u4', buffer=body, offset=first + 56 + 8,
                             strides=(record,))
        if (lengths != text).any():
            return False
        poses[1:] = np.ndarray((n - 1, 7), dtype='<f8', buffer=body,
                               offset=first + 56 + head + (-head % 8), strides=(record, 8))
    poses[0] = np.frombuffer(body, dtype='<f8', count=7, offset=first)
    return True


class _Cdr:
    """A CDR (XCDR1, little endian) writer: each value aligned to its size."""

    def __init__(self):
        self.buf = bytearray()

    def align(self, n):
        self.buf += bytes(-len(self.buf) % n)

    def pack(self, fmt, size, *values):
        self.align(size)
        self.buf += struct.pack('<' + fmt, *values)

    def string(self, text):
        data = text.encode('utf-8') + b'\x00'
        self.pack('I', 4, len(data))
        self.buf += data

    def header(self, stamp, frame_id):
        self.pack('iI', 4, int(stamp.sec), int(stamp.nanosec))
        self.string(frame_id)

    def message(self):
        return _CDR_LE + bytes(self.buf)


@functools.lru_cache(maxsize=None)
def _cdr_marker_tail(before_text, misalign):
    """
    Return the CDR of a Marker's fields before (or after) its ``text``, all empty.

    They hold 4-byte values, strings and a bool only: their bytes depend on the
    position they start at modulo 4 (``misalign``), never on the marker.
    """
    w = _Cdr()
    w.buf += bytes(misalign)
    if before_text:
        w.pack('I', 4, 0)                        # colors
        w.string('')                             # texture_resource
        w.header(Header().stamp, '')             # texture: header, format, data
        w.string('')
        w.pack('I', 4, 0)
        w.pack('I', 4, 0)                        # uv_coordinates
    else:
        w.string('')                             # mesh_resource
        w.string('')                             # mesh_file: filename, data
        w.pack('I', 4, 0)
        w.pack('?', 1, False)                    # mesh_use_embedded_materials
    return bytes(w.buf[misalign:])


class _MarkerWriter:
    """
    Writes Markers of one answer that differ only in id, position, colour, points and text.

    The fields up to the points are written once per start position modulo 8
    (their alignment) and then copied, with the four varying values patched
    in; the orientation is the identity, the lifetime zero, nothing is
    frame-locked and the fields after ``points`` are empty but ``text``.
    """

    def __init__(self, stamp, frame_id, ns, kind, action, scale):
        self._fields = (stamp, frame_id, ns, kind, action, scale)
        self._heads = {}

    def _head(self, misalign):
        stamp, frame_id, ns, kind, action, scale = self._fields
        w = _Cdr()
        w.buf += bytes(misalign)
        w.header(stamp, frame_id)
        w.string(ns)
        w.align(4)
        at_id = len(w.buf) - misalign
        w.pack('iii', 4, 0, kind, action)
        w.align(8)
        at_pose = len(w.buf) - misalign
        w.pack('10d', 8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, *scale)
        at_rgba = len(w.buf) - misalign
        w.pack('4f', 4, 0.0, 0.0, 0.0, 0.0)
        w.pack('iI', 4, 0, 0)                    # lifetime
        w.pack('?', 1, False)                    # frame_locked
        w.align(4)
        at_points = len(w.buf) - misalign
        w.pack('I', 4, 0)
        return bytes(w.buf[misalign:]), at_id, at_pose, at_rgba, at_points

    def write(self, buf, ident, position, rgba, xs=(), ys=(), text=''):
        """Append one marker to ``buf`` (a bytearray holding the CDR after its encapsulation)."""
        misalign = len(buf) % 8
        head = self._heads.get(misalign)
        if head is None:
            head = self._heads[misalign] = self._head(misalign)
        data, at_id, at_pose, at_rgba, at_points = head
        at = len(buf)
        buf += data
        struct.pack_into('<i', buf, at + at_id, ident)
        struct.pack_into('<3d', buf, at + at_pose, *position)
        struct.pack_into('<4f', buf, at + at_rgba, *rgba)
        struct.pack_into('<I', buf, at + at_points, len(xs))
        if len(xs):
            buf += bytes(-len(buf) % 8)
            points = np.zeros((len(xs), 3), dtype='<f8')
            points[:, 0], points[:, 1] = xs, ys
            buf += points.tobytes()
        buf += _cdr_marker_tail(True, len(buf) % 4)
        label = text.encode('utf-8') + b'\x00'
        buf += bytes(-len(buf) % 4) + len(label).to_bytes(4, 'little') + label
        buf += _cdr_marker_tail(False, len(buf) % 4)


def serialize_markers(routes, front, counts, geometry, straight, stamp=None, ns='pareto',
                      database=''):
    """
    Return :func:`~cellmap_planner.ros.convert.route_markers` of the same arguments as CDR.

    Like :func:`serialize_path`: the CDR of that ``MarkerArray``, for
    ``Publisher.publish``, written without building the message objects.
    """
    stamp = stamp_or_zero(stamp)
    frame = geometry.frame_id
    width, height = marker_scales(geometry)
    w = _Cdr()
    w.pack('I', 4, 1 + 2 * len(routes))
    origin = (0.0, 0.0, 0.0)
    clear = _MarkerWriter(stamp, frame, '', Marker.ARROW, Marker.DELETEALL, (0.0, 0.0, 0.0))
    clear.write(w.buf, 0, origin, (0.0, 0.0, 0.0, 0.0), text=database)
    lines = _MarkerWriter(stamp, frame, f'{ns}_routes', Marker.LINE_STRIP, Marker.ADD,
                          (width, 0.0, 0.0))
    labels = _MarkerWriter(stamp, frame, f'{ns}_labels', Marker.TEXT_VIEW_FACING, Marker.ADD,
                           (0.0, 0.0, height))
    above = 2.0 * geometry.resolution
    for i, xs, ys, rgba, label in marker_parts(routes, front, counts, geometry, straight):
        lines.write(w.buf, i, origin, rgba, xs, ys)
        mid = len(xs) // 2
        labels.write(w.buf, i, (xs[mid], ys[mid], above), rgba, text=label)
    return w.message()


# --------------------------------------------------------------------------- the switch

@dataclass(frozen=True)
class Writers:
    """
    The writers the node publishes answers with: CDR bytes, or message objects.

    ``Writers(verified=True)`` returns the bytes of :func:`serialize_path`
    and :func:`serialize_markers`; ``Writers(verified=False)`` the message
    objects of :func:`~cellmap_planner.ros.convert.route_to_path` and
    :func:`~cellmap_planner.ros.convert.route_markers`.  ``Publisher.publish``
    takes either; a subscriber receives the same message.
    :meth:`checked` runs :func:`verify` and keeps its detail for the log.

    Attributes
    ----------
    verified : bool
        True to write CDR bytes.
    detail : str
        What :func:`verify` said ('' when not checked).

    """

    verified: bool
    detail: str = ''

    @classmethod
    def checked(cls):
        """Return the Writers that :func:`verify` allows on this system."""
        ok, detail = verify()
        return cls(ok, detail)

    def path(self, route, geometry, stamp=None):
        """Return a route as a ``nav_msgs/Path``: CDR bytes, or the message object."""
        if self.verified:
            return serialize_path(route, geometry, stamp)
        return route_to_path(route, geometry, stamp)

    def markers(self, routes, front, counts, geometry, straight, stamp=None, ns='pareto',
                database=''):
        """Return the markers of an answer as a ``MarkerArray``: CDR bytes, or the object."""
        if self.verified:
            return serialize_markers(routes, front, counts, geometry, straight, stamp, ns,
                                     database)
        return route_markers(routes, front, counts, geometry, straight, stamp, ns, database)


# --------------------------------------------------------------------------- the check

# CDR sizes (and alignments) of the primitive types of a message definition.
_PRIMITIVE_SIZES = {
    'boolean': 1, 'byte': 1, 'octet': 1, 'char': 1, 'int8': 1, 'uint8': 1,
    'int16': 2, 'uint16': 2, 'int32': 4, 'uint32': 4, 'float': 4,
    'int64': 8, 'uint64': 8, 'double': 8,
}


class _PaddingWalker:
    """
    Walks XCDR1 bytes along a message definition and records which bytes are padding.

    Knows nothing of the writers above: the layout comes from the message
    classes' ``get_fields_and_field_types()``.  Raises ``ValueError`` when the
    bytes end early or a type is not one it knows.
    """

    def __init__(self, data):
        self.data = data
        self.pos = 4                # after the encapsulation header
        self.padding = set()

    def _advance(self, n):
        self.pos += n
        if self.pos > len(self.data):
            raise ValueError(f'the bytes end at {len(self.data)}, the definition needs '
                             f'{self.pos}')

    def _align(self, n):
        gap = -(self.pos - 4) % n
        self.padding.update(range(self.pos, self.pos + gap))
        self._advance(gap)

    def _count(self):
        self._align(4)
        at = self.pos
        self._advance(4)
        return int.from_bytes(self.data[at:at + 4], 'little')

    def message(self, cls):
        for type_name in cls.get_fields_and_field_types().values():
            self._field(type_name)

    def _field(self, type_name):
        if type_name.startswith('sequence<'):
            inner = type_name[len('sequence<'):-1].split(',')[0].strip()
            self._items(inner, self._count())
        elif type_name.endswith(']'):
            inner, _, size = type_name[:-1].partition('[')
            self._items(inner, int(size))
        elif type_name == 'string' or type_name.startswith('string<'):
            self._advance(self._count())
        elif type_name in _PRIMITIVE_SIZES:
            size = _PRIMITIVE_SIZES[type_name]
            self._align(size)
            self._advance(size)
        else:
            self.message(_message_class(type_name))

    def _items(self, type_name, n):
        size = _PRIMITIVE_SIZES.get(type_name)
        if size is not None:
            if n:
                self._align(size)
                self._advance(n * size)
            return
        for _ in range(n):
            self._field(type_name)


@functools.lru_cache(maxsize=None)
def _message_class(type_name):
    """Return the class of a message type named ``pkg/Name`` or ``pkg/msg/Name``."""
    parts = type_name.split('/')
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f'unknown field type {type_name!r}')
    module = importlib.import_module(f'{parts[0]}.msg')
    return getattr(module, parts[-1])


def _type_name(cls):
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def cdr_difference(written, message):
    """
    Return None when ``written`` is rclpy's CDR of ``message``, else what differs.

    ``written`` (bytes) must equal ``serialize_message(message)`` in length
    and in every byte that is not alignment padding (the padding is found by
    walking rclpy's bytes along the message definition), and read back as
    the same message.  rclpy's own bytes not following the definition is a
    difference too (the writers cannot be checked then); ``ValueError`` when
    they end before it does.
    """
    cls = type(message)
    reference = _serialize_message(message)
    walker = _PaddingWalker(reference)
    walker.message(cls)
    if walker.pos != len(reference):
        return (f"rclpy's {len(reference)} bytes do not follow the definition "
                f'({walker.pos} bytes)')
    if len(written) != len(reference):
        return f'{len(written)} bytes written, rclpy writes {len(reference)}'
    for i, (a, b) in enumerate(zip(written, reference)):
        if a != b and i not in walker.padding:
            return f'byte {i} is {a:#04x}, rclpy writes {b:#04x}'
    if deserialize_message(written, cls) != deserialize_message(reference, cls):
        return 'the bytes read back as another message'
    return None


def _serialize_message(message):
    # One indirection, so that a test can stand in for another middleware or distro.
    return serialize_message(message)


def _samples():
    """Yield ``(name, kind, arguments)``: what verify() writes both ways."""
    stamp = Header().stamp
    stamp.sec, stamp.nanosec = -1234567, 987654321
    # Straight and diagonal steps, a jump and a single cell; frames of 3, 6 and 0
    # characters shift the alignment of everything after the header.
    route = np.array([[0, 0], [0, 1], [1, 2], [2, 2], [2, 1], [4, 6]], dtype=np.int64)
    for frame in ('map', 'odom_x', ''):
        for yaw in (0.0, 0.7):
            g = GridGeometry(7, 5, 0.25, -1.5, 2.0, yaw, frame)
            where = f"frame '{frame}', yaw {yaw:g}"
            for cells in (route, route[:1], route[:0]):
                yield f'{len(cells)} poses, {where}', 'path', (cells, g, stamp)
            routes = [route, route[:1], route[1:4]]
            front = np.array([[52, 90, 3], [0, 7, 1], [24, 60, 2]], dtype=np.int64)
            counts = [1, 2 ** 70, 12]
            tag = database_tag('ab' * 32, 41)
            yield (f'3 routes, {where}', 'markers',
                   (routes, front, counts, g, 10, stamp, 'pareto', tag))
            yield (f'DELETEALL only, {where}', 'markers',
                   ([], front[:0], [], g, 10, stamp, 'p', ''))


def verify():
    """
    Check the hand-written CDR against rclpy's serialisation on this system.

    Writes one sample of each kind the writers produce (paths of several
    poses with yawed headings, of one pose and of none; marker arrays with a
    DELETEALL marker carrying a database tag, line strips and text labels)
    with :func:`serialize_path` / :func:`serialize_markers`, and compares the
    bytes with ``serialize_message`` of the equivalent message objects (all
    but the alignment padding, see the module docstring).

    Returns
    -------
    ok : bool
        True when every sample matched.
    detail : str
        What was checked, or the first difference, naming the message type
        and the sample.

    """
    checked = 0
    for name, kind, args in _samples():
        cls = Path if kind == 'path' else MarkerArray
        try:
            if kind == 'path':
                written, message = serialize_path(*args), route_to_path(*args)
            else:
                written, message = serialize_markers(*args), route_markers(*args)
            why = cdr_difference(written, message)
        except Exception as exc:    # a broken writer must cost speed, never the node
            why = f'{type(exc).__name__}: {exc}'
        if why is not None:
            return False, (f'hand-written CDR of {_type_name(cls)} differs from rclpy '
                           f'({name}): {why}')
        checked += 1
    return True, (f'hand-written CDR of {_type_name(Path)} and {_type_name(MarkerArray)} '
                  f'matches rclpy ({checked} samples)')
