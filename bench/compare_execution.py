"""Compare evaluation runs of one policy that differ in the `execution` option, on the trials
all of them completed (same run seed, so trial i is the same box start and noise in every
run): outcome counts, binary success with its Wilson interval, the success difference against
the first run (McNemar's exact test on the paired trials, and the unpaired two-proportion z
test), knot and executed-command errors, internal force, projection fallbacks and the
inference time per chunk. Reads the committed trial records, so unfinished runs count too.

    .venv/bin/python bench/compare_execution.py var/evals/job_000003 var/evals/job_000005 ...

A run recorded before the execution options existed (record format 1) has no force or
executed-command figures; they print as "—". "carry" figures are recomputed from the trial
arrays over the held knots between the lift and the placing (t_lift < t <= t_placed, or the
trial's end), where the grippers carry the box in the air.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest, norm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.vocab import OUTCOMES, SUCCESS_OUTCOMES  # noqa: E402
from worker.evaluation.stats import wilson_interval  # noqa: E402


def load_run(d: Path) -> dict[int, dict]:
    return {
        m["index"]: m for m in (json.loads(p.read_text()) for p in (d / "trials").glob("*.json"))
    }


def pooled(metas: list[dict], path: tuple[str, ...]) -> float | None:
    """Mean over knots of per-trial error stats (weighted by their n)."""
    num = den = 0.0
    for m in metas:
        s = m
        for k in path:
            s = s.get(k) if isinstance(s, dict) else None
        if s and s.get("n") and s.get("mean") is not None:
            num += s["n"] * s["mean"]
            den += s["n"]
    return num / den if den else None


def stat_max(metas: list[dict], path: tuple[str, ...]) -> float | None:
    vals = []
    for m in metas:
        s = m
        for k in path:
            s = s.get(k) if isinstance(s, dict) else None
        if s is not None and s.get("max") is not None:
            vals.append(s["max"])
    return max(vals) if vals else None


def force(metas: list[dict], key: str, how: str) -> float | None:
    fs = [m["force"] for m in metas if m.get("force") and m["force"].get("n_knots")]
    if not fs:
        return None
    if how == "pooled":
        n = sum(f["n_knots"] for f in fs)
        return sum(f["n_knots"] * f[key] for f in fs if f[key] is not None) / n
    vals = [f[key] for f in fs if f[key] is not None]
    return float(np.mean(vals)) if how == "mean" else float(max(vals))


def carry_force(d: Path, metas: list[dict]) -> tuple[float | None, float | None, float | None]:
    """(mean |f_int| over carry knots, median and max of the per-trial carry peaks)."""
    means, n, peaks = 0.0, 0, []
    for m in metas:
        v = m["verdict"]
        npz = d / "trials" / f"trial_{m['index']:05d}.npz"
        if v["t_lift"] is None or not npz.exists():
            continue
        with np.load(npz) as z:
            if "internal_force" not in z.files:
                return None, None, None
            t, held, f = z["t"], z["knot_held"], z["internal_force"]
        end = v["t_placed"] if v["t_placed"] is not None else m["t_end"]
        rows = f[held & (t > v["t_lift"]) & (t <= end)]
        rows = rows[np.all(np.isfinite(rows), axis=1)]
        if len(rows):
            means += float(rows[:, 0].sum())
            n += len(rows)
            peaks.append(float(rows[:, 1].max()))
    if not n:
        return None, None, None
    return means / n, float(np.median(peaks)), float(max(peaks))


def fmt(x: float | None, d: int = 3) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--labels", nargs="*", default=None)
    args = ap.parse_args()
    runs = [load_run(d) for d in args.runs]
    labels = args.labels or [d.name for d in args.runs]
    common = sorted(set.intersection(*(set(r) for r in runs)))
    n = len(common)
    print(f"{n} trials completed by every run (indices {common[0]}..{common[-1]})\n")
    succ = [np.array([r[i]["outcome"] in SUCCESS_OUTCOMES for i in common]) for r in runs]
    head = ("| run | execution | I/II/III/IV | binary success (95 % Wilson) | vs first: McNemar p "
            "(b/c), z-test p | knot pos / rot (cm / deg) | executed pos / rot max (cm / deg) | "
            "internal force mean / mean peak / max peak (N) | tension peak mean (N) | "
            "carry internal force mean / median peak / max peak (N) | "
            "projected / fallback (knots; interp) | infer per chunk (s) |")  # fmt: skip
    print(head)
    print("|" + "|".join(["---"] * 12) + "|")
    for j, (r, lab, d) in enumerate(zip(runs, labels, args.runs, strict=True)):
        ms = [r[i] for i in common]
        counts = {o: sum(m["outcome"] == o for m in ms) for o in OUTCOMES}
        x = int(succ[j].sum())
        w = wilson_interval(x, n)
        if j == 0:
            test = "—"
        else:
            b = int(np.sum(succ[0] & ~succ[j]))
            c = int(np.sum(~succ[0] & succ[j]))
            p_mc = binomtest(b, b + c, 0.5).pvalue if b + c else 1.0
            x0 = int(succ[0].sum())
            pp = (x0 + x) / (2 * n)
            se = math.sqrt(2 * pp * (1 - pp) / n) if 0 < pp < 1 else 0.0
            z = (x / n - x0 / n) / se if se else 0.0
            test = f"{p_mc:.3f} ({b}/{c}), {2 * norm.sf(abs(z)):.3f}"
        ex = ms[0].get("execution", {"mode": "plain (v1 record)"})
        mode = ex.get("mode", "?")
        if "projection" in ex:
            p = ex["projection"]
            mode += f" {p['leader']}{' +interp' if p['interpolation'] else ''}"
        if "guide" in ex:
            mode += f" s={ex['guide']['scale']} {ex['guide']['schedule']}"
        proj = [m.get("projection") for m in ms if m.get("projection")]
        pk = sum(p["knot"]["projected"] for p in proj)
        fk = sum(p["knot"]["fallback"] for p in proj)
        pi = sum(p["interpolated"]["projected"] for p in proj)
        fi = sum(p["interpolated"]["fallback"] for p in proj)
        infer = sum(m["timing"]["infer_s"] for m in ms) / max(1, sum(m["n_chunks"] for m in ms))
        c_mean, c_med, c_max = carry_force(d, ms)
        print(f"| {lab} | {mode} | {'/'.join(str(counts[o]) for o in OUTCOMES)} | "
              f"{x}/{n} = {x / n:.2f} [{w.low:.2f}, {w.high:.2f}] | {test} | "
              f"{fmt(pooled(ms, ('errors', 'position_cm')))} / "
              f"{fmt(pooled(ms, ('errors', 'orientation_deg')))} | "
              f"{fmt(stat_max(ms, ('command_errors', 'position_cm')), 4)} / "
              f"{fmt(stat_max(ms, ('command_errors', 'orientation_deg')), 4)} | "
              f"{fmt(force(ms, 'f_mean', 'pooled'), 2)} / {fmt(force(ms, 'f_max', 'mean'), 2)}"
              f" / {fmt(force(ms, 'f_max', 'max'), 1)} | "
              f"{fmt(force(ms, 'tension_max', 'mean'), 2)} | "
              f"{fmt(c_mean, 2)} / {fmt(c_med, 1)} / {fmt(c_max, 1)} | "
              f"{pk} / {fk}; {pi} / {fi} | {infer:.3f} |")  # fmt: skip
    print("\nexecuted-command error pooled mean (cm): " + ", ".join(
        f"{lab} {fmt(pooled([r[i] for i in common], ('command_errors', 'position_cm')), 4)}"
        for r, lab in zip(runs, labels, strict=True)))  # fmt: skip


if __name__ == "__main__":
    main()
