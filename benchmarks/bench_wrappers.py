"""Throughput of the batched wrench-observation wrapper: 8-env ``VecWrenchObservation(source="fdn")`` vs unwrapped.

    python benchmarks/bench_wrappers.py [--envs 8] [--steps 400] [--rounds 3] [--checkpoint default|DIR]
                                        [--configs k1,k10s,k10,k10-onnx,k20,k30,k45,sensor,none]

Both run ``fdn_env/Grinding-v0`` (20 s episodes, constant tool-velocity action) in an SB3 ``DummyVecEnv`` of
``--envs`` envs in one process, one torch/ORT thread. Each round times the unwrapped vec env and every wrapper
configuration for ``--steps`` vec steps *after* 320 untimed steps (the FDN source is warm: its 3 s offset window
and L = 100 samples are past, so every timed step pays for forecasts); rounds are interleaved so a busy, shared
machine slows all alike, and the median per configuration is printed with its ratio to the unwrapped median
(target >= 0.50).

Configurations (``FDNSource`` keywords):

- ``k1``: a new forecast for every env at every step (refresh_period 1): one batch of 8 per step;
- ``k10s``: refresh_period 10, staggered: ~8/10 forecasts per step (batches of 0-1), the estimate indexes the last
  forecast at horizon ``t_delay/dt - 1 + age`` (still delay-compensated);
- ``k10``: refresh_period 10, not staggered: one batch of 8 every 10th step;
- ``k20``, ``k30``, ``k45``: the same with refresh_period 20, 30, 45 (the 0.1 s estimate then comes from a forecast
  made up to k - 1 samples earlier, at horizon index 9 + age <= 8 + k: less accurate than k = 1);
- ``-onnx``: with the ONNX Runtime backend (``backend="onnx"``, exported once);
- ``sensor``, ``none``: the sensor / no-information sources: the wrapper's own cost without a network.

Checkpoint: ``--checkpoint default`` (the shipped one, ``estimator/weights/default``) when it exists; otherwise a
freshly trained FDN of the shipped architecture (``configs/estimator/fdn.yaml``, 1.95 M parameters; 5 steps on
synthetic data: the timing does not depend on the weights). The line "checkpoint:" says which was used.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import fdn_env  # noqa: E402,F401  (registers the envs)
from estimator.sources import FDNSource  # noqa: E402
from estimator.weights import DEFAULT_CHECKPOINT_DIR  # noqa: E402
from fdn_env.wrappers import VecWrenchObservation  # noqa: E402

CONFIGS = {
    "k1": dict(refresh_period=1),
    "k10s": dict(refresh_period=10, stagger=True),
    "k10": dict(refresh_period=10),
    "k10-onnx": dict(refresh_period=10, backend="onnx"),
    "k20": dict(refresh_period=20),
    "k30": dict(refresh_period=30),
    "k45": dict(refresh_period=45),
    "sensor": None,  # the privileged sensor source: the wrapper's own overhead without a network
    "none": None,
}
WARM_STEPS = 320


def _checkpoint(name: str) -> tuple[str, str]:
    if name == "default":
        if (DEFAULT_CHECKPOINT_DIR / "checkpoint.json").is_file():
            return "default", f"default (shipped, {DEFAULT_CHECKPOINT_DIR})"
        from estimator.testing import tiny_fdn_checkpoint

        out = tiny_fdn_checkpoint(tempfile.mkdtemp(prefix="bench_fdn_"), steps=5, model_overrides={})
        return str(out), "freshly trained FDN of the shipped architecture (configs/estimator/fdn.yaml, 5 steps on " \
                         "synthetic data; the default checkpoint does not exist yet)"
    return name, name


def _vec(n_envs: int) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("fdn_env/Grinding-v0") for _ in range(n_envs)])


def _time(venv, n_steps: int) -> float:
    """Vec steps/s over ``n_steps`` after the warm-up (env steps/s = that x n_envs)."""
    venv.seed(0)
    venv.reset()
    action = np.full((venv.num_envs, *venv.action_space.shape), 0.2, dtype=np.float32)
    for _ in range(WARM_STEPS):
        venv.step(action)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        venv.step(action)
    return n_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=400, help="timed vec steps per round and configuration")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--checkpoint", default="default", help="'default' or a checkpoint directory")
    parser.add_argument("--configs", default=",".join(CONFIGS), help=f"comma-separated subset of {list(CONFIGS)}")
    args = parser.parse_args()
    torch.set_num_threads(1)
    path, label = _checkpoint(args.checkpoint)
    names = [c for c in args.configs.split(",") if c]
    unknown = sorted(set(names) - set(CONFIGS))
    if unknown:
        parser.error(f"unknown configurations {unknown}; have {list(CONFIGS)}")
    onnx_file = os.path.join(tempfile.mkdtemp(prefix="bench_onnx_"), "fdn.onnx")
    wrapped = {}
    for name in names:
        if CONFIGS[name] is None:
            wrapped[name] = VecWrenchObservation(_vec(args.envs), name)
            continue
        source = FDNSource(path, n_streams=args.envs, horizons_s=(0.1,), onnx_path=onnx_file, **CONFIGS[name])
        wrapped[name] = VecWrenchObservation(_vec(args.envs), source)
        if "onnx" in name and source.backend != "onnx":
            print(f"{name}: ONNX Runtime unavailable, ran the eager torch forward")
    base = _vec(args.envs)
    print(f"checkpoint: {label}")
    print(f"{args.envs} envs (DummyVecEnv, Grinding-v0), {args.steps} timed vec steps x {args.rounds} rounds, "
          "1 thread")
    results: dict[str, list[float]] = {"unwrapped": [], **{n: [] for n in names}}
    for _ in range(args.rounds):
        results["unwrapped"].append(_time(base, args.steps))
        for name in names:
            results[name].append(_time(wrapped[name], args.steps))
    ref = float(np.median(results["unwrapped"]))
    print(f"{'unwrapped':<12} {ref * args.envs:9.0f} env steps/s")
    for name in names:
        sps = float(np.median(results[name]))
        label = name if CONFIGS[name] is None else f"fdn {name}"
        print(f"{label:<12} {sps * args.envs:9.0f} env steps/s   ratio {sps / ref:5.2f}   "
              f"(target >= 0.50: {'met' if sps / ref >= 0.5 else 'NOT met'})")


if __name__ == "__main__":
    main()
