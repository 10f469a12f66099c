"""
The answer format: how an answer of the node is laid out and read back, without ROS.

The one home of the contract between the planner and its clients.  The
ROS-free service writes the inputs tag with it, the node
(:mod:`cellmap_planner.ros.node`, through
:func:`cellmap_planner.ros.convert.front_to_array`) lays out its messages
with it, and a client reads an answer with it without importing the node
(the readers take the received message objects as they are: only their
fields are read, nothing here imports ROS).

What an answer carries:

* ``pareto_front`` (``std_msgs/Float64MultiArray``, :func:`front_layout`):
  one row per route, in front order (ascending length); ``layout.dim[0]``
  is labelled ``routes`` (:data:`FRONT_ROWS_LABEL`), ``dim[1]`` with the
  column names ``length_m,cost_1[,cost_2...],path_count``
  (:func:`front_columns`).  ``length_m`` is the path length in metres
  (``f1 / straight * resolution``), ``cost_k`` the sum of layer ``k`` over
  the route's cells, ``path_count`` the number of optimal paths as a float64
  (``inf`` beyond its range, NaN from an approximate database, which counts
  no paths).  Two dimensions of size 1 follow: ``dim[2].label`` is
  ``'inputs '`` + the answer's tag (:data:`FRONT_INPUTS_LABEL`,
  :func:`front_inputs`) and ``dim[3].label`` is ``'path_count_exact '`` +
  the exact counts as decimal digits, comma separated
  (:data:`FRONT_EXACT_COUNTS_LABEL`, :func:`front_exact_counts`; left out
  by an approximate database).  :func:`decode_front` reads the table back.
  More dimensions of size 1 follow, each found by the first word of its
  label (:func:`front_answer` reads them all): ``request <stamp>``, the
  stamp of the request this answers (each of its Paths carries it too);
  ``paths <n>``, how many ``pareto_paths`` messages of this answer follow
  (a client knows when it has the whole answer); ``pareto_set <stamp>``,
  the stamp of the ``pareto_set`` grid that holds this answer's coverage
  (an earlier one when the coverage did not change); with alternatives
  (the node's ``max_alternatives``), ``front_rows <i,j,...> of <n>``, the
  row of each route in the full front of ``n`` rows; in an empty answer
  (a failure), ``error <code> <text>``: Nav2's error code and the reason.
* The tag (:func:`answer_tag`): ``database <fingerprint> generation <n>
  map <stamp> <layer> <stamp>... goal <stamp>`` names the database
  (:func:`database_tag`, :func:`parse_database_tag`) and the stamps
  (``sec.nanosec``, :class:`Stamp`) of the map, cost and goal messages it
  was computed from (:func:`inputs_text`, :func:`parse_inputs`).  It is the
  text of the DELETEALL marker that opens every ``pareto_markers`` answer
  (:func:`markers_tag`), ``dim[2]`` of ``pareto_front`` and ``answers_from``
  on ``diagnostics``.
* Each route's label marker: :func:`route_label` (length, costs and the
  exact count, :func:`count_text`: in scientific notation beyond
  :data:`COUNT_TEXT_DIGITS` digits).

Counts of any size are written and read with :func:`exact_decimal` and
:func:`exact_int` (``str()`` and ``int()`` refuse more than 4300 digits).
"""

import collections
import math

import numpy as np

from .errors import InvalidParameter

__all__ = [
    'COUNT_TEXT_DIGITS', 'FRONT_ERROR_LABEL', 'FRONT_EXACT_COUNTS_LABEL', 'FRONT_INPUTS_LABEL',
    'FRONT_PATHS_LABEL', 'FRONT_REQUEST_LABEL', 'FRONT_ROWS_LABEL', 'FRONT_ROWS_OF_LABEL',
    'FRONT_SET_LABEL', 'FrontAnswer', 'FrontLayout', 'Stamp', 'answer_tag', 'count_text',
    'database_tag', 'decode_front', 'exact_decimal', 'exact_int', 'front_answer',
    'front_columns', 'front_exact_counts', 'front_inputs', 'front_layout', 'inputs_text',
    'markers_tag', 'parse_database_tag', 'parse_inputs', 'route_label', 'saturating_float',
]

