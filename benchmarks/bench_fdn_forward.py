"""FDN speed: forward pass at batch 1 on one CPU thread (the authors' Table 8 protocol) and training throughput.

Inference (``torch.set_num_threads(1)``, batch 1, eval mode, ``inference_mode``, warm-up then N timed passes):

* plain eager: ``FDN(implementation="reference")`` incl. the residual sample (as the authors' timing);
* fused eager: ``FDN(implementation="fused")`` (weights stacked on every call, no sampling);
* fast: ``FDN.fast_forecaster()`` (cached fused weights, no sampling);
* fast + compile: ``FDN.fast_forecaster(compile=True)`` (the same through ``torch.compile``; ``--no-compile`` skips);
* onnxruntime: the exported fast path (``--onnx``; needs the export extra).

The paths are timed in interleaved blocks so background load hits them alike; mean +- std, median over all passes.
Outputs of every path are checked against the plain model (max abs difference printed).

Training (``torch.set_num_threads(2)``, batch 64, forward + loss + backward + clip 1.0 + Adam step):

* plain: reference implementation, ``torch.optim.Adam`` defaults;
* optimised: fused implementation (fast dropout, stacked encoders, folded filters), ``Adam(fused=True)``.

Run: ``.venv/bin/python benchmarks/bench_fdn_forward.py [--n 1000] [--train-steps 20] [--onnx] [--no-compile]
[--skip-train] [--skip-inference]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from estimator.losses import FDNLoss
from estimator.models import FDN, FDNConfig, count_parameters


def _time_interleaved(fns: dict[str, Callable[[], object]], n: int, warmup: int, blocks: int) -> dict[str, list[float]]:
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    per_block = max(1, n // blocks)
    for _ in range(blocks):
        for name, fn in fns.items():
            for _ in range(per_block):
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
    return times


def bench_inference(n: int, warmup: int, use_onnx: bool, n_joints: int, use_compile: bool) -> None:
    torch.set_num_threads(1)
    cfg = FDNConfig(n_joints=n_joints)
    model = FDN(cfg, seed=0, implementation="reference").eval()
    fused = FDN(cfg, seed=0, implementation="fused").eval()
    fused.load_state_dict(model.state_dict())
    fast = model.fast_forecaster()
    x = torch.randn(1, cfg.seq_len, cfg.n_inputs, generator=torch.Generator().manual_seed(0))
    # check outputs on trained-scale weights too (authors' init gives tiny outputs): PyTorch default init
    check = FDN(cfg.replace(init="pytorch"), seed=1, implementation="reference").eval()
    with torch.inference_mode():
        ref = check(x, sample=False)
    diffs = {"fast": max((a - b).abs().max().item() for a, b in zip(ref[:3], check.fast_forecaster()(x), strict=True))}
    if use_compile:
        got = check.fast_forecaster(compile=True)(x)
        diffs["fast+compile"] = max((a - b).abs().max().item() for a, b in zip(ref[:3], got, strict=True))
    fns: dict[str, Callable[[], object]] = {}

    def plain() -> object:
        with torch.inference_mode():
            return model(x)  # the authors' forward: samples the residual too

    def fused_eager() -> object:
        with torch.inference_mode():
            return fused(x, sample=False)

    fns["plain eager (reference)"] = plain
    fns["fused eager"] = fused_eager
    fns["fast (FastFDN)"] = lambda: fast(x)
    if use_compile:
        compiled = model.fast_forecaster(compile=True)
        compiled(x)  # compile outside the timing
        fns["fast + torch.compile"] = lambda: compiled(x)
    if use_onnx:
        from estimator.export import export_onnx, load_onnx, onnx_available

        if onnx_available():
            with tempfile.TemporaryDirectory() as tmp:
                path = export_onnx(check, Path(tmp) / "check.onnx")
                got = load_onnx(path)(x)
                diffs["onnxruntime"] = max((a - b).abs().max().item() for a, b in zip(ref[:3], got, strict=True))
                path = export_onnx(model, Path(tmp) / "fdn.onnx")
                ort = load_onnx(path, intra_op_threads=1)
            fns["onnxruntime (1 thread)"] = lambda: ort(x)
        else:
            print("onnxruntime not installed: skipping the ONNX path")
    times = _time_interleaved(fns, n, warmup, blocks=10)
    base = statistics.fmean(times["plain eager (reference)"])
    print(f"\nInference: n_joints={n_joints}, {count_parameters(model):,} params, batch 1, 1 thread, "
          f"{len(times['plain eager (reference)'])} timed passes each after {warmup} warm-up (interleaved blocks)")
    print(f"{'path':<26}{'mean ms':>9}{'std':>8}{'median':>9}{'speed-up':>10}")
    for name, ts in times.items():
        mean = statistics.fmean(ts)
        print(f"{name:<26}{mean * 1e3:>9.3f}{statistics.stdev(ts) * 1e3:>8.3f}{statistics.median(ts) * 1e3:>9.3f}"
              f"{base / mean:>9.2f}x")
    print("max |output - plain eager| (trend, mu, logvar; PyTorch-init weights): "
          + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()))


def _train_step_fn(implementation: str, batch: int, seed: int) -> Callable[[], float]:
    model = FDN(seed=seed, implementation=implementation).train()
    loss_fn = FDNLoss(model.config)
    params = [p for p in model.parameters() if p.requires_grad]
    optimised = implementation == "fused"
    opt = torch.optim.Adam(params, lr=1e-4, fused=True) if optimised else torch.optim.Adam(params, lr=1e-4)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, 100, model.config.n_inputs, generator=g)
    y_trend, y_res = torch.randn(batch, 100, 6, generator=g), torch.randn(batch, 100, 6, generator=g)

    def step() -> float:
        out = model(x, sample=False)
        loss = loss_fn(out, y_trend, y_res).total
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0, foreach=optimised or None)
        opt.step()
        return float(loss.detach())

    return step


def bench_training(steps: int, batch: int) -> None:
    torch.set_num_threads(2)
    fns = {"plain (reference, Adam)": _train_step_fn("reference", batch, 0),
           "optimised (fused, fused Adam)": _train_step_fn("fused", batch, 0)}
    times = _time_interleaved(fns, steps, warmup=3, blocks=steps)
    base = batch / statistics.fmean(times["plain (reference, Adam)"])
    print(f"\nTraining: batch {batch}, 2 threads, forward + loss + backward + clip + Adam, {steps} timed steps each")
    print(f"{'path':<32}{'ms/step':>9}{'samples/s':>11}{'median s/s':>12}{'speed-up':>10}")
    for name, ts in times.items():
        rate = batch / statistics.fmean(ts)
        print(f"{name:<32}{statistics.fmean(ts) * 1e3:>9.1f}{rate:>11.1f}{batch / statistics.median(ts):>12.1f}"
              f"{rate / base:>9.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="timed forward passes per path")
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--onnx", action="store_true", help="also time ONNX Runtime (export extra)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile path")
    parser.add_argument("--n-joints", type=int, default=6)
    parser.add_argument("--train-steps", type=int, default=20)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--skip-train", action="store_true")
    parser.add_argument("--skip-inference", action="store_true")
    args = parser.parse_args()
    if not args.skip_inference:
        bench_inference(args.n, args.warmup, args.onnx, args.n_joints, not args.no_compile)
    if not args.skip_train:
        bench_training(args.train_steps, args.batch)


if __name__ == "__main__":
    main()
