# fdn_env/GrindingReplay-v0: replay of recorded episodes (fdn_env/envs/replay_env.py). Keys are ReplayEnv
# constructor keywords; gymnasium.make("fdn_env/GrindingReplay-v0", source=..., **overrides) overrides them.
# max_episode_steps: null -> no TimeLimit; the env truncates at the end of each record.
max_episode_steps: null
source: null                  # episode file, dataset directory or FDN authors' npy layout root
                              # (null: the shipped sample episode, fdn_env/samples/; python -m fdn_env.sample_data)
action_mode: tool_velocity    # tool_velocity: (2,) x-z drum velocity; valve: (3,) J2-J4 spool commands (ignored)
episode_order: random         # random (seeded) | sequential
target_depth: 0.013           # m (null: the record's metadata d_z_plan_m, else 0.013)
workspace_low: null           # m, base frame; null: no workspace penalty in replays
workspace_high: null
removal_weight: 10.0          # reward per cm^3 removed
depth_weight: 0.01            # penalty per mm of depth error per tick in contact
force_limit: 400.0            # N
force_weight: 1.0             # penalty per unit relative force excess per tick
workspace_weight: 1.0         # penalty per tick outside the workspace
