"""
The parameters of the planner node: the table, their declaration and their validation.

:data:`PARAMETERS` lists every parameter with its default and its
descriptor; ``config/planner.yaml`` lists the same (a test checks it).
:func:`declare` declares them on a node (a float parameter takes an
integer too), :func:`read` checks a set of values and returns them as
:class:`PlannerParams`, :func:`unknown_parameters` names what a node was
given but does not declare (a misspelt key).  Bad values raise
:class:`~cellmap_planner.errors.InvalidParameter` naming the parameter.
"""

from dataclasses import dataclass
import difflib
import math

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from .convert import DEFAULT_MAX_CELLS
from ..database import available_cores
from ..engine import METHODS
from ..engine.approx import validate_epsilon
from ..errors import InvalidParameter
from ..grid_values import COST_FORMATS, occupancy_to_free, validate_unknown_cost
from ..selection import SELECTIONS, validate_selection

__all__ = ['COST_SOURCES', 'DEMO_MAP', 'METHODS', 'PARAMETERS', 'PlannerParams', 'declare',
           'read', 'selection_from', 'selection_text', 'unknown_parameters']

#: ``map_yaml`` value that selects the built-in demo world.
DEMO_MAP = 'demo'
#: Where the terrain cost comes from.
COST_SOURCES = ('cost_map', 'occupancy')


def _descriptor(description, read_only=True, int_range=None, float_range=None,
                dynamic_typing=False):
    d = ParameterDescriptor(description=description, read_only=read_only,
                            dynamic_typing=dynamic_typing)
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float_range[0],
                                                     to_value=float_range[1], step=0.0)]
    return d


