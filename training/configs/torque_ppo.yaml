# Torque PPO: the policy commands (tau1, tau2) / (tau1max, tau2max) directly, from scratch
# (no zero initialisation: a zero torque is not a controller). The hard baseline for learning.
algo: ppo
mode: torque
seed: 0
timesteps: 2000000
backend: batched   # all envs and robots in one array step (carformation_env.envs.vector)
n_envs: 4
torch_threads: 1
zero_init: false
checkpoint_freq: 200000
vec_normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
env:
  n_robots: 7
  perturbation: {position: 0.1, heading: 0.05}
  max_episode_steps: 1000
ppo:
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [128, 128], log_std_init: -0.5}
