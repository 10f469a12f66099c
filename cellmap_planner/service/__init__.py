"""
The ROS-free planning service: what the node knows, decides and builds.

* :mod:`.planning`: the state machine (:class:`PlanningService`): the
  latest valid inputs, their composition, build generations, the request
  queue and what each answer was computed from, with the plain data types
  it takes and gives (its settings, :class:`ServiceConfig`, include what
  grid values mean: :mod:`cellmap_planner.grid_values`);
* :mod:`.builds`: how a job's database is obtained (:class:`DatabaseBuilder`:
  cache or build), the numba warm-up in a child process
  (:class:`KernelWarmup`) and the build thread (:class:`BuildWorker`).

The texts an answer carries (the inputs tag, exact counts) are
:mod:`cellmap_planner.answer`.  The ROS node (:mod:`cellmap_planner.ros.node`)
is a thin adapter over them.
"""

from .builds import BuildResult, BuildWorker, DatabaseBuilder, KernelWarmup, precompile
from .planning import (Composition, Event, Goal, GridInput, Outcome, PlanningService,
                       Provenance, Request, Served, ServiceConfig, ServiceStatus)

__all__ = [
    'BuildResult', 'BuildWorker', 'Composition', 'DatabaseBuilder', 'Event', 'GridInput',
    'Goal', 'KernelWarmup', 'Outcome', 'PlanningService', 'Provenance', 'Request', 'Served',
    'ServiceConfig', 'ServiceStatus', 'precompile',
]
