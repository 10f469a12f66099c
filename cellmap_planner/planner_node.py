"""
Old module path of the planner node, kept for one release.

``python -m cellmap_planner.planner_node`` still starts the node, which lives
in :mod:`cellmap_planner.ros.node`.
"""

import sys

from .ros.node import main, PARAMETERS, PlannerNode  # noqa: F401

if __name__ == '__main__':
    sys.exit(main())