#: Every parameter: (name, default, descriptor).  List parameters are dynamically typed:
#: rclpy cannot give an empty list a type, and so that [1, 2] works as well as [1.0, 2.0].
PARAMETERS = (
    ('autostart', True, _descriptor(
        'Configure and activate the node at start-up (a lifecycle node; false: wait for '
        'configure/activate from a lifecycle manager or ChangeState).')),
    ('map_yaml', '', _descriptor(
        "Map at start-up: '' = none (wait for the map topic), 'demo' = the built-in demo "
        'world (map, cost grid and goal), else a map_server YAML file. A map received on '
        'the map topic always takes over.')),
    ('cost_file', '', _descriptor(
        'Cost grid file for a map_yaml file (map_server YAML or .npy, values 0..100, same '
        "geometry); '' = none. Ignored for the demo world.")),
    ('initial_goal', [], _descriptor(
        'Goal [x, y] in metres in the map frame for a map_yaml file; [] = none (the demo '
        'world brings its own goal).', dynamic_typing=True)),
    ('occupied_threshold', 65, _descriptor(
        'Map cells with a value >= this are obstacles.', int_range=(1, 100))),
    ('allow_unknown', False, _descriptor(
        'Let paths use unknown (-1) cells of the map and the cost grids.')),
    ('unknown_cost', 100, _descriptor(
        'Terrain cost of an unknown cell when allow_unknown is true.', int_range=(0, 100))),
    ('cost_source', 'cost_map', _descriptor(
        "Terrain cost: 'cost_map' = the cost_map topic (the node waits for it), 'occupancy' "
        "= the map's own values of its free cells.")),
    ('cost_format', 'occupancy', _descriptor(
        "Values of the cost_map topic: 'occupancy' = terrain cost 0..100 per cell (-1 "
        "unknown); 'nav2_costmap' = a Nav2 costmap published as OccupancyGrid (100 lethal and "
        '99 inscribed cells are obstacles, 0..98 the terrain cost, -1 unknown).')),
    ('extra_cost_topics', [], _descriptor(
        'More cost grid topics (OccupancyGrid, same geometry, 0..100), one more objective '
        'each; the node waits for all of them.', dynamic_typing=True)),
    ('goal_radius', 0.0, _descriptor(
        'A goal pose stands for its cell and every cell whose centre is within this many '
        'metres.', float_range=(0.0, 1e9))),
    ('answer_initialpose', False, _descriptor(
        "Also answer 'initialpose' (RViz's 2D Pose Estimate) as a request.")),
    ('selection', 'knee', _descriptor(
        "Route get_plan returns: 'shortest', 'cheapest', 'knee' or 'weights' (then "
        'selection_weights).', read_only=False)),
    ('selection_weights', [1.0, 1.0], _descriptor(
        'With selection = weights: one non-negative weight per objective (length, cost_1, '
        '...) on the objectives normalised to [0, 1] over the front.', read_only=False,
        dynamic_typing=True)),
    ('max_alternatives', 0, _descriptor(
        'Routes of a path_request answer: 0 = every Pareto-optimal route; K > 0 = at most K '
        'Pareto-optimal routes that go different ways (the shortest first, any two sharing '
        'at most alternative_max_share of their cells within alternative_corridor of the '
        'other).', int_range=(0, 100000))),
    ('alternative_max_share', 0.5, _descriptor(
        'With max_alternatives > 0: the largest share of two routes of an answer, 0..1 (the '
        'fraction of either route within alternative_corridor of the other).',
        float_range=(0.0, 1.0))),
    ('alternative_corridor', 0.3, _descriptor(
        'With max_alternatives > 0: distance [m] (square, Chebyshev; rounded to cells) within '
        'which a cell of one route counts as shared with another.', float_range=(0.0, 1e6))),
    ('straight', 10, _descriptor('Length of a straight move (one cell).',
                                 int_range=(1, 2 ** 20))),
    ('diagonal', 14, _descriptor('Length of a diagonal move.', int_range=(1, 2 ** 20))),
    ('method', 'label_setting', _descriptor(
        "Build method: 'label_setting' or 'iterative' (the paper's update).")),
    ('build_threads', 0, _descriptor(
        'Threads a build may use; 0 = every core but one (at least one), so that requests '
        'are answered while a new cost grid is built.', int_range=(0, 1024))),
    ('max_labels', 1_000_000_000, _descriptor(
        'A build that would store more labels stops with DatabaseTooLarge (a second guard '
        'beside max_database_mb, which is the one that matters by default).',
        int_range=(1, 2 ** 62))),
    ('max_database_mb', 1024.0, _descriptor(
        'Memory budget of a build [MiB]: its peak, working memory and database included.  A '
        'build that would pass it is refused with DatabaseTooLarge (early, from an estimate, '
        'when it would need far more), with its estimated size and the least epsilon whose '
        'build fits, and the node keeps its previous database.  The kept databases of '
        'get_plan goals together stay within it too.  0 = no budget (max_labels still '
        'applies).', float_range=(0.0, 1e9))),
    ('goal_databases', 2, _descriptor(
        'Databases of get_plan goals other than the goal_pose goal kept once their calls are '
        'answered (the least recently used is evicted first; together within '
        'max_database_mb; a new map drops them).  0 = none kept.', int_range=(0, 1000))),
    ('epsilon', 0.0, _descriptor(
        'Approximation of the database: 0 = exact (every Pareto-optimal route, exact path '
        'counts); > 0 = for every cell and every exact Pareto-optimal route a real route no '
        'worse than (1 + epsilon) times it in length and every cost, far fewer labels, no '
        'path counts (path_count NaN).  Try 0.05 when the exact database is too large or '
        'too slow; needs method label_setting.', float_range=(0.0, 10.0))),
    ('repair_updates', True, _descriptor(
        'Repair the served database after a cost or obstacle change on the same map geometry '
        'and goal instead of building it again: an identical database at the cost of what '
        'changed (a costmap tick with a moving box: a tenth of a build or less); it builds '
        'from scratch by itself when the change is too large, and always with '
        'extra_cost_topics (three or more objectives).  false = always build.')),
    ('max_cells', DEFAULT_MAX_CELLS, _descriptor(
        'Grids with more cells are refused before anything is allocated.',
        int_range=(1, 2 ** 62))),
    ('max_queued_requests', 16, _descriptor(
        'Requests waiting for a database of the current map and goal; when full, the oldest '
        'is dropped.', int_range=(1, 100000))),
    ('request_timeout', 30.0, _descriptor(
        'Seconds a path_request waits for a database of the current map and goal (before '
        'any map, during a build of a new map or goal) before it is answered empty.',
        float_range=(0.0, 1e6))),
    ('get_plan_timeout', 30.0, _descriptor(
        'Seconds get_plan waits for a database of its goal before it answers an empty path.',
        float_range=(0.0, 1e6))),
    ('diagnostics_period', 1.0, _descriptor(
        'Seconds between periodic diagnostics messages.', float_range=(0.01, 3600.0))),
    ('database_cache_dir', '', _descriptor(
        'Directory where finished databases are saved, one file per fingerprint of map, '
        'costs, goals and step lengths; a node started again with the same inputs loads the '
        "file instead of building. '' = no cache.")),
    ('database_cache_max_mb', 1024.0, _descriptor(
        'Bound on the size of the database cache files [MiB]; the least recently used '
        'files are removed to stay within it.', float_range=(0.0, 1e9))),
)


