# The paper's run (section 8, spec section 7): 7 robots in arrowhead, leader at 0.5 m/s along +x,
# one obstacle on the nominal path at t = 16.8 s and two where the arrowhead's wings would hit.
name: paper
n_robots: 7
formations: [arrowhead, double_line, convoy]
initial_formation: arrowhead
leader_path: {kind: line, start: [0.0, 0.0], heading: 0.0, speed: 0.5}
obstacles:
  - {position: [8.4, 0.1], radius: 0.3}
  - {position: [10.5, 2.3], radius: 0.4}
  - {position: [10.5, -2.3], radius: 0.4}
preset: paper-calibrated
dt: 0.05
duration: 70.0
