"""
The planning service's state machine: what the node knows and decides.

:class:`PlanningService` owns the state machine of the ROS node, without
ROS: the latest valid message of each input (the map, each cost layer, the
goal), their composition once their geometries agree, the build
generations, the requests that wait for a database and what each answer was
computed from.  The node (:mod:`cellmap_planner.ros.node`) only turns
messages into the plain data taken here and answers into messages; tests
drive this class directly, without DDS.

What a client can rely on:

* **Inputs are state, not events.**  Each input keeps its latest valid
  message.  A malformed one (:class:`GridInput` of the wrong shape or values,
  a goal outside the map or on an obstacle) is refused on arrival and never
  replaces a good one.  A valid grid that does not match the others (another
  size, resolution, origin or frame) is kept, not dropped, and used as soon
  as the other inputs agree with it: map and cost grids may arrive in any
  order, any number of times (latched re-deliveries of the same content
  change nothing).
* **Builds.**  Every new consistent input set (a *composition*: map, every
  cost layer, goal) gets a generation number and is built in a worker
  (:class:`BuildWorker`).  A change of the map or of the goal supersedes
  (cancels) a build of the old ones; a cost-only change never cancels the
  running build: the newest pending composition is built next (coalesced,
  intermediate ones are skipped).  A composition of the same map geometry as
  the served database (cost-only updates, obstacles changed within the map)
  is repaired from it when the builder repairs (:meth:`PlanningService.repair_base`):
  an identical database, at the cost of what changed.  How a job is built
  (cache, repair, kernels, the thread) is :mod:`cellmap_planner.service.builds`.
* **Answers.**  A request is answered from the newest complete database of
  the *current* map and goal (same geometry, frame and obstacles), even when
  a newer cost grid is still being built; never from an older map or
  another goal.  Otherwise it waits (bounded: ``max_queued`` requests, each
  at most its timeout) and then fails with a typed error carrying Nav2's
  code.  Every answer names its inputs (:class:`Provenance`: the stamps of
  the map, cost and goal messages, the generation).
"""

import collections
from dataclasses import dataclass, field, replace
import itertools
import math
import threading
import time
import traceback

import numpy as np

from ..alternatives import validate_alternatives
from ..answer import inputs_text, Stamp
from ..conventions import DEFAULT_OCCUPIED_THRESHOLD
from ..errors import (BuildCancelled, GridTooLarge, InvalidGoal, InvalidGrid, InvalidParameter,
                      NotReady, NoValidPath, PlannerError, PlannerTimedOut, RequestDropped)
from ..grid import as_cells
from ..grid_values import (cost_layer, DEFAULT_UNKNOWN_COST, occupancy_to_free,
                           validate_cost_format, validate_unknown_cost)

__all__ = [
    'Composition', 'Event', 'GridInput', 'Goal', 'Outcome', 'PlanningService', 'Provenance',
    'Request', 'Served', 'ServiceConfig', 'ServiceStatus',
]

_GRID_MIN, _GRID_MAX = -1, 100
_MAX_GOALS_SHOWN = 4
# The reason of a kept goal's track whose latest inputs were not composed yet.
_STALE = 'not composed since the inputs changed'


# --------------------------------------------------------------------------- plain data

_ZERO = Stamp(0, 0)
#: Request keys remembered: a request resent after more requests than this is taken again.
KEYS_KEPT = 1024
#: Queries kept per served database, the most recent ones (see ``PlanningService._query``).
_ANSWERS_KEPT = 16


@dataclass(frozen=True, eq=False)
class GridInput:
    """
    A decoded grid as it arrived: where it lies, its cell values and its stamp.

    Attributes
    ----------
    geometry : GridGeometry
        Its placement (``width``, ``height``, ``resolution``, ``frame_id``,
        ``shape``, ``same_as()``, ``describe()``): a
        :class:`cellmap_planner.geometry.GridGeometry`.
    data : ndarray of int, shape (height, width)
        The values as in ``OccupancyGrid.data``: -1 (unknown) or 0..100.
    stamp : Stamp
        The stamp of the message.

    """

    geometry: object
    data: np.ndarray
    stamp: Stamp = _ZERO

    def same_content(self, other):
        """Return True when ``other`` holds the same cells: same geometry, same values."""
        return (other is not None and self.geometry.same_as(other.geometry)
                and np.array_equal(self.data, other.data))