#: Label of the first (row) dimension of the ``pareto_front`` array.
FRONT_ROWS_LABEL = 'routes'
#: First word of the label of the ``pareto_front`` dimension that holds the answer's tag.
FRONT_INPUTS_LABEL = 'inputs'
#: First word of the label of the ``pareto_front`` dimension that holds the exact counts.
FRONT_EXACT_COUNTS_LABEL = 'path_count_exact'
#: First words of the labels of the other ``pareto_front`` dimensions of size 1.
FRONT_REQUEST_LABEL = 'request'
FRONT_PATHS_LABEL = 'paths'
FRONT_SET_LABEL = 'pareto_set'
FRONT_ROWS_OF_LABEL = 'front_rows'
FRONT_ERROR_LABEL = 'error'
#: Digits of a path count a route's label shows in full (:func:`count_text`).
COUNT_TEXT_DIGITS = 60

_TAG_DATABASE = 'database'
_TAG_GENERATION = 'generation'


# --------------------------------------------------------------------------- numbers

def saturating_float(value):
    """Return ``float(value)`` of an int, ``inf`` (with its sign) beyond float64's range."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def exact_decimal(value):
    """
    Return the decimal digits of an int of any size.

    ``str()`` refuses ints of more than ``sys.get_int_max_str_digits()``
    digits (4300 by default); this converts such ints in chunks.
    """
    value = int(value)
    try:
        return str(value)
    except ValueError:
        pass
    sign = '-' if value < 0 else ''
    value = abs(value)
    chunk = 10 ** 1000
    parts = []
    while value:
        value, low = divmod(value, chunk)
        parts.append(low)
    text = str(parts[-1]) + ''.join(f'{p:01000d}' for p in reversed(parts[:-1]))
    return sign + text


def exact_int(text):
    """
    Return the int of decimal digits of any length (the inverse of :func:`exact_decimal`).

    ``int()`` refuses strings of more than ``sys.get_int_max_str_digits()``
    digits; this converts them in chunks.  Raises ValueError for anything but
    an optional ``-`` and digits.
    """
    text = text.strip()
    digits = text[1:] if text.startswith('-') else text
    if not digits.isdigit() or not digits.isascii():
        raise ValueError(f'not a decimal integer: {text[:40]!r}')
    value = 0
    for at in range(0, len(digits), 1000):
        part = digits[at:at + 1000]
        value = value * 10 ** len(part) + int(part)
    return -value if text.startswith('-') else value


def count_text(count, digits=COUNT_TEXT_DIGITS):
    """
    Return a path count as a label shows it: exact up to ``digits`` digits, else ``1.234e108``.

    The exact value of every count is in the ``pareto_front`` answer; a label
    of thousands of digits would only hide the picture.
    """
    text = exact_decimal(count)
    if len(text) <= digits:
        return text
    return f'{text[0]}.{text[1:4]}e{len(text) - 1}'


def route_label(index, vector, straight, resolution, count=None):
    """
    Return the text of route ``index``'s label marker: ``'#3: 14.22 m, cost 5999, 826 paths'``.

    ``vector`` is the route's objective vector (length, costs...), the length
    shown in metres (``f1 / straight * resolution``); ``count`` None (an
    approximate database) leaves the number of paths out.
    """
    vec = [int(v) for v in vector]
    length = vec[0] / float(straight) * resolution
    costs = ', '.join(str(v) for v in vec[1:])
    paths = '' if count is None else f', {count_text(count)} paths'
    return f'#{index}: {length:.2f} m, cost {costs}{paths}'


# --------------------------------------------------------------------------- the tag

class Stamp(collections.namedtuple('Stamp', 'sec nanosec')):
    """The stamp of a message (``builtin_interfaces/Time``): seconds and nanoseconds."""

    __slots__ = ()

    def text(self):
        """Return ``'<sec>.<nanosec, 9 digits>'``."""
        return f'{int(self.sec)}.{int(self.nanosec):09d}'

    @classmethod
    def parse(cls, text):
        """Return the Stamp of :meth:`text`'s output; raise ValueError for anything else."""
        sec, dot, nsec = text.partition('.')
        if not dot or len(nsec) != 9 or not nsec.isdigit() or not sec.lstrip('-').isdigit():
            raise ValueError(f'not a stamp: {text!r}')
        return cls(int(sec), int(nsec))


