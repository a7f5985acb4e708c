"""Side by side: the same models of two `fdn benchmark` result directories trained at different budgets.

Reads ``runs/<run>/seed<k>/result.json`` of both directories (written by ``fdn benchmark``; nothing is re-scored)
and prints a Markdown table of Tables II-IV's figures at one delay for every main-table model present in both,
seed by seed, with each run's number of training steps, followed by the paper's two budget-sensitive ratios (FDN
wRMSE / best deterministic model, FDN pRMSE / best other model, on the normalised ``All`` scale the benchmark's
findings use).

Usage::

    python benchmarks/compare_budgets.py outputs/benchmark/standard outputs/benchmark/budget [--delay-ms 100] [--seed 0]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def load_runs(directory: Path, seed: int) -> dict[str, dict]:
    """Main-table results of one seed, by run id."""
    runs = {}
    for path in sorted(directory.glob(f"runs/*/seed{seed}/result.json")):
        result = json.loads(path.read_text())
        if result.get("table") == "main" and "scored" in result:
            runs[result["run_id"]] = result
    if not runs:
        raise FileNotFoundError(f"{directory}: no finished main-table results of seed {seed} (runs/*/seed{seed}/"
                                "result.json); run `fdn benchmark` there first")
    return runs


def _ratios(runs: dict[str, dict], ms: str) -> tuple[str, str]:
    def val(rid: str, metric: str) -> float:
        return runs[rid]["scored"]["delays"][ms][f"{metric}_norm"]["All"]

    det = [r for r in runs if r != "fdn" and not runs[r].get("probabilistic")]  # as each result was scored
    others = [r for r in runs if r != "fdn"]
    if "fdn" not in runs or not det:
        return "–", "–"
    best_det = min(det, key=lambda r: val(r, "wrmse"))
    best_p = min(others, key=lambda r: val(r, "prmse"))
    return (f"{val('fdn', 'wrmse') / val(best_det, 'wrmse'):.2f} ({best_det})",
            f"{100 * (val('fdn', 'prmse') / val(best_p, 'prmse') - 1):+.1f} % ({best_p})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("low", type=Path, help="benchmark results directory of the smaller budget")
    parser.add_argument("high", type=Path, help="benchmark results directory of the larger budget")
    parser.add_argument("--delay-ms", type=int, default=100, help="t_delay of the figures (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed compared in both directories (default 0)")
    args = parser.parse_args(argv)
    ms = str(args.delay_ms)
    try:
        low, high = load_runs(args.low, args.seed), load_runs(args.high, args.seed)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    common = [r for r in high if r in low]
    if not common:
        print(f"no model in both {args.low} and {args.high}", file=sys.stderr)
        return 1
    for rid in common:
        for runs, where in ((low, args.low), (high, args.high)):
            if ms not in runs[rid]["scored"]["delays"]:
                raise KeyError(f"{where}: {rid} has no figures at t_delay {ms} ms")
    print(f"t_delay {ms} ms, seed {args.seed}, whole test episodes; {args.low} -> {args.high}\n")
    print("| model | steps | wRMSE F [N] | wRMSE T [Nm] | pRMSE F [N] | pRMSE T [Nm] | CRPS F [N] | CRPS T [Nm] |")
    print("|---|---|---|---|---|---|---|---|")
    for rid in common:
        cells = [f"{low[rid]['train_steps']} → {high[rid]['train_steps']}"]
        for metric in ("wrmse", "prmse", "crps"):
            for group in ("F", "T"):
                a = low[rid]["scored"]["delays"][ms][metric][group]
                b = high[rid]["scored"]["delays"][ms][metric][group]
                cells.append(f"{a:.2f} → {b:.2f}")
        print(f"| {low[rid]['label']} | " + " | ".join(cells) + " |")
    w_low, p_low = _ratios({r: low[r] for r in common}, ms)
    w_high, p_high = _ratios({r: high[r] for r in common}, ms)
    print(f"\n- FDN wRMSE / best deterministic model (normalised, All): {w_low} → {w_high} (paper: ≤ 0.6)")
    print(f"- FDN pRMSE vs the best other model (normalised, All): {p_low} → {p_high} (paper: within +5 %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
