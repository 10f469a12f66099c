# The built-in demo world (written by cellmap_planner.io.demo_world).
# Cells are (row, col) with row 0 at the lowest y; xy are cell centres [m].
name: demo world (seed 6)
generator: cellmap_planner.io.demo_world.generate_demo_world
map: demo_world.yaml
cost: demo_cost.yaml
cost_encoding: 'raw: pixel value = terrain cost 0..100'
goal:
  cell: [105, 105]
  xy: [10.55, 10.55]
start:
  cell: [10, 8]
  xy: [0.85, 1.05]