def inputs_text(provenance):
    """
    Return ``'map <stamp> <layer> <stamp>... goal <stamp>'`` (see :func:`parse_inputs`).

    ``provenance`` holds the stamps of the inputs: ``map_stamp``, ``costs``
    (``(layer name, stamp)`` in objective order) and ``goal``, as a
    :class:`cellmap_planner.service.Provenance` does.
    """
    words = ['map', provenance.map_stamp.text()]
    for name, stamp in provenance.costs:
        words += [name, stamp.text()]
    words += ['goal', provenance.goal.text()]
    return ' '.join(words)


def parse_inputs(text):
    """
    Return ``{input name: Stamp}`` read from a text holding :func:`inputs_text`.

    Words are read in pairs (name, stamp) after an optional leading
    ``database <fingerprint> generation <n>``; what is not a pair of a name
    and a stamp ends the reading.  Returns ``{}`` for a text naming no inputs.
    """
    words = text.split()
    if len(words) >= 4 and words[0] == _TAG_DATABASE and words[2] == _TAG_GENERATION:
        words = words[4:]
    out = {}
    for name, value in zip(words[::2], words[1::2]):
        try:
            out[name] = Stamp.parse(value)
        except ValueError:
            break
    return out


def database_tag(fingerprint, generation):
    """
    Return the text naming the database an answer comes from.

    ``'database <fingerprint> generation <n>'``: the fingerprint of the
    database (:attr:`ParetoDatabase.fingerprint`) and the node's input
    generation it served.
    """
    return f'{_TAG_DATABASE} {fingerprint} {_TAG_GENERATION} {int(generation)}'


def answer_tag(fingerprint, generation, provenance):
    """Return the whole tag of an answer: :func:`database_tag` then :func:`inputs_text`."""
    return f'{database_tag(fingerprint, generation)} {inputs_text(provenance)}'


def parse_database_tag(text):
    """
    Return ``(fingerprint, generation)`` named by a tag, or None when it names no database.

    ``text`` starts with :func:`database_tag` (what follows, the inputs, is
    ignored); None for anything else, such as the empty text of an answer no
    database could serve (no map, a full queue...).
    """
    words = text.split()
    if len(words) < 4 or words[0] != _TAG_DATABASE or words[2] != _TAG_GENERATION \
            or not words[3].isdigit():
        return None
    return words[1], int(words[3])


def markers_tag(markers):
    """Return the tag of a ``pareto_markers`` answer: its first marker's text ('' if none)."""
    return markers.markers[0].text if markers.markers else ''


# --------------------------------------------------------------------------- the front array

def front_columns(num_costs):
    """Return the column names of a ``pareto_front`` array with ``num_costs`` cost layers."""
    return ['length_m'] + [f'cost_{k + 1}' for k in range(num_costs)] + ['path_count']


class FrontLayout(collections.namedtuple('FrontLayout', 'dims table')):
    """
    A ``pareto_front`` array before it becomes a message.

    Attributes
    ----------
    dims : list of (str, int, int)
        ``(label, size, stride)`` of each layout dimension, in order.
    table : ndarray of float64, shape (rows, columns)
        The values, row by row (``data_offset`` 0).

    """

    __slots__ = ()


