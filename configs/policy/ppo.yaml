# PPO hyperparameters (RL-Zoo format: one entry per env id; the special keys n_envs, n_timesteps, policy, normalize
# and policy_kwargs are read as rl_zoo3 reads them, everything else goes to stable_baselines3.PPO).
#   fdn train-policy --algo ppo --obs proprio --steps N --seed K --out DIR
#   python -m rl_zoo3.train --algo ppo --env fdn_env/ForceGrinding-v0 --gym-packages fdn_env \
#       --conf-file configs/policy/ppo.yaml
fdn_env/ForceGrinding-v0:
  n_envs: 4                       # SubprocVecEnv workers (fdn train-policy) / rl_zoo3 --vec-env subproc
  n_timesteps: !!float 3e5        # the study budget (env steps = 300 episodes of 10.5 s)
  policy: MultiInputPolicy        # Dict observation
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"   # VecNormalize: dp is ~1e6 Pa
  n_steps: 1024                   # per env: 4096 steps (~4 episodes) per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.995                    # ~2 s horizon: the normal force builds up over seconds
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

fdn_env/Grinding-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
