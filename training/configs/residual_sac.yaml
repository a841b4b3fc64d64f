# Residual SAC: off-policy alternative to residual_ppo.yaml on the same environments. The actor's
# mean layer starts at zero and its log-std layer at a constant -3 (std 0.05), so the first
# actions are the paper's controller plus small noise.
algo: sac
mode: residual
seed: 0
timesteps: 500000
backend: batched   # all envs and robots in one array step (carformation_env.envs.vector)
n_envs: 2
torch_threads: 1
zero_init: true
checkpoint_freq: 100000
vec_normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
env:
  n_robots: 7
  actuator: {lag_time_constant: 0.2}
  perturbation: {position: 0.1, heading: 0.05}
  random_obstacles: {count: 2, region: [6.0, 25.0, -3.0, 3.0], radius_range: [0.2, 0.4],
                     speed_range: [0.0, 0.5], min_start_clearance: 2.0}
  max_episode_steps: 1000
sac:
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  train_freq: 1         # one gradient step per VecEnv step (12 agent-steps)
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto_0.01
  policy_kwargs: {net_arch: [128, 128], log_std_init: -3.0}
