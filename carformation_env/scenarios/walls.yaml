# Walls (issue 12's rectangle obstacle kind): a funnel of two 8.75 m walls narrowing from 9.1 m
# to 2.4 m over x = 8...16 m, then an 8 m corridor 2.4 m wide (inner faces at y = +-1.2 m).
# The walls' repulsion (eq 21, from their surfaces: obstacles.surface) tightens the arrowhead to
# the double line at the funnel and to the convoy before the corridor, and the group loosens back
# after it. With the scripted controller (seed 0) no robot collides (closest clearance 0.88 m).
scenario:
  name: walls
  n_robots: 7
  leader_path: {kind: line, speed: 0.5}
  obstacles:
    - {shape: rectangle, position: [12.0, 2.9], size: [8.75, 0.1], angle: -0.3912}
    - {shape: rectangle, position: [12.0, -2.9], size: [8.75, 0.1], angle: 0.3912}
    - {shape: rectangle, position: [20.0, 1.25], size: [8.0, 0.1]}
    - {shape: rectangle, position: [20.0, -1.25], size: [8.0, 0.1]}
  duration: 80.0
