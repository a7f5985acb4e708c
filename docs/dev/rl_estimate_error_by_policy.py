"""The shipped FDN's normal-force estimate along three policies' ForceGrinding-v0 episodes (README, "Sensorless
force control with RL"): a sensor-trained PPO run (acting on the sensor; results/rl_study/sensor/seed0 by
default), an untrained PPO-like policy (actions N(0, e^-1), PPO's initial log-std -1 about a zero mean) and zero
actions.

A probe source computes the FDN and sensor sources side by side and serves the sensor, so each policy acts as it
was trained (or not at all); on warm, valid steps it records normal_force(FDN mean) − normal_force(sensor mean) at
100 ms, the sensor's normal force and FDN's fz std. Episodes are the evaluation seeds 1000000...

    MUJOCO_GL=egl PYTHONPATH=. python docs/dev/rl_estimate_error_by_policy.py [episodes, 5] [--run DIR]
        [--checkpoint NAME]

The episodes run in the simulator setting the run recorded (its run.json); ``--checkpoint`` is the FDN the probe
compares with the sensor (``default``, the shipped one). The previous physics' figure is ``--run
results/previous_physics/rl_study/sensor/seed0 --checkpoint previous``.
"""
import argparse
from pathlib import Path

import numpy as np

import policies  # noqa: F401
from estimator.sources import make_source, register_source
from fdn_env.envs.force_grinding_env import normal_force
from policies.sb3 import EVAL_SEED_BASE, _algo_class, load_run, make_vec_env, run_env_kwargs

REC = []


class Probe:
    privileged = True

    checkpoint = "default"  # set from --checkpoint before the env is built

    def __init__(self, n_streams=1, horizons_s=(0.1,), static_s=3.0, **kw):
        self.fdn = make_source("fdn", n_streams=n_streams, horizons_s=horizons_s, static_s=static_s,
                               forecaster=Probe.checkpoint)
        self.sensor = make_source("sensor", n_streams=n_streams, horizons_s=horizons_s, static_s=static_s, **kw)
        self.n_streams, self.horizons_s = n_streams, tuple(horizons_s)

    @property
    def forecaster(self):
        return self.fdn.forecaster

    def reset(self, stream_ids=None, **kw):
        self.fdn.reset(stream_ids, **kw)
        self.sensor.reset(stream_ids, **kw)

    def update(self, q, u, measurement=None, stream_ids=None):
        f = self.fdn.update(q, u, measurement, stream_ids=stream_ids)
        s = self.sensor.update(q, u, measurement, stream_ids=stream_ids)
        ok = f.valid & f.warm & s.valid & s.warm
        for i in np.flatnonzero(ok):
            REC.append((normal_force(f.mean[i, 0]), normal_force(s.mean[i, 0]), float(f.std[i, 0, 2])))
        return s


register_source("probe", Probe)


def stats(tag):
    a = np.array(REC)
    REC.clear()
    err = a[:, 0] - a[:, 1]
    contact = np.abs(a[:, 1]) > 20
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, 1.0, fs=100.0, output="sos")  # the paper's 1 Hz band split, 100 Hz samples
    lf_err = sosfiltfilt(sos, err) if len(err) > 50 else err
    lf_sensor = sosfiltfilt(sos, a[:, 1]) if len(err) > 50 else a[:, 1]
    print(f"  error below 1 Hz RMS {np.sqrt(np.mean(lf_err**2)):.1f} N (mean {lf_err.mean():+.1f}), above "
          f"{np.sqrt(np.mean((err - lf_err)**2)):.1f} N; sensor Fn std below 1 Hz {lf_sensor.std():.1f} N, above "
          f"{(a[:, 1] - lf_sensor).std():.1f} N; corr below 1 Hz "
          f"{np.corrcoef(lf_sensor + lf_err, lf_sensor)[0, 1]:.2f}")
    print(f"{tag}: {len(a)} steps, sensor |Fn| mean {np.abs(a[:, 1]).mean():.1f} N (contact {contact.mean():.0%}); "
          f"FDN error mean {err.mean():+.1f} N, RMS {np.sqrt((err**2).mean()):.1f} N; in contact mean "
          f"{err[contact].mean():+.1f} RMS {np.sqrt((err[contact]**2).mean()):.1f} N; "
          f"std(fz) mean {a[:, 2].mean():.1f}; "
          f"sensor Fn std {a[:, 1].std():.1f} N, corr(fdn, sensor) {np.corrcoef(a[:, 0], a[:, 1])[0, 1]:.2f}")


def run(policy_fn, env_kwargs, episodes, tag):
    venv = make_vec_env("fdn_env/ForceGrinding-v0", "sensor", 1, EVAL_SEED_BASE, env_kwargs, "dummy", None, {},
                        source="probe")
    venv_n = policy_fn("venv", venv)
    obs = venv_n.reset()
    done_eps, rng = 0, np.random.default_rng(0)
    while done_eps < episodes:
        action = policy_fn("act", obs, rng)
        obs, _, dones, _ = venv_n.step(action)
        done_eps += int(dones[0])
    stats(tag)
    venv_n.close()


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("episodes", type=int, nargs="?", default=5, help="episodes per policy [5]")
    p.add_argument("--run", type=Path, default=Path("results/rl_study/sensor/seed0"),
                   help="sensor-trained PPO run [results/rl_study/sensor/seed0]")
    p.add_argument("--checkpoint", default="default", help="FDN checkpoint (name or directory) [default]")
    args = p.parse_args()
    episodes, run_dir, Probe.checkpoint = args.episodes, args.run, args.checkpoint
    config = load_run(run_dir)
    from stable_baselines3.common.vec_env import VecNormalize

    model = _algo_class("ppo").load(str(run_dir / "model.zip"), device="cpu")

    def trained(what, *a):
        if what == "venv":
            v = VecNormalize.load(str(run_dir / "vecnormalize.pkl"), a[0])
            v.training, v.norm_reward = False, False
            return v
        return model.predict(a[0], deterministic=True)[0]

    def trained_stochastic(what, *a):  # as PPO acts while it trains: the Gaussian's mean plus exploration noise
        return trained(what, *a) if what == "venv" else model.predict(a[0], deterministic=False)[0]

    def untrained(what, *a):
        if what == "venv":
            return a[0]
        rng = a[1]
        return np.clip(rng.normal(0.0, np.exp(-1.0), size=(1,) + model.action_space.shape), -1, 1)

    def zero(what, *a):
        return a[0] if what == "venv" else np.zeros((1,) + model.action_space.shape)

    run(trained, run_env_kwargs(config), episodes, "sensor-trained PPO seed 0")
    run(trained_stochastic, run_env_kwargs(config), episodes, "sensor-trained PPO seed 0, stochastic actions")
    run(untrained, run_env_kwargs(config), episodes, "untrained (N(0, e^-1) actions)")
    run(zero, run_env_kwargs(config), episodes, "zero actions")
