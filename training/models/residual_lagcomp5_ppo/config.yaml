algo: ppo
mode: residual
seed: 0
timesteps: 5000000
n_envs: 4
backend: batched
torch_threads: 1
zero_init: true
progress_bar: false
verbose: 0
checkpoint_freq: 1000000
policy: null
stagger_resets: true
critic_warmup_updates: 5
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
ppo:
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -2.0
sac: {}
td3: {}
ars: {}
recurrentppo: {}
tqc: {}
