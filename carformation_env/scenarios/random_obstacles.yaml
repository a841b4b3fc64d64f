# A sinusoidal leader through a field of static obstacles drawn from the env's seeded RNG.
scenario:
  name: random_obstacles
  n_robots: 7
  leader_path: {kind: sinusoid, speed: 0.5, amplitude: 1.0, period: 30.0}
  random_obstacles:
    count: 6
    region: [6.0, 32.0, -4.0, 4.0]
    radius_range: [0.2, 0.4]
  duration: 70.0