@dataclass(frozen=True, eq=False)
class Goal:
    """
    A goal as it arrived, turned into goal cells against a map when there is one.

    ``resolve(geometry, free)`` returns the goal cells (a sequence of
    ``(row, col)``) in a map of that geometry whose free cells are ``free``,
    or raises :class:`InvalidGoal` and its subclasses; ``key`` tells two
    goals apart before any map arrived (equal keys, same goal).
    :meth:`cells` makes the goal of fixed cells; the node makes goals of
    world poses with its own ``resolve``.
    """

    resolve: object
    key: object
    source: str = 'goal'
    stamp: Stamp = _ZERO

    @classmethod
    def cells(cls, cells, source='goal', stamp=_ZERO):
        """Return a goal of fixed ``(row, col)``: each map checks them (inside, free)."""
        cells = tuple(sorted({(int(r), int(c)) for r, c in np.asarray(cells).reshape(-1, 2)}))
        if not cells:
            raise InvalidGoal(f'{source}: no cell given (empty goal set)')

        def resolve(geometry, free):
            flat = as_cells(list(cells), free, 'goal', source)
            return [(int(i // free.shape[1]), int(i % free.shape[1])) for i in flat]
        return cls(resolve, ('cells', cells), source, stamp)


class Request:
    """
    One start to answer.

    ``start`` is a cell ``(row, col)`` or a callable ``(geometry, free) ->
    (row, col)`` (the node's pose conversion; it raises the typed start
    errors).  ``timeout`` [s] bounds its wait for a database (None: the
    service's ``request_timeout``).  ``payload`` is the caller's (the node
    keeps its message stamp and the get_plan future there).  A request given
    a goal in :meth:`PlanningService.submit` is answered only from a
    database of that goal (and leaves the goal of the other requests alone).
    ``routes_only`` (get_plan: one route of the front) answers with a query
    without counts and coverage (None).  ``key`` (hashable, or None) names a
    request that may come again (a client resends one of which no answer
    came): of the requests of one key the service takes the first and
    ignores the others, among the last :data:`KEYS_KEPT` keys it took.
    """

    __slots__ = ('start', 'source', 'stamp', 'timeout', 'payload', 'track', 'deadline',
                 'outcome', 'routes_only', 'key')

    def __init__(self, start, source='path_request', stamp=_ZERO, timeout=None, payload=None,
                 routes_only=False, key=None):
        self.start = start
        self.source = source
        self.stamp = stamp
        self.timeout = timeout
        self.payload = payload
        self.routes_only = bool(routes_only)
        self.key = key
        self.track = None       # the goal of its own (submit), else the service's goal
        self.deadline = None
        self.outcome = None     # the Outcome, once delivered

    def start_cell(self, geometry, free):
        """Return the start cell in a map of ``geometry`` and ``free`` cells."""
        if callable(self.start):
            return self.start(geometry, free)
        return self.start


@dataclass(frozen=True)
class Provenance:
    """
    What a database (and every answer from it) was computed from.

    ``map_stamp`` and ``goal`` are the stamps of those messages, ``costs`` the
    ``(layer name, stamp)`` of each cost layer in objective order.  A
    re-delivery of identical content (a latched map again, a costmap
    republished unchanged) updates the stamp: the answer says it used that
    message.
    """

    map_stamp: Stamp = _ZERO
    costs: tuple = ()
    goal: Stamp = _ZERO


# --------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class ServiceConfig:
    """
    Settings of a :class:`PlanningService`.

    Attributes
    ----------
    cost_layers : tuple of str
        Names of the cost grid inputs, in objective order (the node: ``cost_map``
        and each of ``extra_cost_topics``).
    map_costs : bool
        The first cost layer is the map's own values (``cost_source: occupancy``);
        ``cost_layers`` are the ones after it.
    max_queued : int
        Requests that may wait for a database; when full, the oldest is dropped.
    max_ready : int
        Requests that may wait for an answer thread (a burst); when full, the oldest
        is dropped.
    request_timeout : float
        Seconds a request waits for a database of the current inputs by default.
    max_cells : int or None
        Grids with more cells are refused.
    occupied_threshold : int or float
        Map values at or above it are obstacles.
    allow_unknown : bool
        Paths may use unknown (-1) cells of the map and of the cost grids.
    unknown_cost : int
        Cost of an unknown cell of a cost grid, 0..100.
    cost_formats : mapping or sequence of pairs
        ``{layer name: format}`` for cost layers whose values are not
        ``'occupancy'`` (``'nav2_costmap'``: a Nav2 costmap); kept as a
        sorted tuple of pairs.  The layer named ``'map'`` is the map's own
        values (``map_costs``).
    goal_databases : int
        Databases of other goals than the service's (the goals of requests
        that bring their own, get_plan's) kept once their requests are
        answered, the least recently used evicted first.
    goal_databases_bytes : int or None
        Bytes those databases may take together (None: no bound); the least
        recently used are evicted until they fit.  A database that requests
        still wait for is never evicted.
    alternatives : int
        0: a whole answer holds every Pareto-optimal route; K > 0: at most K
        routes that go different ways (``ParetoDatabase.alternatives``, with
        ``alternative_max_share`` and ``alternative_corridor`` [m], rounded
        to cells of the served map), its coverage still the whole Pareto set.
    alternative_max_share, alternative_corridor : float
        See ``alternatives``.

    What the values mean is :mod:`cellmap_planner.grid_values`:
    ``occupancy_to_free`` turns a map into free cells, ``cost_layer`` a
    cost grid into costs and blocked cells.

    """

    cost_layers: tuple = ('cost_map',)
    map_costs: bool = False
    max_queued: int = 16
    max_ready: int = 50
    request_timeout: float = 30.0
    max_cells: int = None
    occupied_threshold: float = DEFAULT_OCCUPIED_THRESHOLD
    allow_unknown: bool = False
    unknown_cost: int = DEFAULT_UNKNOWN_COST
    cost_formats: tuple = ()
    goal_databases: int = 2
    goal_databases_bytes: int = None
    alternatives: int = 0
    alternative_max_share: float = 0.5
    alternative_corridor: float = 0.3

    def __post_init__(self):
        names = tuple(self.cost_layers)
        bad = [n for n in names if not n or ' ' in n or n in ('map', 'goal')]
        if len(set(names)) != len(names) or bad:
            raise InvalidParameter(f'cost_layers: expected distinct names (no spaces, not '
                                   f"'map' or 'goal'), got {names!r}")
        if not names and not self.map_costs:
            raise InvalidParameter('cost_layers: at least one cost layer is needed')
        object.__setattr__(self, 'cost_layers', names)
        for name in ('max_queued', 'max_ready'):
            if int(getattr(self, name)) < 1:
                raise InvalidParameter(f'{name}: expected a positive integer, got '
                                       f'{getattr(self, name)!r}')
        if int(self.goal_databases) < 0:
            raise InvalidParameter(f'goal_databases: expected an integer >= 0, got '
                                   f'{self.goal_databases!r}')
        if self.goal_databases_bytes is not None and int(self.goal_databases_bytes) < 0:
            raise InvalidParameter(f'goal_databases_bytes: expected bytes >= 0 or None, got '
                                   f'{self.goal_databases_bytes!r}')
        if not (self.request_timeout >= 0.0):
            raise InvalidParameter(f'request_timeout: expected seconds >= 0, got '
                                   f'{self.request_timeout!r}')
        occupancy_to_free(np.zeros((1, 1), dtype=np.int8), self.occupied_threshold)
        validate_unknown_cost(self.unknown_cost)
        formats = dict(self.cost_formats)
        layers = names + (('map',) if self.map_costs else ())
        for name, value in formats.items():
            if name not in layers:
                raise InvalidParameter(f'cost_formats: {name!r} is not a cost layer of this '
                                       f'service ({", ".join(layers)})')
            validate_cost_format(value, f'cost_formats[{name!r}]')
        object.__setattr__(self, 'cost_formats', tuple(sorted(formats.items())))
        if self.alternatives:
            validate_alternatives(self.alternatives, self.alternative_max_share, 0)
        if not (float(self.alternative_corridor) >= 0.0):
            raise InvalidParameter(f'alternative_corridor: expected metres >= 0, got '
                                   f'{self.alternative_corridor!r}')

    @property
    def num_costs(self):
        """Return the number of cost layers (objectives after the length)."""
        return len(self.cost_layers) + int(self.map_costs)

    def free_cells(self, data):
        """Return the cells of map values ``data`` a path may use (bool, its shape)."""
        return occupancy_to_free(data, self.occupied_threshold, self.allow_unknown)

    def layer_costs(self, name, data):
        """Return ``(costs, blocked)`` of the values ``data`` of cost layer ``name``."""
        return cost_layer(data, dict(self.cost_formats).get(name, 'occupancy'),
                          self.allow_unknown, self.unknown_cost)


# --------------------------------------------------------------------------- internal state

@dataclass(eq=False)
class _Slot:
    """The latest valid grid of one input, its version and what it means."""

    grid: GridInput
    version: int
    free: np.ndarray = None         # map: its free cells
    costs: np.ndarray = None        # cost layer (or a map with map_costs): int64 (H, W)
    blocked: np.ndarray = None      # cells the layer makes obstacles


@dataclass(eq=False)
class _GoalSlot:
    goal: Goal
    version: int


@dataclass(eq=False)
class _Track:
    """
    One goal and what the service holds for it.

    The track of the service's goal (``set_goal``) answers the requests
    without a goal of their own; the track of a request's goal (get_plan's)
    answers those of that goal.  ``latest`` is the composition of the latest
    inputs with this goal (None: ``reason`` says what is missing),
    ``served`` the database that answers it, ``pending`` the job waiting to
    be built, ``failed`` ``(composition key, error)`` of its last failed
    build, ``invalid`` the error of a request goal that does not resolve in
    the current inputs, ``warned`` the input versions the service goal was
    last reported invalid in.
    """

    goal: _GoalSlot
    latest: object = None
    reason: str = 'waiting for a map'
    served: object = None
    pending: object = None
    failed: tuple = None
    invalid: BaseException = None
    warned: tuple = None

    @property
    def key(self):
        """Return the key of its goal (:attr:`Goal.key`)."""
        return self.goal.goal.key


@dataclass(frozen=True, eq=False)
class Composition:
    """
    One consistent input set, turned into the core's arrays.

    ``key`` is ``(map version, (cost layer versions...), goal version)``:
    equal keys are the same inputs.  ``world`` is ``(map version, goal
    version)``: what a database must have to answer a request now.
    """

    free: np.ndarray
    costs: np.ndarray
    goals: tuple
    geometry: object
    key: tuple
    #: ``{input name: _Slot}`` of the map and each cost layer, and the goal's ``_GoalSlot``.
    slots: dict = field(default=None, repr=False)
    goal: object = field(default=None, repr=False)

    @property
    def world(self):
        """Return ``(map version, goal version)``."""
        return (self.key[0], self.key[2])


class Job:
    """A composition handed to a builder; ``cancelled()`` turns True once it is superseded."""

    def __init__(self, service, composition, generation, track=None):
        self._service = service
        self.composition = composition
        self.generation = generation
        self.track = track          # the goal it is built for
        self.place = 0              # its place in the queue of jobs (take_job)
        self.labels = 0             # progress: labels settled so far
        self._cancel = False

    def cancelled(self):
        """Return True when the build should stop (superseded, or the service stopped)."""
        return self._cancel or self._service._stopped

    def progress(self, labels):
        """Record the labels settled so far (the core's ``progress`` callback)."""
        self.labels = int(labels)


@dataclass(frozen=True, eq=False)
class Served:
    """A complete database, the composition it was built from and its generation."""

    db: object
    composition: Composition
    generation: int
    source: str = 'build'       # build, repair or cache
    seconds: float = 0.0        # wall-clock time the builder took
    # Its latest queries by start and kind (read-only results, shared by the requests
    # that ask the same of this database: PlanningService._query).
    answers: collections.OrderedDict = field(default_factory=collections.OrderedDict,
                                             repr=False)

    @property
    def geometry(self):
        """Return the geometry of the map it was built on."""
        return self.composition.geometry


@dataclass(frozen=True, eq=False)
class Outcome:
    """
    What became of a request: an answer or an error.

    ``served`` is the database it was computed from (None when none was
    involved: dropped, timed out, a bad goal); ``result`` the
    :class:`~cellmap_planner.database.ParetoQuery`; ``payload`` what the
    caller's ``render`` made of it (messages, for the node); ``error`` a
    :class:`PlannerError` (or another exception, then ``trace`` tells where).
    """

    request: Request
    served: Served = None
    result: object = None
    payload: object = None
    error: BaseException = None
    trace: str = None

    @property
    def ok(self):
        """Return True for an answer (no error)."""
        return self.error is None


@dataclass(frozen=True)
class Event:
    """
    Something the owner should report: ``level`` is ``info``, ``warn`` or ``error``.

    ``where`` names the input or activity (``map``, a cost layer, ``goal``,
    ``build``, ``cache``...), ``error`` the exception behind a warning or an
    error (None for news), ``values`` extra diagnostics.
    """

    where: str
    message: str
    level: str = 'info'
    error: BaseException = None
    #: Extra facts: ``repeat`` (a ``ready`` event) is True for a database of the same map
    #: and goal as the one it replaces (a new cost grid).
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ServiceStatus:
    """A snapshot of the service for diagnostics (see :meth:`PlanningService.status`)."""

    state: str                  # empty, building, ready, failed, stopped
    reason: str                 # why not ready ('' when ready)
    generation: int             # of the newest composition
    map_text: str               # the latest map, described ('none')
    goal: tuple                 # goal cells of the newest composition (() before one)
    served: Served              # the database that answers now, or None
    answers_from: str           # inputs_text of ``served``'s provenance ('' without)
    inputs: str                 # inputs_text of the latest inputs ('' before a composition)
    building: int               # generation being built, or -1
    pending: int                # generation waiting to be built, or -1
    labels: int                 # progress of the running build
    queued: int                 # requests waiting for a database
    ready: int                  # requests waiting for an answer thread
    counters: dict              # answered, failed_requests, builds, ...
    goal_databases: int = 0     # databases of request goals held
    goal_databases_bytes: int = 0  # their size (ParetoDatabase.nbytes)


def _goal_text(cells):
    shown = ', '.join(f'({r}, {c})' for r, c in cells[:_MAX_GOALS_SHOWN])
    more = f' and {len(cells) - _MAX_GOALS_SHOWN} more' if len(cells) > _MAX_GOALS_SHOWN else ''
    return f'[{shown}{more}]' if cells else 'none'


def _check_grid(grid, name, max_cells):
    """Return ``grid`` with read-only int8 data, or raise InvalidGrid (nothing changes)."""
    g = grid.geometry
    try:
        width, height, res = int(g.width), int(g.height), float(g.resolution)
        origin = (float(g.origin_x), float(g.origin_y), float(g.origin_yaw))
    except (AttributeError, TypeError, ValueError) as exc:
        raise InvalidGrid(f'{name}: not a grid geometry ({exc})') from None
    if width < 1 or height < 1:
        raise InvalidGrid(f'{name}: the grid is empty ({width} x {height} cells)')
    if max_cells is not None and width * height > max_cells:
        raise GridTooLarge(f'{name}: {width} x {height} = {width * height} cells exceed the '
                           f'max_cells limit of {max_cells}')
    if not (math.isfinite(res) and res > 0.0):
        raise InvalidGrid(f'{name}: resolution must be a positive number [m], got {res}')
    if not all(math.isfinite(v) for v in origin):
        raise InvalidGrid(f'{name}: origin {origin} is not finite')
    data = np.asarray(grid.data)
    if data.shape != (height, width):
        raise InvalidGrid(f'{name}: data of shape {data.shape} for a grid of {height} x '
                          f'{width} cells (H, W)')
    if data.dtype.kind not in 'iu':
        raise InvalidGrid(f'{name}: expected integer cell values, got dtype {data.dtype}')
    # Two reductions first (a costmap every second): the cells only for the message.
    if data.min() < _GRID_MIN or data.max() > _GRID_MAX:
        bad = (data < _GRID_MIN) | (data > _GRID_MAX)
        row, col = (int(v) for v in np.argwhere(bad)[0])
        raise InvalidGrid(f'{name}: cell values must be -1 (unknown) or 0..100; cell '
                          f'({row}, {col}) holds {int(data[row, col])}')
    if data.dtype != np.int8 or data.flags.writeable:
        data = np.array(data, dtype=np.int8)
        data.setflags(write=False)
    stamp = grid.stamp if isinstance(grid.stamp, Stamp) else Stamp(*grid.stamp)
    return GridInput(g, data, stamp)


def _readonly(array, dtype):
    """Return ``array`` read-only in ``dtype``: itself when it owns its data in it, else a copy."""
    # The converted grids of a costmap are new arrays: copying them again cost 2 % of the
    # node's CPU on a 1000 x 1000 costmap republished every second.
    out = array if isinstance(array, np.ndarray) and array.dtype == dtype \
        and array.flags.owndata else np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------- the service

class PlanningService:
    """
    The planning service: inputs in, builds out to a worker, answers to requests.

    Parameters
    ----------
    config : ServiceConfig
        The inputs it takes, what their values mean and its bounds.
    deliver : callable(Outcome), optional
        Called once per request with its outcome, with the service's lock held
        (publish there: no newer map can be taken in between).
    notify : callable(Event), optional
        Called for what the owner should log and report (lock held).
    clock : callable() -> float, optional
        Seconds, for request timeouts (``time.monotonic``; tests pass a fake one).

    Every method is thread-safe.  Input methods raise :class:`PlannerError`
    for a refused message (and nothing changes).

    Databases per goal: the service's goal (:meth:`set_goal`, the node's
    ``goal_pose``) answers the requests without a goal of their own; a
    request that brings its goal (:meth:`submit` with ``goal``, the node's
    ``get_plan``) is answered from a database of that goal, built for it or
    kept from before, and changes nothing for the others.  Each goal is a
    *track* (:class:`_Track`).  The databases of request goals are kept
    after their requests are answered, at most ``config.goal_databases``
    of them and ``config.goal_databases_bytes`` together, the least
    recently used evicted first; a new map drops them all (they belong to
    the old one).  A kept database of the current map answers its goal's
    next request at once, also when newer cost grids came meanwhile, and
    that request queues a build of the latest inputs (as the service's goal
    is answered from the newest complete database while a newer cost grid
    is built).  When the service's goal changes, the old goal's database
    joins the kept ones, and a goal that was kept becomes the service's
    with its database.  One build runs at a time, in the order their goals
    asked for them.

    """

    def __init__(self, config, deliver=None, notify=None, clock=time.monotonic):
        self.config = config
        self._deliver_cb = deliver or (lambda outcome: None)
        self._notify_cb = notify or (lambda event: None)
        self._clock = clock
        self._cond = threading.Condition(threading.RLock())
        self._versions = itertools.count(1)
        self._map = None
        self._layers = dict.fromkeys(config.cost_layers)
        self._topic = None          # the _Track of the service's goal (None before one)
        self._others = collections.OrderedDict()   # goal key -> _Track, least recent first
        self._generation = 0
        self._places = itertools.count()    # order of the jobs' first queueing
        self._building = None
        self._stack = None          # ((map, layer versions), free, costs) of the latest inputs
        self._waiting = collections.deque()
        self._ready = collections.deque()
        self._counters = collections.Counter()
        self._keys = collections.OrderedDict()     # the keys of the requests taken, newest last
        self._answers_lock = threading.Lock()   # the kept answers of served databases
        self._stopped = False

    # -- inputs ----------------------------------------------------------------------

    def set_map(self, grid):
        """
        Take a map (:class:`GridInput`); return True when it changed the inputs.

        Raises InvalidGrid for a malformed grid.
        """
        grid = _check_grid(grid, 'map', self.config.max_cells)
        with self._cond:
            if self._relabel(self._map, grid):
                return False
            reuse = self._known_slot('map', grid, self._map)
        if reuse is not None:
            slot = replace(reuse, grid=grid)
        else:
            free = _readonly(self.config.free_cells(grid.data), bool)
            costs = blocked = None
            if self.config.map_costs:
                costs, blocked = self.config.layer_costs('map', grid.data)
                costs, blocked = _readonly(costs, np.int64), _readonly(blocked, bool)
            slot = _Slot(grid, next(self._versions), free, costs, blocked)
        with self._cond:
            self._map = slot
            self._notify(Event('map', f'map received: {grid.geometry.describe()}'))
            stale = [n for n, s in self._layers.items()
                     if s is not None and not s.grid.geometry.same_as(grid.geometry)]
            if stale:
                self._notify(Event('map', f'{", ".join(stale)}: kept, geometry differs from '
                                   f'the new map ({grid.geometry.describe()}); waiting for '
                                   'matching grids', 'info'))
            self._refresh()
            return True

    def set_cost(self, name, grid):
        """
        Take the cost grid of layer ``name``; return True when it changed the inputs.

        A valid grid of another geometry than the map is kept (and reported, a
        warning): it is used once a map of its geometry arrives.
        """
        if name not in self._layers:
            raise InvalidParameter(f'{name}: not a cost layer of this service '
                                   f'({", ".join(self._layers) or "none"})')
        grid = _check_grid(grid, name, self.config.max_cells)
        with self._cond:
            if self._relabel(self._layers[name], grid):
                self._warn_mismatch(name, grid)     # each time it comes, as it does not fit
                return False
            reuse = self._known_slot(name, grid, self._layers[name])
        if reuse is not None:
            slot = replace(reuse, grid=grid)
        else:
            costs, blocked = self.config.layer_costs(name, grid.data)
            slot = _Slot(grid, next(self._versions), None, _readonly(costs, np.int64),
                         _readonly(blocked, bool))
        with self._cond:
            self._layers[name] = slot
            self._warn_mismatch(name, grid)
            self._refresh()
            return True

    def _warn_mismatch(self, name, grid):
        m = self._map
        if m is not None and not grid.geometry.same_as(m.grid.geometry):
            self._notify(Event(name, f'{name}: InvalidGrid: geometry '
                               f'{grid.geometry.describe()} differs from the map '
                               f'({m.grid.geometry.describe()}); kept until a map of that '
                               'geometry arrives', 'warn',
                               InvalidGrid('geometry differs from the map')))

    def set_goal(self, goal):
        """
        Take the service's goal (:class:`Goal`); return its version (the current one if unchanged).

        With a map, the goal must resolve in it (InvalidGoal and subclasses
        otherwise: refused, nothing changes); before any map it is kept as it
        is.  The same goal cells again change nothing.  A goal whose database
        is kept (a request goal) becomes the service's with it.
        """
        with self._cond:
            cells = None
            if self._map is not None:
                cells = self._resolve(goal)
                if not cells:
                    raise InvalidGoal(f'{goal.source}: no goal cell')
            cur = self._topic
            if cur is not None and (cur.key == goal.key if cells is None
                                    else self._cells(cur) == cells):
                cur.goal = _GoalSlot(replace(cur.goal.goal, stamp=goal.stamp), cur.goal.version)
                return cur.goal.version
            track = self._kept_track(goal, cells)
            if track is not None:
                del self._others[track.key]
                track.goal = _GoalSlot(replace(track.goal.goal, stamp=goal.stamp),
                                       track.goal.version)
            else:
                track = _Track(_GoalSlot(goal, next(self._versions)))
            self._topic = track
            if cur is not None:
                self._others[cur.key] = cur     # kept while it holds a database or requests
            self._refresh()
            return track.goal.version

    def _resolve(self, goal):
        """Return the goal cells of ``goal`` in the current map (raises InvalidGoal...)."""
        geometry, free = self._map.grid.geometry, self._goal_free()
        return tuple(sorted({tuple(int(v) for v in c) for c in goal.resolve(geometry, free)}))

    def _cells(self, track):
        """Return the goal cells of ``track`` in the current map, or None if it has none."""
        if self._map is None:
            return None
        try:
            return self._resolve(track.goal.goal)
        except PlannerError:
            return None

    def _kept_track(self, goal, cells):
        """Return the track of request goals with ``goal``'s key or cells, or None."""
        for track in self._others.values():
            if track.key == goal.key or (cells is not None and self._cells(track) == cells):
                return track
        return None

    def _tracks(self):
        """Return every track: the service goal's first, then the kept ones."""
        return ([self._topic] if self._topic is not None else []) + list(self._others.values())

    def _relabel(self, slot, grid):
        """Note a re-delivery of the content ``slot`` holds (new stamp); return True if so."""
        if slot is None or not slot.grid.same_content(grid):
            return False
        slot.grid = grid
        return True

    def _known_slot(self, name, grid, compared=None):
        """
        Return the slot of a composition in use that holds ``grid``'s content, or None.

        ``compared``: a slot already found to differ (the current one), not compared again.
        """
        for comp in self._compositions():
            slot = comp.slots.get(name)
            if slot is not None and slot is not compared and slot.grid.same_content(grid):
                return slot
        return None

    def _compositions(self):
        out = []
        for track in self._tracks():
            for holder in (track.served, track.pending):
                if holder is not None:
                    out.append(holder.composition)
        if self._building is not None:
            out.append(self._building.composition)
        return out

    def _goal_free(self):
        """Return the free cells goals are checked against: the map and matching layers."""
        m = self._map
        free = m.free.copy()
        if m.blocked is not None:
            free &= ~m.blocked
        for slot in self._layers.values():
            if slot is not None and slot.grid.geometry.same_as(m.grid.geometry):
                free &= ~slot.blocked
        return free

    # -- composition -----------------------------------------------------------------

    def _compose(self, track):
        """Return the Composition of the latest inputs with ``track``'s goal, or why not (text)."""
        m = self._map
        track.invalid = None
        if m is None:
            return 'waiting for a map'
        geometry = m.grid.geometry
        layers = []
        if self.config.map_costs:
            layers.append(('map', m))
        for name, slot in self._layers.items():
            if slot is None:
                return f'waiting for a cost grid on {name}'
            if not slot.grid.geometry.same_as(geometry):
                return (f'waiting for grids of one geometry: {name} is '
                        f'{slot.grid.geometry.describe()}, the map {geometry.describe()}')
            layers.append((name, slot))
        free, costs = self._arrays(m, layers)
        goal = track.goal.goal
        try:
            goals = tuple(sorted({tuple(int(v) for v in c)
                                  for c in goal.resolve(geometry, free)}))
            if not goals:
                raise InvalidGoal(f'{goal.source}: no goal cell')
        except PlannerError as exc:
            text = f'{goal.source}: {type(exc).__name__}: {exc}'
            if track is not self._topic:
                track.invalid = exc     # its requests fail with it
                return f'goal not valid in these inputs: {text}'
            seen = (m.version, tuple(s.version for _, s in layers), track.goal.version)
            if track.warned != seen:    # once per input set, not at every re-delivery
                track.warned = seen
                self._notify(Event('goal', f'{text} (the goal is kept; waiting for a goal '
                                   'valid in these inputs)', 'warn', exc))
            return f'waiting for a goal: {text}'
        key = (m.version, tuple(s.version for _, s in layers), track.goal.version)
        return Composition(free, costs, goals, geometry, key,
                           dict([('map', m)] + [(n, s) for n, s in layers]), track.goal)

    def _arrays(self, m, layers):
        """Return the free cells and the cost stack of these inputs (shared by every goal)."""
        versions = (m.version, tuple(s.version for _, s in layers))
        if self._stack is None or self._stack[0] != versions:
            free = m.free.copy()
            for _, slot in layers:
                free &= ~slot.blocked
            free.setflags(write=False)
            # One layer (a costmap every second): a view of its read-only costs, no copy.
            costs = layers[0][1].costs[np.newaxis] if len(layers) == 1 else \
                np.stack([slot.costs for _, slot in layers])
            costs.setflags(write=False)
            self._stack = (versions, free, costs)
        return self._stack[1], self._stack[2]

    def _provenance(self, comp):
        """
        Return what ``comp`` was built from.

        The stamp of each input is that of the latest message of the same content
        (a re-delivery of a grid in use updates it), and so is the goal's.
        """
        now = {'map': self._map, **self._layers}

        def stamp(name, slot):
            cur = now.get(name)
            return (cur if cur is not None and cur.version == slot.version else slot).grid.stamp
        names = (['map'] if self.config.map_costs else []) + list(self._layers)
        goal = next((t.goal for t in self._tracks() if t.goal.version == comp.goal.version),
                    comp.goal)
        return Provenance(stamp('map', comp.slots['map']),
                          tuple((n, stamp(n, comp.slots[n])) for n in names), goal.goal.stamp)

    def _world(self, track):
        """Return ``(map version, goal version)``: what a database of ``track`` must have."""
        return (self._map.version if self._map is not None else None,
                track.goal.version if track is not None else None)

    def _live(self, track):
        return track is not None and (track is self._topic
                                      or self._others.get(track.key) is track)

    def _wanted(self, track):
        """Return True when ``track``'s latest inputs should be built."""
        return track is self._topic or any(
            r.track is track for q in (self._waiting, self._ready) for r in q)

    def _update(self, track):
        """Compose ``track``'s latest inputs (or say what is missing)."""
        comp = self._compose(track)
        if isinstance(comp, str):
            track.latest, track.reason = None, comp
        else:
            track.latest, track.reason = comp, ''

    def _refresh(self):
        """React to an input change: supersede, queue the newest builds, serve requests."""
        map_version = self._map.version if self._map is not None else None
        for track in self._tracks():
            if self._wanted(track):
                self._update(track)
            else:   # composed again when a request asks for it
                track.latest, track.reason = None, _STALE
            if track.pending is not None and \
                    track.pending.composition.world != self._world(track):
                track.pending = None
            if track.served is not None and track is not self._topic \
                    and track.served.composition.world[0] != map_version:
                # Of an older map: it answers nothing more.  (The service goal's stays
                # until the new map's replaces it: a map that comes back reuses it.)
                track.served = None
        self._evict()
        building = self._building
        if building is not None and not building._cancel and (
                not self._live(building.track) or not self._wanted(building.track)
                or building.composition.world != self._world(building.track)):
            # A map or goal change supersedes its build (no request waits for its goal).
            building._cancel = True
        for track in self._tracks():
            self._queue_latest(track)
        self._dispatch()
        self._cond.notify_all()

    def _queue_latest(self, track):
        """
        Make the pending job of ``track`` the one of its latest inputs, unless one has them.

        Only for the service's goal and goals requests wait for.  A pending job
        of other inputs of the same map and goal is dropped (a cost grid came
        back to the content of the database that answers, say).  A running
        build of other costs goes on (a cost-only update never cancels one, or
        a costmap that keeps changing would starve the builds);
        :meth:`finish_job` serves its database only if the served one does not
        have the latest inputs by then.
        """
        if track.latest is None or not self._wanted(track):
            return
        key = track.latest.key
        # A job of newer inputs keeps the place of the one it replaces in the queue.
        place = track.pending.place if track.pending is not None else None
        if track.pending is not None and track.pending.composition.key != key:
            track.pending = None
        building = self._building
        known = [h.composition.key for h in (track.served, track.pending) if h is not None]
        if building is not None and building.track is track and not building._cancel:
            known.append(building.composition.key)
        failed = track.failed is not None and track.failed[0] == key
        if key not in known and not failed:
            self._generation += 1
            track.pending = Job(self, track.latest, self._generation, track)
            track.pending.place = next(self._places) if place is None else place

    def _drop_unused(self):
        """
        Forget kept tracks that hold neither a database nor requests.

        Their pending job goes, and a build of theirs is cancelled (the old
        goal's build when the service's goal changes, say).
        """
        for key, track in list(self._others.items()):
            if track.served is None and not self._wanted(track):
                del self._others[key]
                track.pending = None
                if self._building is not None and self._building.track is track:
                    self._building._cancel = True

    def _evict(self):
        """Keep the databases of request goals within their bounds (least recent first)."""
        limit, budget = int(self.config.goal_databases), self.config.goal_databases_bytes
        while True:
            held = [t for t in self._others.values() if t.served is not None]
            size = sum(int(t.served.db.nbytes) for t in held)
            if len(held) <= limit and (budget is None or size <= budget):
                break
            spare = [t for t in held if not self._wanted(t)]
            if not spare:
                break
            spare[0].served = None
            self._counters['evicted_goal_databases'] += 1
        self._drop_unused()

    # -- requests --------------------------------------------------------------------

    def submit(self, request, goal=None):
        """
        Take a request; it is answered (or fails) through ``deliver``.

        With ``goal`` (a :class:`Goal`), the request is answered only from a
        database of that goal, and the service's goal stays as it is; a goal
        refused fails the request with the goal's error.  A request of a key
        taken before is ignored (no answer: the first one's answer is on its
        way), counted as ``repeated_requests``.
        """
        with self._cond:
            if request.key is not None:
                if request.key in self._keys:
                    self._counters['repeated_requests'] += 1
                    return
                self._keys[request.key] = None
                while len(self._keys) > KEYS_KEPT:
                    self._keys.popitem(last=False)
            if self._stopped:
                self._finish(Outcome(request, error=NotReady(
                    f'{request.source}: the planner is shutting down')))
                return
            if goal is not None:
                try:
                    request.track = self._goal_track(goal)
                except PlannerError as exc:
                    self._finish(Outcome(request, error=exc))
                    return
            timeout = self.config.request_timeout if request.timeout is None \
                else request.timeout
            request.deadline = self._clock() + timeout
            if len(self._waiting) >= self.config.max_queued:
                old = self._waiting.popleft()
                self._finish(Outcome(old, error=RequestDropped(
                    f'{old.source}: dropped from the full request queue (max_queued_requests '
                    f'{self.config.max_queued})')))
            self._waiting.append(request)
            track = request.track
            if track is not None:
                if track.latest is None and track.reason == _STALE:
                    self._update(track)
                self._queue_latest(track)
            self._dispatch()

    def _goal_track(self, goal):
        """Return the track of a request goal: the service goal's if the same, else kept or new."""
        cells = None
        if self._map is not None:
            cells = self._resolve(goal)
            if not cells:
                raise InvalidGoal(f'{goal.source}: no goal cell')
        topic = self._topic
        if topic is not None and (topic.key == goal.key if cells is None
                                  else self._cells(topic) == cells):
            return topic
        track = self._kept_track(goal, cells)
        if track is None:
            track = _Track(_GoalSlot(goal, next(self._versions)), reason=_STALE)
            self._others[goal.key] = track
        self._others.move_to_end(track.key)
        return track

    def withdraw(self, request, error):
        """Fail ``request`` with ``error`` if it still waits (get_plan's own timeout)."""
        with self._cond:
            for queue in (self._waiting, self._ready):
                if request in queue:
                    queue.remove(request)
                    self._finish(Outcome(request, error=error))
                    self._evict()
                    return True
            return False

    def _track_of(self, request):
        return request.track if request.track is not None else self._topic

    def _answers(self, track, served=None):
        """Return True when ``served`` (default: ``track``'s) may answer ``track`` now."""
        served = track.served if served is None and track is not None else served
        if served is None or self._stopped or not self._live(track):
            return False
        return served.composition.world == self._world(track)

    def _hopeless(self, track):
        """Return why ``track``'s requests cannot be answered, or None while they may."""
        if track.invalid is not None:
            return track.invalid
        if self._answers(track):
            return None
        world = self._world(track)
        building = self._building
        if any(h is not None and h.composition.world == world and not h._cancel
               and h.track is track for h in (building, track.pending)):
            return None
        if track.failed is not None and track.latest is not None \
                and track.failed[0] == track.latest.key:
            err = track.failed[1]
            return NotReady(f'no database (the build of the current inputs failed: '
                            f'{type(err).__name__}: {err})')
        return None

    def _dispatch(self):
        """Move answerable requests to the answer threads, fail hopeless ones."""
        if not self._waiting:
            return
        keep = collections.deque()
        while self._waiting:
            req = self._waiting.popleft()
            track = self._track_of(req)
            hopeless = self._hopeless(track) if track is not None else None
            if track is not None and self._answers(track):
                self._to_ready(req)
            elif hopeless is not None:
                if isinstance(hopeless, NotReady):
                    hopeless = NotReady(f'{req.source}: {hopeless}')
                self._finish(Outcome(req, error=hopeless))
            else:
                keep.append(req)
        self._waiting = keep
        self._evict()
        self._cond.notify_all()

    def _to_ready(self, req):
        if len(self._ready) >= self.config.max_ready:
            old = self._ready.popleft()
            self._finish(Outcome(old, error=RequestDropped(
                f'{old.source}: dropped, {self.config.max_ready} newer requests wait to be '
                'answered')))
        self._ready.append(req)

    def expire(self):
        """Fail the waiting requests whose timeout passed; return how many."""
        with self._cond:
            now = self._clock()
            late = [r for r in self._waiting if r.deadline is not None and r.deadline <= now]
            for req in late:
                self._waiting.remove(req)
                track = self._track_of(req)
                building = track is not None and (
                    track.pending is not None
                    or (self._building is not None and self._building.track is track))
                if track is None:
                    why = 'waiting for a map' if self._map is None else 'waiting for a goal'
                else:
                    why = track.reason or ('building' if building else 'no database')
                self._finish(Outcome(req, error=PlannerTimedOut(
                    f'{req.source}: no database of the current map and goal within '
                    f'{req.timeout if req.timeout is not None else self.config.request_timeout:g}'
                    f' s ({why})')))
            if late:
                self._evict()
            return len(late)

    def serve_next(self, render=None, timeout=0.0):
        """
        Answer one request that a database can answer now; return False if none came.

        Waits up to ``timeout`` seconds for one (and fails expired requests
        meanwhile).  The query (and ``render(request, served, result)``, the
        owner's conversion of the answer) runs without the lock; the outcome
        is delivered only if the database still answers the current map and
        the request's goal, else the request waits for the next database.
        """
        end = self._clock() + timeout if timeout else None
        with self._cond:
            while True:
                self.expire()
                if self._ready or self._stopped:
                    break
                left = None if end is None else end - self._clock()
                if left is None or left <= 0.0:
                    return False
                self._cond.wait(min(left, 0.1))
            if self._stopped or not self._ready:
                return False
            req = self._ready.popleft()
            track = self._track_of(req)
            if not self._answers(track):
                self._requeue(req)
                self._dispatch()
                return True
            served = track.served
        outcome = self._compute(req, served, render)
        with self._cond:
            if self._answers(track, served):
                self._finish(outcome)
                self._evict()
            elif not self._stopped:
                self._requeue(req)      # the inputs changed meanwhile: the next database
                self._dispatch()
        return True

    def _requeue(self, req):
        """Put a request taken for an answer back first in the queue (still bounded)."""
        self._waiting.appendleft(req)
        while len(self._waiting) > self.config.max_queued:
            old = self._waiting.popleft()
            self._finish(Outcome(old, error=RequestDropped(
                f'{old.source}: dropped from the full request queue (max_queued_requests '
                f'{self.config.max_queued})')))

    def _compute(self, req, served, render):
        comp = served.composition
        try:
            start = req.start_cell(comp.geometry, comp.free)
            result = self._query(served, start, not req.routes_only)
            if len(result.front) == 0:
                cell = tuple(int(v) for v in result.start[0]) if len(result.start) == 1 \
                    else [tuple(int(v) for v in c) for c in result.start]
                raise NoValidPath(f'{req.source}: no path from cell {cell} to the goal '
                                  f'{_goal_text(comp.goals)}')
            payload = render(req, served, result) if render is not None else None
            return Outcome(req, served, result, payload)
        except PlannerError as exc:
            return Outcome(req, served, error=exc)
        except Exception as exc:  # a bug must not lose the request: it fails, with the trace
            return Outcome(req, served, error=exc, trace=traceback.format_exc())

    def _query(self, served, start, full):
        """
        Return the answer of ``served``'s database for ``start`` (whole, or routes only).

        A database never changes and its answers are read-only, so a start asked
        again of the same database (a robot standing still, RViz, several
        clients) gets the result computed before: the last ``_ANSWERS_KEPT``
        are kept with the served database, and go with it.
        """
        key = (np.asarray(start, dtype=np.int64).tobytes(), full)
        kept = served.answers
        with self._answers_lock:
            result = kept.get(key)
            if result is not None:
                kept.move_to_end(key)
                self._counters['answers_reused'] += 1
                return result
        if full and self.config.alternatives:
            cells = int(math.floor(self.config.alternative_corridor
                                   / served.composition.geometry.resolution + 0.5))
            result = served.db.alternatives(start, self.config.alternatives,
                                            self.config.alternative_max_share, cells,
                                            counts=served.db.exact, coverage=True)
        else:
            result = served.db.query(start, counts=full, coverage=full)
        with self._answers_lock:
            kept[key] = result
            while len(kept) > _ANSWERS_KEPT:
                kept.popitem(last=False)
        return result

    def _finish(self, outcome):
        req = outcome.request
        req.outcome = outcome
        self._counters['answered' if outcome.ok else 'failed_requests'] += 1
        self._deliver_cb(outcome)

    # -- builds ----------------------------------------------------------------------

    def take_job(self, timeout=None):
        """
        Return the next :class:`Job` to build (it is then building), or None.

        The job queued first goes first, whatever its goal (a job of newer
        inputs keeps the place of the one it replaces): a service goal whose
        cost grid changes every second queues a new job each time, and would
        otherwise starve the goals of requests.
        Waits up to ``timeout`` seconds (None: until one comes or the service
        stops).
        """
        end = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._stopped:
                waiting = [t for t in self._tracks() if t.pending is not None]
                if waiting:
                    track = min(waiting, key=lambda t: t.pending.place)
                    break
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0.0:
                    return None
                self._cond.wait(left)
            if self._stopped:
                return None
            job, track.pending = track.pending, None
            self._building = job
            return job

    def finish_job(self, job, db=None, error=None, source='build', seconds=0.0):
        """
        Take the outcome of a job: its database, or the error that stopped it.

        A database of the current map and its goal becomes the one that
        answers that goal (also when a newer cost grid waits to be built); one
        of older inputs is dropped.  ``BuildCancelled`` is a supersede, not a
        failure.
        """
        with self._cond:
            if self._building is job:
                self._building = None
            track = job.track
            current = self._live(track) and job.composition.world == self._world(track)
            if isinstance(error, BuildCancelled):
                self._counters['cancelled_builds'] += 1
            elif error is not None:
                self._counters['failed_builds'] += 1
                # Kept (and reported): not the frames of the build, nor their arrays.
                error.__traceback__ = None
                if current:
                    track.failed = (job.composition.key, error)
                keeps = current and self._answers(track)
                extra = ' (keeping the previous database)' if keeps else ''
                self._notify(Event('build', f'build: {type(error).__name__}: {error}{extra}',
                                   'error', error))
            elif current and not self._stopped and not self._has_latest(track):
                # A database of the same map and goal as the one it replaces: a new cost grid.
                repeat = track.served is not None and \
                    track.served.composition.world == job.composition.world
                track.served = Served(db, job.composition, job.generation, source, seconds)
                self._counters[{'build': 'builds', 'repair': 'repairs'}.get(
                    source, 'cache_hits')] += 1
                if track.failed is not None and track.failed[0] == job.composition.key:
                    track.failed = None
                if source == 'cache':
                    how = (f'loaded from the cache in {seconds:.3f} s (built in '
                           f'{db.build_seconds:.2f} s)')
                elif source == 'repair':
                    r = db.repair
                    how = (f'repaired in {db.build_seconds:.2f} s ({r.changed_cells} cells '
                           f'changed: {r.labels_settled} labels settled, +{r.labels_added} '
                           f'-{r.labels_removed})')
                else:
                    how = f'built in {db.build_seconds:.2f} s'
                whose = '' if track is self._topic else ' (a request goal)'
                self._notify(Event('ready', f'database ready: {db.num_labels} labels {how}, '
                                   f'goal {_goal_text(job.composition.goals)}{whose}, '
                                   f'generation {job.generation}', values={'repeat': repeat}))
            else:
                self._counters['superseded_builds'] += 1
            self._evict()
            for t in self._tracks():
                self._queue_latest(t)
            self._dispatch()
            self._cond.notify_all()

    def repair_base(self, job):
        """
        Return the database ``job`` may be repaired from, or None.

        The database serving the job's goal (the one answering, or the last
        one of an older map) when it was built on the same map geometry: the
        core then repairs it or, when the change is too large, builds from
        scratch by itself.  A database never changes, so the builder reads
        it while the answer threads query it.
        """
        with self._cond:
            served = job.track.served if job.track is not None else None
            if served is None or served.composition.key == job.composition.key \
                    or served.composition.geometry != job.composition.geometry:
                return None
            return served.db

    def _has_latest(self, track):
        """Return True when ``track``'s database was built from its latest inputs."""
        return (track.served is not None and track.latest is not None
                and track.served.composition.key == track.latest.key)

    def newest_for(self, job):
        """Return True when ``job``'s database answers now and no newer build waits for it."""
        with self._cond:
            track = job.track
            s = track.served if track is not None else None
            return (s is not None and s.generation == job.generation and self._answers(track)
                    and track.pending is None)

    # -- reporting -------------------------------------------------------------------

    def report(self, event):
        """Pass an event of the owner's helpers (builder, cache) to ``notify``."""
        with self._cond:
            self._notify(event)

    def _notify(self, event):
        if event.level != 'info':
            self._counters['errors'] += 1
        self._notify_cb(event)

    def provenance(self, served):
        """Return what ``served`` was computed from (:class:`Provenance`)."""
        with self._cond:
            return self._provenance(served.composition)

    def status(self):
        """Return a :class:`ServiceStatus` snapshot (of the service's goal)."""
        with self._cond:
            topic = self._topic
            served = topic.served if self._answers(topic) else None
            world = self._world(topic)
            building = self._building if self._building is not None \
                and not self._building._cancel else None
            pending = topic.pending if topic is not None else None
            current = [h for h in (building, pending)
                       if h is not None and h.track is topic and h.composition.world == world]
            latest = topic.latest if topic is not None else None
            failed = topic.failed if topic is not None else None
            if self._stopped:
                state = 'stopped'
            elif served is not None:
                state = 'ready'
            elif current:
                state = 'building'
            elif failed is not None and latest is not None and failed[0] == latest.key:
                state = 'failed'
            else:
                state = 'empty'
            if state == 'failed':
                reason = f'build failed: {type(failed[1]).__name__}: {failed[1]}'
            elif state in ('ready', 'stopped'):
                reason = ''
            elif topic is None:
                reason = 'waiting for a map' if self._map is None else 'waiting for a goal'
            else:
                reason = topic.reason or 'building the database'
            kept = [t.served for t in self._others.values() if t.served is not None]
            return ServiceStatus(
                state=state, reason=reason, generation=self._generation,
                map_text=self._map.grid.geometry.describe() if self._map is not None
                else 'none',
                goal=latest.goals if latest is not None else (),
                served=served,
                answers_from=inputs_text(self._provenance(served.composition))
                if served is not None else '',
                inputs=inputs_text(self._provenance(latest)) if latest is not None else '',
                building=building.generation if building is not None else -1,
                pending=pending.generation if pending is not None else -1,
                labels=building.labels if building is not None else 0,
                queued=len(self._waiting), ready=len(self._ready),
                counters=dict(self._counters), goal_databases=len(kept),
                goal_databases_bytes=sum(int(k.db.nbytes) for k in kept))

    def describe_goal(self, cells):
        """Return goal cells as the text of log lines and diagnostics."""
        return _goal_text(tuple(cells))

    # -- life ------------------------------------------------------------------------

    @property
    def stopped(self):
        """Return True once :meth:`stop` was called."""
        return self._stopped

    def stop(self, error=None):
        """
        Stop: cancel builds, fail every waiting request (``error`` or NotReady); idempotent.

        Outcomes of the failed requests are delivered (with the lock held) for
        the owner to release its callers; nothing else happens afterwards.
        """
        with self._cond:
            if self._stopped:
                return
            self._stopped = True
            if self._building is not None:
                self._building._cancel = True
            for track in self._tracks():
                if track.pending is not None:
                    track.pending._cancel = True
                    track.pending = None
            pending = list(self._waiting) + list(self._ready)
            self._waiting.clear()
            self._ready.clear()
            for req in pending:
                self._finish(Outcome(req, error=error or NotReady(
                    f'{req.source}: the planner is shutting down')))
            self._cond.notify_all()
