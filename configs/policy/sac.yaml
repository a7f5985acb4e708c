# SAC hyperparameters (RL-Zoo format, keyed by env id; see ppo.yaml). SAC runs ~10x fewer env steps/s than PPO on
# a 2-core machine (one gradient step per env step).
#   fdn train-policy --algo sac --obs proprio --steps N --seed K --out DIR
fdn_env/ForceGrinding-v0:
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: MultiInputPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  learning_starts: 5000
  buffer_size: 300000
  batch_size: 256
  learning_rate: !!float 3e-4
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"

fdn_env/Grinding-v0:
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  learning_starts: 5000
  buffer_size: 300000
  batch_size: 256
  learning_rate: !!float 3e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"