@dataclass(frozen=True)
class PlannerParams:
    """The node's parameters, checked (see :data:`PARAMETERS` for their meaning)."""

    autostart: bool
    map_yaml: str
    cost_file: str
    initial_goal: tuple         # (x, y) [m] or None
    occupied_threshold: int
    allow_unknown: bool
    unknown_cost: int
    cost_source: str
    cost_format: str
    extra_cost_topics: tuple
    goal_radius: float
    answer_initialpose: bool
    selection: object           # what select_route takes
    max_alternatives: int       # 0: every Pareto-optimal route
    alternative_max_share: float
    alternative_corridor: float  # [m]
    straight: int
    diagonal: int
    method: str
    build_threads: int          # resolved: >= 1
    max_labels: int
    max_database_bytes: object  # None: no budget
    goal_databases: int
    epsilon: float              # 0: exact
    repair_updates: bool
    max_cells: int
    max_queued_requests: int
    request_timeout: float
    get_plan_timeout: float
    diagnostics_period: float
    database_cache_dir: str
    database_cache_max_bytes: int

    @property
    def num_objectives(self):
        """Return the number of objectives: the length, the terrain cost, one per extra layer."""
        return 2 + len(self.extra_cost_topics)

    @property
    def cost_layers(self):
        """Return the cost grid topics the node waits for, in objective order."""
        first = ('cost_map',) if self.cost_source == 'cost_map' else ()
        return first + self.extra_cost_topics


def declare(node):
    """Declare every parameter of :data:`PARAMETERS` on ``node``; return ``{name: value}``."""
    return {name: _declare(node, name, default, descriptor)
            for name, default, descriptor in PARAMETERS}


def _declare(node, name, default, descriptor):
    """Declare one parameter; return its value."""
    if isinstance(default, float):
        return _declare_float(node, name, default, descriptor)
    if not isinstance(default, list):
        return node.declare_parameter(name, default, descriptor).value
    # rcl reads a YAML `[]` as "not set", which would leave the parameter uninitialized
    # (and make get_parameters fail for it): declare it writable first, look, then
    # declare it for good with the value found or, for `[]`, its default.
    probe = ParameterDescriptor(description=descriptor.description, dynamic_typing=True)
    value = node.declare_parameter(name, default, probe).value
    node.undeclare_parameter(name)
    value = default if value is None else value
    return node.declare_parameter(name, value, descriptor, ignore_override=True).value


def _declare_float(node, name, default, descriptor):
    """
    Declare a float parameter that also takes an integer (``max_database_mb: 512``).

    rclpy refuses an integer for a parameter declared with a float default:
    declare it of any type first, look, then declare it for good with the
    value as a float.  Anything but a number is refused naming the parameter.
    """
    probe = ParameterDescriptor(description=descriptor.description, dynamic_typing=True)
    value = node.declare_parameter(name, default, probe).value
    node.undeclare_parameter(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidParameter(f'{name}: expected a number, got {value!r} '
                               f'({type(value).__name__})')
    return node.declare_parameter(name, float(value), descriptor, ignore_override=True).value


def unknown_parameters(node):
    """
    Return the parameters given to ``node`` (files, ``-p``) that it does not declare.

    Each as ``name`` or ``name (did you mean x?)`` for a close declared name.
    Names of ROS itself (``qos_overrides.``...) are left out.
    """
    given = getattr(node, '_parameter_overrides', {})
    declared = [name for name, _, _ in PARAMETERS]
    out = []
    for name in sorted(given):
        if node.has_parameter(name) or name.startswith('qos_overrides.'):
            continue
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.75)
        out.append(f'{name} (did you mean {close[0]}?)' if close else name)
    return out


