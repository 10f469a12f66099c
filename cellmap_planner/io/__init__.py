# noqa: A005 -- cellmap_planner.io never shadows the standard io: imports are absolute
"""Files and pictures: map files (:mod:`.maps`), the demo world, PNG plots (ROS-free)."""
