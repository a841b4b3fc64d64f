algo: sac
mode: residual
seed: 0
timesteps: 1000000
n_envs: 1
backend: batched
env_backend: null
torch_threads: 1
zero_init: true
progress_bar: false
verbose: 0
checkpoint_freq: 250000
policy: null
stagger_resets: true
critic_warmup_updates: 0
vec_normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
env:
  n_robots: 7
  residual_base: lagcomp
  lagcomp_gain: 5.0
  residual_scale:
  - 1.0
  - 1.0
  observe_plant: true
  perturbation:
    position: 0.1
    heading: 0.05
  random_obstacles:
    count: 2
    region:
    - 6.0
    - 25.0
    - -3.0
    - 3.0
    radius_range:
    - 0.2
    - 0.4
    speed_range:
    - 0.0
    - 0.5
    min_start_clearance: 2.0
env_variants:
- {}
- actuator:
    lag_time_constant: 0.2
- actuator:
    lag_time_constant: 0.3
- vehicle:
    mass: 7.8
    inertia: 0.0845
  controller_vehicle:
    mass: 6.0
    inertia: 0.065
- sensor_noise:
    position: 0.02
    velocity: 0.02
    heading: 0.0174533
    acceleration: 0.05
ppo: {}
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 20000
  batch_size: 256
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -3.0
td3: {}
ars: {}
recurrentppo: {}
tqc: {}