def front_layout(front, counts, straight, resolution, tag=None, num_costs=None, *,
                 request=None, paths=None, pareto_set=None, rows=None, front_size=None,
                 error=None):
    """
    Return the ``pareto_front`` array of a front as a :class:`FrontLayout`.

    Parameters
    ----------
    front : array_like of int, shape (m, 1 + K)
        The front, in order.
    counts : sequence of int, or None
        The exact number of optimal paths of each row; None (an approximate
        database) fills ``path_count`` with NaN and leaves the exact counts out.
    straight : int
        Length of a straight move (``length_m = f1 / straight * resolution``).
    resolution : float
        Side of a cell [m].
    tag : str, optional
        The answer's tag (:func:`answer_tag`); None: no ``inputs`` and no
        exact counts dimensions (the table alone).
    num_costs : int, optional
        K for an empty front of unknown width.
    request : Stamp, optional
        The stamp of the request answered (dimension ``request``).
    paths : int, optional
        How many ``pareto_paths`` messages follow (dimension ``paths``).
    pareto_set : Stamp, optional
        The stamp of the ``pareto_set`` grid of this answer's coverage.
    rows, front_size : sequence of int and int, optional
        With alternatives: the row of each route in the full front and its
        number of rows (dimension ``front_rows``).
    error : (int, str), optional
        An empty answer's Nav2 error code and reason (dimension ``error``).

    """
    front = np.asarray(front, dtype=np.int64)
    if front.ndim != 2:
        raise InvalidParameter(f'front: expected an array (m, 1 + K), got shape {front.shape}')
    if counts is not None and len(front) != len(counts):
        raise InvalidParameter(f'counts: {len(counts)} counts for a front of {len(front)} rows')
    k = front.shape[1] - 1 if front.shape[1] > 0 else (num_costs or 0)
    columns = front_columns(k)
    m = len(front)
    table = np.empty((m, len(columns)), dtype=np.float64)
    if m:
        table[:, 0] = front[:, 0] / float(straight) * float(resolution)
        table[:, 1:1 + k] = front[:, 1:]
        table[:, -1] = math.nan if counts is None else [saturating_float(c) for c in counts]
    dims = [(FRONT_ROWS_LABEL, m, m * len(columns)),
            (','.join(columns), len(columns), len(columns))]
    if tag is not None:
        dims.append((f'{FRONT_INPUTS_LABEL} {tag}'.rstrip(), 1, 1))
        if counts is not None:
            exact = ','.join(exact_decimal(c) for c in counts)
            dims.append((f'{FRONT_EXACT_COUNTS_LABEL} {exact}'.rstrip(), 1, 1))
    if request is not None:
        dims.append((f'{FRONT_REQUEST_LABEL} {Stamp(*request).text()}', 1, 1))
    if paths is not None:
        dims.append((f'{FRONT_PATHS_LABEL} {int(paths)}', 1, 1))
    if pareto_set is not None:
        dims.append((f'{FRONT_SET_LABEL} {Stamp(*pareto_set).text()}', 1, 1))
    if rows is not None:
        if len(rows) != len(front):
            raise InvalidParameter(f'rows: {len(rows)} rows for a front of {len(front)} rows')
        listed = ','.join(str(int(r)) for r in rows)
        dims.append((f'{FRONT_ROWS_OF_LABEL} {listed} of {int(front_size)}', 1, 1))
    if error is not None:
        code, text = error
        dims.append((f'{FRONT_ERROR_LABEL} {int(code)} {" ".join(str(text).split())}', 1, 1))
    return FrontLayout(dims, table)


