"""
Exact multi-objective route planning on grid maps with the cell mapping method.

The core (this package without ``ros/``) needs only numpy: build a global
Pareto database once with :func:`build_database`, then query it for any
start cell.
"""

from .database import (build_database, database_fingerprint, DEFAULT_MAX_LABELS,
                       ParetoAlternatives, ParetoDatabase, ParetoQuery)
from .errors import (BuildCancelled, CorruptDatabase, DatabaseFileError, DatabaseTooLarge,
                     GoalOccupied, GoalOutsideMap, InvalidGoal, InvalidGrid, InvalidParameter,
                     InvalidStart, NoValidPath, PlannerError, StaleDatabase, StartOccupied,
                     StartOutsideMap)
from .namoa import namoa_star

__all__ = [
    'DEFAULT_MAX_LABELS', 'ParetoAlternatives', 'ParetoDatabase', 'ParetoQuery', 'build_database',
    'database_fingerprint', 'namoa_star',
    'BuildCancelled', 'CorruptDatabase', 'DatabaseFileError', 'DatabaseTooLarge',
    'GoalOccupied', 'GoalOutsideMap', 'InvalidGoal', 'InvalidGrid', 'InvalidParameter',
    'InvalidStart', 'NoValidPath', 'PlannerError', 'StaleDatabase', 'StartOccupied',
    'StartOutsideMap',
]
