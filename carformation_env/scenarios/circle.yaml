# Five robots behind a leader on a circle of 5 m radius. They start in convoy; with no obstacle
# the switching loosens the formation to double line (at 3.05 s) and arrowhead (6.1 s).
scenario:
  name: circle
  n_robots: 5
  initial_formation: convoy
  leader_path: {kind: circle, center: [0.0, 5.0], radius: 5.0, speed: 0.4}
  duration: 60.0
