"""Run many seeded scripted episodes (state only, no images) and tabulate their outcomes.

    python -m worker.demos.batch --n 200 [--start 0] [--workers 2] [--distribution train]
        [--stretch 0.02 --yaw-deg 5] [--out var/demos.jsonl]

One JSON line per episode (seed, outcome with reason, pushed, strokes, lock errors, IK
failures); the summary prints the outcome table, the push share and the reasons of the
non-I episodes. `--stretch/--yaw-deg` run the relative-pose offset experiment (plan offset).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from control.vocab import OUTCOMES, Outcome
from control.world import DEFAULT_WORLD, WORLDS


def run_seeds(args: tuple[list[int], str, float, float, str | None]) -> list[dict]:
    from worker.demos.expert import Demonstrator, ExpertConfig
    from worker.sim.scene import BoxPose2D
    from worker.sim.world import make_env

    seeds, distribution, stretch, yaw, fixed = args
    env = make_env(WORLDS[DEFAULT_WORLD], images=False)
    demo = Demonstrator(env, ExpertConfig(images=False))
    box = None if fixed is None else BoxPose2D(*json.loads(fixed))
    rows = []
    for s in seeds:
        t = time.process_time()
        ep = demo.run(s, distribution, box=box, offset=(stretch, yaw))
        a = ep.attrs
        rows.append({
            "seed": s, "outcome": a["outcome"]["outcome"], "reason": a["outcome"]["reason"],
            "pushed": a["pushed"], "strokes": a["push_strokes"], "box_start": a["box_start"],
            "box_after_push": a["box_after_push"], "duration": a["duration"],
            "cpu_s": time.process_time() - t, "ik_failures": a["ik_failures"],
            "lock_holds": a["lock_holds"], "cmd_lock_error_max": a["cmd_lock_error_max"],
            "meas_lock_error": a["meas_lock_error"],
        })  # fmt: skip
    env.close()
    return rows


def summarize(rows: list[dict]) -> str:
    n = len(rows)
    c = collections.Counter(r["outcome"] for r in rows)
    lines = ["| outcome | count | share |", "|---|---|---|"]
    for k in OUTCOMES:
        lines.append(f"| {k} | {c[k]} | {c[k] / n:.1%} |")
    pushed = sum(r["pushed"] for r in rows)
    lines.append(f"\nepisodes: {n}; with a push phase: {pushed} ({pushed / n:.1%})")
    cmd_p = max(r["cmd_lock_error_max"]["pos"] for r in rows)
    cmd_r = max(r["cmd_lock_error_max"]["rot"] for r in rows)
    meas_p = max(r["meas_lock_error"]["pos_max"] for r in rows)
    meas_r = max(r["meas_lock_error"]["rot_max"] for r in rows)
    lines.append(f"commanded lock error max: {cmd_p:.2e} m, {cmd_r:.2e} rad; "
                 f"measured (sim) max: {meas_p:.2e} m, {meas_r:.2e} rad")  # fmt: skip
    sim = sum(r["duration"] for r in rows)
    cpu = sum(r["cpu_s"] for r in rows)
    lines.append(f"simulated {sim:.0f} s in {cpu:.0f} CPU s (state only)")
    for r in rows:
        if r["outcome"] != Outcome.FULL_SUCCESS.roman:
            b = r["box_start"]
            lines.append(
                f"- seed {r['seed']}: {r['outcome']} ({r['reason']}); box "
                f"({b['x']:+.3f}, {b['y']:.3f}, {b['theta']:+.3f}), strokes {r['strokes']}, "
                f"IK failures {r['ik_failures']}"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--distribution", default="train", choices=("train", "eval"))
    ap.add_argument("--stretch", type=float, default=0.0, help="m, offset experiment")
    ap.add_argument("--yaw-deg", type=float, default=0.0, help="deg, offset experiment")
    ap.add_argument("--box", default=None, help="fixed box pose as JSON [x, y, theta]")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    seeds = list(range(a.start, a.start + a.n))
    chunks = [seeds[i :: a.workers] for i in range(a.workers)]
    job = [(c, a.distribution, a.stretch, math.radians(a.yaw_deg), a.box) for c in chunks]
    t = time.perf_counter()
    if a.workers == 1:
        rows = run_seeds(job[0])
    else:
        with ProcessPoolExecutor(a.workers) as pool:
            rows = [r for part in pool.map(run_seeds, job) for r in part]
    rows.sort(key=lambda r: r["seed"])
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    print(summarize(rows))
    print(f"wall {time.perf_counter() - t:.0f} s with {a.workers} worker(s)")
    return rows


if __name__ == "__main__":
    main()
