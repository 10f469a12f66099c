"""
Typed errors of the planner, mirroring Nav2's planner failures.

Every error the package raises on purpose derives from :class:`PlannerError`
and is defined here, each with ``error_code``: the matching
``nav2_msgs/action/ComputePathToPose`` result code (``nav2_core``'s
``planner_exceptions.hpp`` maps each exception to one of these).  Errors
about arguments and inputs also derive from ``ValueError`` so that generic
code that catches ``ValueError`` keeps working.

Codes where Nav2 has no exact counterpart:

* :class:`NotReady` (no database for the current inputs yet, or the node is
  stopping) and :class:`RequestDropped` (a full request queue) are
  ``UNKNOWN``; only a bounded wait that expires, :class:`PlannerTimedOut`,
  is ``TIMEOUT``.
* :class:`BuildCancelled` is the internal stop of a build that newer inputs
  superseded: no client waited for that build in particular (its requests
  are answered from the next one), so it is not a user-visible timeout; it
  carries ``UNKNOWN``, the code of any failure that is not a planning
  result, should it ever reach a client.
* Errors about maps, cost grids, database files and limits are
  ``UNKNOWN``; Nav2 reports bad costmaps the same way.

:data:`ROLE_ERRORS` is the one table of which errors a bad cell of each role
(start, goal, a cell looked up by itself) raises.
"""

import os
from types import MappingProxyType
from typing import NamedTuple

__all__ = [
    'BuildCancelled', 'CorruptDatabase', 'CountsUnavailable', 'DatabaseFileError',
    'DatabaseTooLarge', 'FrameMismatch', 'GoalOccupied', 'GoalOutsideMap', 'GridTooLarge',
    'InvalidGoal', 'InvalidGrid', 'InvalidParameter', 'InvalidStart', 'MapFileError',
    'NAV2_GOAL_OCCUPIED', 'NAV2_GOAL_OUTSIDE_MAP', 'NAV2_INVALID_PLANNER', 'NAV2_NONE',
    'NAV2_NO_VALID_PATH', 'NAV2_START_OCCUPIED', 'NAV2_START_OUTSIDE_MAP', 'NAV2_TF_ERROR',
    'NAV2_TIMEOUT', 'NAV2_UNKNOWN', 'NoValidPath', 'NotReady', 'PlannerError', 'PlannerTimedOut',
    'ROLE_ERRORS', 'RequestDropped', 'RoleErrors', 'StaleDatabase', 'StartOccupied',
    'StartOutsideMap',
]

# nav2_msgs/action/ComputePathToPose result codes (Jazzy).
NAV2_NONE = 0
NAV2_UNKNOWN = 200
NAV2_INVALID_PLANNER = 201
NAV2_TF_ERROR = 202
NAV2_START_OUTSIDE_MAP = 203
NAV2_GOAL_OUTSIDE_MAP = 204
NAV2_START_OCCUPIED = 205
NAV2_GOAL_OCCUPIED = 206
NAV2_TIMEOUT = 207
NAV2_NO_VALID_PATH = 208


class PlannerError(Exception):
    """Base class of every error raised by cellmap_planner."""

    error_code = NAV2_UNKNOWN


# --------------------------------------------------------------------------- arguments

class InvalidParameter(PlannerError, ValueError):
    """A parameter (method name, step length, limit) is not valid."""

    error_code = NAV2_INVALID_PLANNER


class InvalidGrid(PlannerError, ValueError):
    """The map or a cost grid is malformed, or their shapes disagree."""


class GridTooLarge(InvalidGrid):
    """A grid has more cells than the ``max_cells`` guard allows."""


class MapFileError(PlannerError, ValueError):
    """
    A map or cost file cannot be used.

    ``path`` is the offending file and ``field`` the YAML key, header line or
    part of the file at fault (``None`` when the whole file is unreadable).
    """

    def __init__(self, path, field, detail):
        self.path = os.fspath(path)
        self.field = field
        self.detail = detail
        where = f'{self.path}' if field is None else f"{self.path}: field '{field}'"
        super().__init__(f'{where}: {detail}')

    def __reduce__(self):
        return (type(self), (self.path, self.field, self.detail))


