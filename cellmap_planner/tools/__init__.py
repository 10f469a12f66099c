"""
Tools around the library: the ``cellmap`` CLI, the benchmark suite, DDS on loopback.

* :mod:`.cli`: the ``cellmap`` command (``plan``, ``bench``);
* :mod:`.bench`: the benchmark suite behind ``cellmap bench``, one module per section;
* :mod:`.loopback`: ROS domain ids claimed by lock file, environments of child ROS processes;
* :mod:`.run`: the runner of ``./run_tests.sh`` and ``./run_demo.sh`` (loopback environment,
  outer timeout, process group, ``/dev/shm`` cleanup).
"""
