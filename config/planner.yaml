# Parameters of the cellmap_planner node, with their defaults.
#   ros2 run cellmap_planner planner_node --ros-args --params-file config/planner.yaml
# Keyed /** so that it applies to the node under any name and namespace (-r __ns:=/robot1,
# a launch namespace); to give several nodes of one process different values, key a copy by
# the node's full name (/robot1/cellmap_planner). A key the node does not know is named in
# one warning at start-up. Lists must not mix integers and floats (rclpy refuses [1, 0.5]:
# write [1.0, 0.5]); an empty list is written []. An integer is fine for a float (512).
/**:
  ros__parameters:
    # A managed (lifecycle) node: true = configure and activate at start-up (ros2 run alone
    # gives an active node); false = wait for a lifecycle manager (configure, activate).
    autostart: true
    # Map at start-up: '' = none (wait for the map topic: the node never answers from another
    # world), 'demo' = the built-in demo world (map, cost grid and goal; ./run_demo.sh passes
    # it), else a map_server YAML file. A map received on the map topic always takes over.
    map_yaml: ''
    # Cost grid for a map_yaml file (map_server YAML or .npy, values 0..100); '' = none.
    cost_file: ''
    # Goal [x, y] [m] in the map frame for a map_yaml file ([] = none).
    initial_goal: []
    # Map cells with a value >= occupied_threshold are obstacles.
    occupied_threshold: 65
    # Let paths use unknown (-1) cells; they then cost unknown_cost.
    allow_unknown: false
    unknown_cost: 100
    # Terrain cost from the cost_map topic ('cost_map') or the map's own values ('occupancy').
    cost_source: 'cost_map'
    # What the cost_map values mean: 'occupancy' = terrain cost 0..100 (-1 unknown);
    # 'nav2_costmap' = a Nav2 global costmap published as OccupancyGrid: 100 (lethal) and
    # 99 (inscribed) are obstacles, 0..98 (free, inflation) the terrain cost, -1 unknown.
    cost_format: 'occupancy'
    # More cost grid topics, one more objective each, e.g. ['slope_map', 'risk_map'].
    extra_cost_topics: []
    # A goal pose stands for every cell whose centre is within goal_radius [m].
    goal_radius: 0.0
    # Also answer RViz's "2D Pose Estimate" (initialpose) as a request.
    answer_initialpose: false
    # Route returned by get_plan: shortest, cheapest, knee or weights (selection_weights:
    # one weight per objective, length first, on objectives normalised over the front).
    selection: 'knee'
    selection_weights: [1.0, 1.0]
    # Routes of a path_request answer: 0 = every Pareto-optimal route; K > 0 = at most K
    # Pareto-optimal routes that go different ways: the shortest first, any two sharing at
    # most alternative_max_share (0..1) of their cells within alternative_corridor [m] of the
    # other route.
    max_alternatives: 0
    alternative_max_share: 0.5
    alternative_corridor: 0.3
    # Move lengths (integers): straight = one cell.
    straight: 10
    diagonal: 14
    # Build method: label_setting or iterative (the paper's update).
    method: 'label_setting'
    # Threads a build may use; 0 = every core but one (at least one), so that requests are
    # answered while a new cost grid is built.
    build_threads: 0
    # Memory guards: labels of a build (a second guard: max_database_mb is the one that
    # matters by default), cells of a received grid.
    max_labels: 1000000000
    # Memory budget of a build [MiB]: its peak, working memory and database included (about
    # 9 bytes a label plus 60 a cell for one cost layer). A build that would pass it is
    # refused (within seconds: early, from an estimate, when it would need far more), saying
    # how large it would be and which epsilon fits, and the node keeps its previous database.
    # The node holds at most: the database it serves, the kept databases of get_plan goals
    # (together within max_database_mb) and one build (within max_database_mb). 0 = no budget.
    max_database_mb: 1024.0
    # Databases of get_plan goals other than the goal_pose goal kept once their calls are
    # answered (least recently used evicted first; a new map drops them); 0 = none kept.
    goal_databases: 2
    # Approximation: 0 = exact (every Pareto-optimal route, exact path counts). > 0: for every
    # cell and every exact Pareto-optimal route a real route at most (1 + epsilon) times it in
    # length and every cost, far fewer labels, no path counts. Try 0.05 when the exact
    # database is refused for size or builds too slowly.
    epsilon: 0.0
    # Repair the served database after a cost or obstacle change on the same map geometry and
    # goal instead of building it again (an identical database at the cost of what changed;
    # a full build by itself when the change is too large, and always with
    # extra_cost_topics); false = always build.
    repair_updates: true
    max_cells: 16777216
    # Requests waiting for a database of the current map and goal (the oldest is dropped
    # when full).
    max_queued_requests: 16
    # Seconds a path_request waits for a database of the current map and goal (before any
    # map, while a new map or goal is built); then it is answered empty (NotReady).
    request_timeout: 30.0
    # Seconds get_plan waits for a database of its goal; seconds between diagnostics.
    get_plan_timeout: 30.0
    diagnostics_period: 1.0
    # Directory where finished databases are saved (one file per fingerprint of map, costs,
    # goals and step lengths) and loaded from by a node started again; '' = no cache.
    database_cache_dir: ''
    # Bound on the size of the cache files [MiB]; the least recently used go first.
    database_cache_max_mb: 1024.0