class FrameMismatch(PlannerError, ValueError):
    """A pose is in a frame other than the map's (the node does no tf lookups)."""

    error_code = NAV2_TF_ERROR


# --------------------------------------------------------------------------- start and goal

class InvalidStart(PlannerError, ValueError):
    """The start is not a cell (or a sequence of cells)."""

    error_code = NAV2_START_OUTSIDE_MAP


class StartOutsideMap(InvalidStart):
    """A start cell lies outside the grid."""

    error_code = NAV2_START_OUTSIDE_MAP


class StartOccupied(InvalidStart):
    """A start cell is an obstacle."""

    error_code = NAV2_START_OCCUPIED


class InvalidGoal(PlannerError, ValueError):
    """The goal set is empty or is not a sequence of cells."""

    error_code = NAV2_GOAL_OUTSIDE_MAP


class GoalOutsideMap(InvalidGoal):
    """A goal cell lies outside the grid."""

    error_code = NAV2_GOAL_OUTSIDE_MAP


class GoalOccupied(InvalidGoal):
    """A goal cell is an obstacle."""

    error_code = NAV2_GOAL_OCCUPIED


class RoleErrors(NamedTuple):
    """
    The errors a bad cell of one role raises.

    Attributes
    ----------
    invalid : type
        For a malformed argument (not a cell, not finite, an empty set).
    outside : type
        For a cell outside the grid.
    occupied : type or None
        For a cell on an obstacle (None: the role accepts obstacles).

    """

    invalid: type
    outside: type
    occupied: type


#: Role -> :class:`RoleErrors`: ``'start'`` and ``'goal'`` of a request, and ``'cell'``,
#: a cell looked up for itself (``ParetoDatabase.labels``), where obstacles are fine.
ROLE_ERRORS = MappingProxyType({
    'start': RoleErrors(InvalidStart, StartOutsideMap, StartOccupied),
    'goal': RoleErrors(InvalidGoal, GoalOutsideMap, GoalOccupied),
    'cell': RoleErrors(InvalidParameter, StartOutsideMap, None),
})


# --------------------------------------------------------------------------- planning

class NoValidPath(PlannerError):
    """No goal cell can be reached from the start (raised by callers that need a route)."""

    error_code = NAV2_NO_VALID_PATH


class DatabaseTooLarge(PlannerError):
    """
    A build stopped because it would pass its ``max_labels`` or ``max_bytes`` limit.

    ``labels``: the labels settled when it stopped; ``estimated_bytes``: its
    peak memory as estimated then (at least that much when
    ``estimated_labels`` is None, else about that much, for about
    ``estimated_labels`` labels in the end).
    """

    def __init__(self, message, labels=None, max_labels=None, max_bytes=None,
                 estimated_bytes=None, estimated_labels=None):
        super().__init__(message)
        self.labels = labels
        self.max_labels = max_labels
        self.max_bytes = max_bytes
        self.estimated_bytes = estimated_bytes
        self.estimated_labels = estimated_labels


class CountsUnavailable(PlannerError, ValueError):
    """
    Exact path counts were asked of an approximate database (``epsilon > 0``).

    Its vectors are those of representative paths, not of the optimal ones,
    and it does not hold what counting them exactly would need.
    """

    error_code = NAV2_INVALID_PLANNER


class BuildCancelled(PlannerError):
    """
    A build stopped because its ``cancel`` callback asked it to.

    Internal: newer inputs superseded the build, or the owner is stopping.
    Not a timeout a client sees, hence ``UNKNOWN`` (see the module docstring).
    """

    error_code = NAV2_UNKNOWN


class NotReady(PlannerError):
    """A request arrived while there is no database for the current inputs."""


class PlannerTimedOut(NotReady):
    """No database answered a request within its time limit (``get_plan_timeout``)."""

    error_code = NAV2_TIMEOUT


class RequestDropped(PlannerError):
    """A queued request was dropped because the request queue was full."""


# --------------------------------------------------------------------------- database files

class DatabaseFileError(PlannerError):
    """A saved database cannot be used."""


class StaleDatabase(DatabaseFileError):
    """A saved database was built for other inputs (map, costs, goals or parameters)."""


class CorruptDatabase(DatabaseFileError):
    """A saved database file is truncated, corrupted or not a database at all."""
