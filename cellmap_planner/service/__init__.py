"""
The ROS-free planning service: what the node knows, decides and builds (issue 11).

* :mod:`.planning`: the state machine (:class:`PlanningService`): the
  latest valid inputs, their composition, build generations, the request
  queue and what each answer was computed from, with the plain data types
  it takes and gives;
* :mod:`.builds`: how a job's database is obtained (:class:`DatabaseBuilder`:
  cache or build), the numba warm-up in a child process
  (:class:`KernelWarmup`) and the build thread (:class:`BuildWorker`).

The ROS node (:mod:`cellmap_planner.ros.node`) is a thin adapter over them.
"""

from .builds import BuildResult, BuildWorker, DatabaseBuilder, KernelWarmup, precompile
from .planning import (Composition, COST_FORMATS, Event, exact_decimal, exact_int, Goal,
                       GridInput, GridRules, inputs_text, NAV2_COSTMAP_INSCRIBED,
                       nav2_costmap_layer, NAV2_COSTMAP_LETHAL, Outcome, parse_inputs,
                       PlanningService, Provenance, Request, saturating_float, Served,
                       ServiceConfig, ServiceStatus, Stamp)

__all__ = [
    'BuildResult', 'BuildWorker', 'COST_FORMATS', 'Composition', 'DatabaseBuilder', 'Event',
    'GridInput', 'GridRules', 'Goal', 'KernelWarmup', 'NAV2_COSTMAP_INSCRIBED',
    'NAV2_COSTMAP_LETHAL', 'Outcome', 'PlanningService', 'Provenance', 'Request',
    'Served', 'ServiceConfig', 'ServiceStatus', 'Stamp', 'exact_decimal',
    'exact_int', 'inputs_text', 'nav2_costmap_layer', 'parse_inputs', 'precompile',
    'saturating_float',
]