def _as_numbers(value, name):
    if value is None or isinstance(value, (str, bytes, bool)) or not hasattr(value, '__len__'):
        raise InvalidParameter(f'{name}: expected a list of numbers, got {value!r}')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InvalidParameter(f'{name}: expected a list of numbers, got {list(value)!r}')
        out.append(float(v))
    return out


def selection_from(name, weights, num_objectives):
    """Return the selection ``select_route`` takes from the two parameters."""
    if name == 'weights':
        return validate_selection(_as_numbers(weights, 'selection_weights'), num_objectives)
    if name not in SELECTIONS:
        raise InvalidParameter(f"selection: expected one of {', '.join(SELECTIONS)} or "
                               f"'weights', got {name!r}")
    return name


def selection_text(selection):
    """Return a selection as the text of diagnostics."""
    return selection if isinstance(selection, str) else f'weights {list(selection)}'


def _one_of(p, name, choices):
    if p[name] not in choices:
        raise InvalidParameter(f"{name}: expected one of {', '.join(choices)}, got "
                               f'{p[name]!r}')
    return p[name]


def read(p):
    """Check the parameter values ``p`` (``{name: value}``); return :class:`PlannerParams`."""
    goal = p['initial_goal']
    if isinstance(goal, list) and not goal:
        goal = None
    else:
        goal = _as_numbers(goal, 'initial_goal')
        if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
            raise InvalidParameter(f'initial_goal: expected [x, y] (finite, metres), got '
                                   f'{goal!r}')
        goal = tuple(goal)
    topics = p['extra_cost_topics']
    if isinstance(topics, str) or not isinstance(topics, (list, tuple)) \
            or not all(isinstance(t, str) for t in topics):
        raise InvalidParameter(f'extra_cost_topics: expected a list of topic names, got '
                               f'{topics!r}')
    topics = list(topics)
    bad = [t for t in topics if not t or t in ('map', 'cost_map') or topics.count(t) > 1]
    if bad:
        raise InvalidParameter(f'extra_cost_topics: topics must be distinct, non-empty and '
                               f"neither 'map' nor 'cost_map', got {topics!r}")
    cache_bytes = int(float(p['database_cache_max_mb']) * 2 ** 20)
    if p['database_cache_dir'] and cache_bytes < 1:
        raise InvalidParameter('database_cache_max_mb: expected a positive size [MiB], got '
                               f"{p['database_cache_max_mb']!r}")
    method = _one_of(p, 'method', METHODS)
    epsilon = validate_epsilon(p['epsilon'], method)
    # Checked here so that a bad value stops the node at start-up, not at the first map.
    occupancy_to_free(np.zeros((1, 1), dtype=np.int8), p['occupied_threshold'])
    validate_unknown_cost(p['unknown_cost'])
    return PlannerParams(
        autostart=bool(p['autostart']),
        map_yaml=p['map_yaml'],
        cost_file=p['cost_file'],
        initial_goal=goal,
        occupied_threshold=p['occupied_threshold'],
        allow_unknown=p['allow_unknown'],
        unknown_cost=p['unknown_cost'],
        cost_source=_one_of(p, 'cost_source', COST_SOURCES),
        cost_format=_one_of(p, 'cost_format', COST_FORMATS),
        extra_cost_topics=tuple(topics),
        goal_radius=float(p['goal_radius']),
        answer_initialpose=p['answer_initialpose'],
        selection=selection_from(p['selection'], p['selection_weights'], 2 + len(topics)),
        max_alternatives=int(p['max_alternatives']),
        alternative_max_share=float(p['alternative_max_share']),
        alternative_corridor=float(p['alternative_corridor']),
        straight=p['straight'],
        diagonal=p['diagonal'],
        method=method,
        build_threads=p['build_threads'] or max(1, available_cores() - 1),
        max_labels=p['max_labels'],
        max_database_bytes=(max(1, int(p['max_database_mb'] * 2 ** 20))
                            if p['max_database_mb'] > 0 else None),
        goal_databases=int(p['goal_databases']),
        epsilon=epsilon,
        repair_updates=p['repair_updates'],
        max_cells=p['max_cells'],
        max_queued_requests=p['max_queued_requests'],
        request_timeout=float(p['request_timeout']),
        get_plan_timeout=float(p['get_plan_timeout']),
        diagnostics_period=float(p['diagnostics_period']),
        database_cache_dir=p['database_cache_dir'],
        database_cache_max_bytes=cache_bytes,
    )
