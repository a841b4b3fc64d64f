# Residual PPO: a shared policy adds a residual to the paper's controller for every follower.
# The action head starts at zero (zero_init) with a small std (log_std_init -2), so training
# starts from the scripted run. timesteps count agent-steps (6 followers per env step).
algo: ppo
mode: residual
seed: 0
timesteps: 2000000
backend: batched   # all envs and robots in one array step (carformation_env.envs.vector)
n_envs: 4
torch_threads: 1
zero_init: true
checkpoint_freq: 200000
vec_normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
env:
  # The paper's 7-robot run, with its three obstacles, plus random extra obstacles and an
  # initial perturbation drawn from each training env's generator (seeds seed + k, k < n_envs;
  # evaluation seeds start at baselines.evaluate.EVAL_SEED_BASE, so they never overlap).
  n_robots: 7
  actuator: {lag_time_constant: 0.2}
  perturbation: {position: 0.1, heading: 0.05}
  random_obstacles: {count: 2, region: [6.0, 25.0, -3.0, 3.0], radius_range: [0.2, 0.4],
                     speed_range: [0.0, 0.5], min_start_clearance: 2.0}
  max_episode_steps: 1000
ppo:
  learning_rate: 0.0003
  n_steps: 256          # per slot: 256 x 24 slots = 6144 agent-steps per update
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
