"""
The engine: build and query kernels behind :mod:`cellmap_planner.database`.

Two kernel families compute identical databases: the compiled numba kernels
(:mod:`.compiled`, default when numba imports) and the numpy ones
(:mod:`.label_setting`, and the paper's update in :mod:`.iterative`).
Nothing here imports the database facade, files, pictures or ROS.
"""
