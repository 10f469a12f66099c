"""
What grid values mean: the one home of the rules from cell values to free cells and costs.

A map and a cost grid hold the values of a ``nav_msgs/OccupancyGrid``: -1
(unknown) or 0..100 (the value names are :mod:`cellmap_planner.conventions`).

* **Map -> free cells** (:func:`occupancy_to_free`): a known cell is free
  below ``occupied_threshold``; an unknown one only with ``allow_unknown``.
* **Cost grid -> one cost layer** (:func:`cost_layer`), by ``cost_format``
  (:data:`COST_FORMATS`):

  - ``occupancy``: every known cell costs its value;
  - ``nav2_costmap``: a Nav2 costmap published as an OccupancyGrid (100
    lethal, 99 inscribed, 1..98 inflation, 0 free): lethal and inscribed
    cells are obstacles (cost 0), the others cost their value.

  In both, an unknown cell costs ``unknown_cost`` and is an obstacle
  unless ``allow_unknown`` (an unknown cost blocks a cell as an unknown map
  cell does).

The planning service applies them from plain settings
(:class:`cellmap_planner.service.ServiceConfig`); the node, the CLI and
map files (:meth:`cellmap_planner.io.maps.GridMap.free`) use the same.
"""

import math
import numbers

import numpy as np

from .conventions import (DEFAULT_OCCUPIED_THRESHOLD, NAV2_COSTMAP_INSCRIBED, OCCUPANCY_FREE,
                          OCCUPANCY_UNKNOWN)
from .errors import InvalidParameter

__all__ = ['COST_FORMATS', 'DEFAULT_UNKNOWN_COST', 'cost_layer', 'occupancy_to_free',
           'validate_cost_format', 'validate_unknown_cost']

#: Formats of a cost grid: ``occupancy`` = terrain cost 0..100 per cell; ``nav2_costmap`` = a
#: Nav2 costmap (lethal and inscribed cells are obstacles, 0..98 the terrain cost).
COST_FORMATS = ('occupancy', 'nav2_costmap')
#: Cost of an unknown (-1) cell of a cost grid, by default.
DEFAULT_UNKNOWN_COST = 100


def occupancy_to_free(data, occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD,
                      allow_unknown=False):
    """
    Return the cells of an occupancy grid a path may use: bool, the shape of ``data``.

    The one occupancy -> free rule of the package.  A known cell is free when
    ``0 <= value < occupied_threshold``; an unknown cell (-1) is free only
    with ``allow_unknown``.  ``occupied_threshold`` is any finite real number
    on the scale of the values (percent): an integer ``t`` makes ``t..100``
    obstacles, a fraction acts as the next integer up (64.5 as 65), 0 or less
    makes every known cell an obstacle and more than 100 none.  The node's
    ``occupied_threshold`` parameter is an integer 1..100 (its descriptor
    checks that); the CLI and :meth:`GridMap.free` take any number.

    Parameters
    ----------
    data : array_like of int
        Occupancy values, -1 or 0..100 (not checked here: decoders check them).
    occupied_threshold : int or float
        Values at or above it are obstacles.
    allow_unknown : bool
        Let paths use unknown (-1) cells.

    Raises
    ------
    InvalidParameter
        If ``occupied_threshold`` is not a finite real number (a bool is not).

    """
    threshold = None
    if not isinstance(occupied_threshold, (bool, np.bool_)) \
            and isinstance(occupied_threshold, numbers.Real):
        try:
            threshold = float(occupied_threshold)
        except OverflowError:       # an integer beyond the float range
            pass
    if threshold is None or not math.isfinite(threshold):
        raise InvalidParameter(f'occupied_threshold: expected a finite number (values at or '
                               f'above it are obstacles), got {occupied_threshold!r}')
    data = np.asarray(data)
    free = (data >= OCCUPANCY_FREE) & (data < threshold)
    if allow_unknown:
        free |= data == OCCUPANCY_UNKNOWN
    return free


def validate_unknown_cost(unknown_cost):
    """Return ``unknown_cost`` as an int, or raise InvalidParameter (an integer 0..100)."""
    if isinstance(unknown_cost, (bool, np.bool_)) \
            or not isinstance(unknown_cost, (int, np.integer)) or not 0 <= unknown_cost <= 100:
        raise InvalidParameter(f'unknown_cost: expected an integer in 0..100, got '
                               f'{unknown_cost!r}')
    return int(unknown_cost)


def validate_cost_format(cost_format, name='cost_format'):
    """Return ``cost_format`` if it is one of :data:`COST_FORMATS`; else raise InvalidParameter."""
    if not isinstance(cost_format, str) or cost_format not in COST_FORMATS:
        raise InvalidParameter(f"{name}: expected one of {', '.join(COST_FORMATS)}, got "
                               f'{cost_format!r}')
    return cost_format


def cost_layer(data, cost_format='occupancy', allow_unknown=False,
               unknown_cost=DEFAULT_UNKNOWN_COST):
    """
    Turn a cost grid (int (H, W) of -1/0..100) into one terrain cost layer.

    Returns ``(costs, blocked)``: ``costs`` int64 (H, W), the cost of each
    cell (``unknown_cost`` on unknown ones, 0 on cells the format makes
    obstacles); ``blocked`` bool (H, W), the cells it makes obstacles: the
    unknown ones unless ``allow_unknown``, and with ``nav2_costmap`` the
    lethal and inscribed ones (see the module's docstring).

    Raises
    ------
    InvalidParameter
        For a ``cost_format`` not in :data:`COST_FORMATS` or an
        ``unknown_cost`` that is not an integer 0..100.

    """
    validate_cost_format(cost_format)
    unknown_cost = validate_unknown_cost(unknown_cost)
    data = np.asarray(data)
    unknown = data == OCCUPANCY_UNKNOWN
    if cost_format == 'nav2_costmap':
        lethal = data >= NAV2_COSTMAP_INSCRIBED
        known = np.where(lethal, 0, data)
    else:
        lethal = np.zeros(data.shape, dtype=bool)
        known = data
    costs = np.where(unknown, unknown_cost, known).astype(np.int64)
    blocked = lethal | unknown if not allow_unknown else lethal
    return costs, np.asarray(blocked, dtype=bool)
