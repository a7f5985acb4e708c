# Admittance normal-force controller (policies/impedance.py, ImpedanceGains). SI units.
# v_n = kp * e + ki * integral(e), e = set-point - estimated normal force; v_n > 0 moves into the material.
kp: 2.0e-5               # m/s per N (1 / D_d, the admittance damping)
ki: 8.0e-5               # m/s per N.s
force_filter_hz: 3.0     # Hz, first-order low-pass of the estimated normal force (0: none)
max_speed: 0.008         # m/s, infeed limit into the material
max_retract_speed: 0.004 # m/s, limit out of the material
force_limit: null        # N, hard limit (null: the env's force_limit)
limit_margin: 0.85       # retract when force + k_sigma * std exceeds limit_margin * force_limit
k_sigma: 1.0            # the instantaneous force exceeds the estimate by about its std (cutting fluctuation)
std_ref: 60.0            # N, normal-force std allowed at full infeed speed (scaled down above)
invalid_speed: 0.0       # m/s infeed allowed while the estimate is invalid (0: hold depth)
tracking_time_s: 0.05    # s, anti-windup back-calculation (about 0.2 T_i, T_i = kp / ki = 0.25 s)
horizon_index: 0         # horizon of the wrench estimate used
max_normal_speed: null   # m/s for action 1 (null: the env's)
dt: 0.01                 # s
