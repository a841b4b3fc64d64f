# No obstacles: recover the arrowhead from a perturbed start (+-0.3 m, +-10 deg) and hold it.
scenario:
  name: open_field
  n_robots: 7
  leader_path: {kind: line, speed: 0.5}
  perturbation: {position: 0.3, heading: 0.1745}
  duration: 40.0
