# A moving obstacle (r = 0.3 m) crossing the formation's path at 0.3 m/s (spec section 7: avoided
# by the scripted controller at 0.3 m/s; at 0.5 m/s across the middle of the formation it hits).
# With the zero residual (seed 0) the obstacle is avoided (closest clearance 0.27 m), but the
# formation tightens to convoy around it and followers' bodies overlap for 70 agent-steps
# (robots 3/4 and 5/6): room for a learned residual.
scenario:
  name: crossing
  n_robots: 7
  leader_path: {kind: line, speed: 0.5}
  obstacles:
    - {position: [9.0, -6.0], radius: 0.3, velocity: [0.0, 0.3]}
  duration: 50.0
