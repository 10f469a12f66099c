"""
The benchmark suite of ``bench/bench_suite.py``: the paper's experiments, measured.

:func:`run` runs the sections named in :data:`SECTIONS` and writes
``<out>/results.md`` (tables, the instances, the machine, the command) and
``<out>/figures/*.png``.  Each section is a module with a function
``section_<name>(cfg, ctx)`` that returns a :class:`Section` (its text,
tables, figures, the number of answers it cross-checked and how many of them
disagreed):

``paper`` (:mod:`.paper`)
    The paper's check: random complex maps of growing size, fronts of the
    database (label setting, both kernels), of the paper's iterative update
    and of NAMOA* compared on every map; CPU time of one database build
    against one NAMOA* query.
``many_starts`` (:mod:`.many_starts`)
    One database and k queries against k NAMOA* runs, k = 1 .. 1000.
``goal_areas`` (:mod:`.goal_areas`)
    Two or three disjoint goal areas of growing size: the build does not
    get slower with more goal cells.
``scenes`` (:mod:`.scenes`)
    The paper's two scenes: the 117 x 117 terrain (the demo world) and the
    binary scene.
``scaling`` (:mod:`.scaling`)
    N x N all-free smooth terrain up to 500 x 500, each build in a fresh
    process: labels, CPU time, peak memory (max RSS), query time, and the
    fitted exponent of build time against labels.
``real_maps`` (:mod:`.real_maps`)
    The MovingAI maps shipped in ``config/maps/`` with synthetic terrain.
``robot_maps`` (:mod:`.robot_maps`)
    Nav2-like warehouse and office costmaps and the MovingAI maps inflated:
    labels, build, peak memory, query parts, each map in a fresh process.
``approx`` (:mod:`.approx`)
    epsilon-approximate databases against the exact one: labels, build,
    peak memory, query and front size against epsilon, and a picture of an
    exact front with the approximate ones over it.
``answers`` (:mod:`.answers`)
    Query times against map size (a one-thread build as the yardstick), the
    delivery figures ``bench/bench_node.py delivery`` saved (ROS), and
    distinct alternatives on the demo world (a picture), a warehouse and a
    terrain, checked against their rules.
``repair`` (:mod:`.repair`)
    Databases repaired after a costmap change (a 0.5 m box appearing,
    moving, vanishing on Nav2-like warehouses) against fresh builds.

What the sections share lives in :mod:`.common` (presets, result types,
machine facts, timing, formats, figures), the maps in :mod:`.instances`,
the markdown in :mod:`.report` and the driver in :mod:`.runner`.  The
package is ``suite`` with ``bench/`` on the path (where the benchmark
scripts run; the test suite puts it there too).

Times are CPU seconds of the process doing the work (``time.process_time``;
every kernel is single-threaded), so other programs on the machine disturb
them less than wall-clock times.  The numba kernels are compiled before the
first measurement.  Instances are generated from seeds
(:func:`paper_instance`, :func:`scaling_instance`, ...), so every row can be
rebuilt from the seed and cells the report prints.

matplotlib is imported only to draw figures; ROS is never imported.
"""

from .answers import section_answers
from .approx import section_approx
from .common import (break_even, Config, Figure, fit_power, machine, Report, Section, SECTIONS,
                     Table)
from .goal_areas import section_goal_areas
from .instances import Instance, paper_instance, reachable_depth, scaling_instance
from .many_starts import section_many_starts
from .paper import section_paper
from .real_maps import section_real_maps
from .robot_maps import section_robot_maps
from .runner import run
from .scaling import section_scaling
from .scenes import section_scenes

__all__ = [
    'Config', 'Figure', 'Instance', 'Report', 'SECTIONS', 'Section', 'Table', 'break_even',
    'fit_power', 'machine', 'paper_instance', 'reachable_depth', 'run', 'scaling_instance',
    'section_answers', 'section_approx', 'section_goal_areas', 'section_many_starts',
    'section_paper', 'section_real_maps', 'section_robot_maps', 'section_scaling',
    'section_scenes',
]
