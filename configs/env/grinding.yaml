# fdn_env/Grinding-v0: the simulated hydraulic grinding arm (fdn_env/envs/grinding_env.py). Keys are GrindingEnv
# constructor keywords; gymnasium.make("fdn_env/Grinding-v0", **overrides) overrides them.
# max_episode_steps: null -> no extra TimeLimit; the env truncates itself after episode_seconds
# (a reset option can change the length per episode).
max_episode_steps: null
session: soft                 # soft | stiff | random (drawn per reset with the env's seeded RNG)
episode_seconds: 20.0         # s per episode (null: the scripted operator's plan length)
action_mode: tool_velocity    # tool_velocity: (2,) x-z drum velocity in [-1, 1]; valve: (3,) J2-J4 spool commands
max_tool_speed: 0.01          # m/s for |action| = 1 in tool_velocity mode
operator: false               # true: the scripted operator drives and the action is ignored (data generation)
warmup_seconds: 0.0           # s the operator drives inside reset() before the agent takes over
sim_params: {}                # GrindingSimulator.reset overrides (fdn_env.sessions.OVERRIDE_KEYS), e.g. {start: slot};
                              # without "seconds" the plan spans warmup + episode_seconds (< 120 s: slot start)
target_depth: 0.013           # m below the original block surface (null: the episode plan's d_z)
workspace_low: null           # m, base frame, corner of the allowed drum-centre box (null: from the block:
workspace_high: null          #   x within 0.3 m of its ends, |y| <= 0.3, z from the surface to 0.5 m above it)
terminate_outside_workspace: true
removal_weight: 10.0          # reward per cm^3 removed
depth_weight: 0.01            # penalty per mm of depth error per tick in contact
force_limit: 400.0            # N
force_weight: 1.0             # penalty per unit relative force excess per tick
workspace_weight: 1.0         # penalty per tick outside the workspace