def decode_front(msg):
    """
    Read a ``pareto_front`` array back: ``(columns, table)``.

    ``columns`` is the list of column names, ``table`` a float64 array
    (rows, columns).  ``msg`` is the received ``std_msgs/Float64MultiArray``
    (or anything with its ``layout`` and ``data`` fields).  Raises
    ``InvalidParameter`` for a layout other than :func:`front_layout`'s.
    """
    dims = msg.layout.dim
    # Dimensions of size 1 follow the columns (inputs, exact counts).
    if len(dims) < 2 or dims[0].label != FRONT_ROWS_LABEL \
            or any(int(d.size) != 1 for d in dims[2:]):
        raise InvalidParameter('pareto_front: expected two layout dimensions, the first '
                               f"labelled '{FRONT_ROWS_LABEL}' (and more of size 1)")
    rows, cols = int(dims[0].size), int(dims[1].size)
    columns = dims[1].label.split(',')
    if len(columns) != cols or len(msg.data) != msg.layout.data_offset + rows * cols:
        raise InvalidParameter(f'pareto_front: layout {rows} x {cols} does not match '
                               f'{len(columns)} column names and {len(msg.data)} values')
    table = np.asarray(msg.data, dtype=np.float64)[msg.layout.data_offset:]
    return columns, table.reshape(rows, cols)


def _size_one_label(msg, word):
    for dim in msg.layout.dim[2:]:
        first, _, rest = dim.label.partition(' ')
        if first == word:
            return rest
    return None


def front_inputs(msg):
    """Return the tag of a ``pareto_front`` answer (its inputs), '' when it names none."""
    return _size_one_label(msg, FRONT_INPUTS_LABEL) or ''


def front_exact_counts(msg):
    """Return the exact path counts (ints) of a ``pareto_front`` answer, or None without them."""
    rest = _size_one_label(msg, FRONT_EXACT_COUNTS_LABEL)
    if rest is None:
        return None
    return [exact_int(v) for v in rest.split(',')] if rest else []


class FrontAnswer(collections.namedtuple(
        'FrontAnswer', 'columns table counts tag request paths pareto_set rows front_size '
        'error')):
    """
    Everything a ``pareto_front`` answer says (:func:`front_answer`).

    Attributes
    ----------
    columns, table
        As :func:`decode_front` returns them.
    counts : list of int or None
        The exact path counts (None: an approximate database, or none sent).
    tag : str
        The answer's tag ('' when it names none).
    request : Stamp or None
        The stamp of the request it answers.
    paths : int or None
        How many ``pareto_paths`` messages belong to it.
    pareto_set : Stamp or None
        The stamp of the ``pareto_set`` grid of its coverage.
    rows : list of int or None
        With alternatives: each route's row in the full front, of ``front_size`` rows.
    front_size : int or None
        The rows of the full front (``len(table)`` without alternatives).
    error : (int, str) or None
        An empty answer's Nav2 error code and reason.

    """

    __slots__ = ()


def _stamp_label(msg, word):
    rest = _size_one_label(msg, word)
    try:
        return None if rest is None else Stamp.parse(rest)
    except ValueError:
        raise InvalidParameter(f'pareto_front: {word} {rest!r} is not a stamp') from None


def front_answer(msg):
    """
    Read a whole ``pareto_front`` answer back as a :class:`FrontAnswer`.

    Raises ``InvalidParameter`` for a layout :func:`front_layout` does not write.
    """
    columns, table = decode_front(msg)
    paths = _size_one_label(msg, FRONT_PATHS_LABEL)
    rows, size = None, len(table)
    listed = _size_one_label(msg, FRONT_ROWS_OF_LABEL)
    error = _size_one_label(msg, FRONT_ERROR_LABEL)
    try:
        paths = None if paths is None else int(paths)
        if listed is not None:
            numbers, _, of = listed.rpartition(' of ')
            rows = [int(v) for v in numbers.split(',')] if numbers else []
            size = int(of)
        if error is not None:
            code, _, text = error.partition(' ')
            error = (int(code), text)
    except ValueError:
        raise InvalidParameter('pareto_front: unreadable paths, front_rows or error '
                               f'dimension ({paths!r}, {listed!r}, {error!r})') from None
    return FrontAnswer(columns, table, front_exact_counts(msg), front_inputs(msg),
                       _stamp_label(msg, FRONT_REQUEST_LABEL), paths,
                       _stamp_label(msg, FRONT_SET_LABEL), rows, size, error)
