# fdn_env/ForceGrinding-v0: constant-force grinding (fdn_env/envs/force_grinding_env.py). Keys are ForceGrindingEnv
# constructor keywords; gymnasium.make("fdn_env/ForceGrinding-v0", **overrides) overrides them.
# max_episode_steps: null -> no extra TimeLimit; the env truncates after static_seconds + episode_seconds.
max_episode_steps: null
session: soft                   # physics parameters: soft | stiff | random (drawn per reset)
episode_seconds: 10.0           # s of feed after the static phase
static_seconds: 0.5             # s the drum is held still at the start (action ignored; estimator offset phase)
setpoint_range: [50.0, 200.0]   # N, normal-force set-point drawn uniformly per episode (reset option force_setpoint)
strength_range: [0.8, 2.0]      # material strength scale, log-uniform per episode (null: the session's)
feed_range: [1.0e-3, 2.0e-3]    # m/s, feed along -x drawn uniformly per episode (applied by the task)
max_normal_speed: 0.008         # m/s infeed along -z for action 1
pitch_gain: 2.0                 # 1/s, pitch hold
target_depth: null              # m, depth_error reference (null: the start depth)
workspace_low: null             # m, base frame (null: x within 0.3 m of the block, |y| <= 0.3,
workspace_high: null            #   z from 3 cm below the original surface to 0.5 m above it)
terminate_outside_workspace: true
terminate_over_limit: false
force_error_weight: 1.0         # penalty per force_error_scale of |normal-force error| per tick
force_error_scale: null         # N (null: the episode's set-point, i.e. a relative error)
force_error_clip: 2.0           # cap on the scaled error per tick
removal_weight: 1.0             # reward per cm^3 removed
force_limit: 300.0              # N, hard normal-force limit
force_limit_weight: 5.0         # penalty per unit relative normal-force excess per tick
force_limit_clip: 1.0           # cap on the relative excess per tick
workspace_weight: 10.0          # penalty per tick outside the workspace
