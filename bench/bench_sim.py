"""Simulation throughput: physics steps/s, ms per rendered frame per camera, real-time factor
of a full scripted episode with 4 cameras at 10 Hz. Baselines measured in the same run:
plain TinyRenderer calls (iiwa meshes, default flags, view/projection rebuilt per call) and
the same episode with mesh visuals.

    .venv/bin/python bench/bench_sim.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

from control.vocab import CAMERA_NAMES  # noqa: E402
from worker.demos.expert import Demonstrator, ExpertConfig  # noqa: E402
from worker.sim.cameras import CameraConfig, Cameras  # noqa: E402
from worker.sim.env import BimanualBoxEnv, EnvConfig  # noqa: E402
from worker.sim.scene import BoxPose2D, Scene, SceneConfig  # noqa: E402


def physics_steps_per_s(n: int = 2400) -> tuple[float, float]:
    s = Scene()
    s.reset(BoxPose2D(0.0, 0.6, 0.1))
    q = s.joints()
    t = time.process_time()
    for _ in range(n):
        s.set_targets(q, np.zeros(2))
        s.step()
    ours = n / (time.process_time() - t)
    t = time.process_time()
    for _ in range(n):
        s.client.stepSimulation()
    raw = n / (time.process_time() - t)
    s.close()
    return ours, raw


def render_ms(visual: str, plain: bool, n: int = 10) -> dict[str, float]:
    s = Scene(SceneConfig(visual=visual))
    s.reset(BoxPose2D(0.05, 0.6, 0.1))
    cams = Cameras(s, CameraConfig())
    out = {}
    for name in CAMERA_NAMES:
        t = time.process_time()
        for _ in range(n):
            if plain:
                eye, tgt, up = cams.eye_target_up(name)
                view = p.computeViewMatrix(tuple(eye), tuple(tgt), tuple(up))
                proj = p.computeProjectionMatrixFOV(55, 1.0, 0.02, 4.0)
                s.client.getCameraImage(96, 96, view, proj, renderer=p.ER_TINY_RENDERER)
            else:
                cams.render(name)
        out[name] = 1000 * (time.process_time() - t) / n
    s.close()
    return out


def episode_rtf(visual: str, seed: int = 2) -> tuple[float, float, float]:
    """(simulated s, wall s, CPU s of this process) for one scripted episode with 4 cameras."""
    env = BimanualBoxEnv(EnvConfig(scene=SceneConfig(visual=visual)))
    t, c = time.perf_counter(), time.process_time()
    ep = Demonstrator(env, ExpertConfig(images=True)).run(seed, box=BoxPose2D(0.0, 0.6, 0.1))
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    env.close()
    return ep.attrs["duration"], wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the mesh-visual episode")
    args = ap.parse_args()
    ours, raw = physics_steps_per_s()
    print("per-busy-core figures (process CPU time; this machine is shared)")
    print(f"physics: {ours:,.0f} steps/s with motor updates, {raw:,.0f} raw stepSimulation "
          f"(ratio {ours / raw:.2f}); 240 Hz real time = 240 steps/s")  # fmt: skip
    base = render_ms("mesh", plain=True)
    mesh = render_ms("mesh", plain=False)
    prim = render_ms("primitive", plain=False)
    print("render 96x96, CPU ms per frame:  plain-mesh   ours-mesh   ours-primitive")
    for n in CAMERA_NAMES:
        print(f"  {n:16s}            {base[n]:8.2f}   {mesh[n]:9.2f}   {prim[n]:12.2f}")
    tb, tm, tp = (sum(d.values()) for d in (base, mesh, prim))
    print(f"  4 cameras                   {tb:8.2f}   {tm:9.2f}   {tp:12.2f}   "
          f"(speed-up vs plain {tb / tp:.2f}x)")  # fmt: skip
    print(f"load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(wall figures scale with it; CPU-second figures much less)")  # fmt: skip
    dur, wall, cpu = episode_rtf("primitive")
    print(f"episode (4 cameras at 10 Hz, primitive visuals): {dur:.1f} s simulated in "
          f"{wall:.1f} s wall / {cpu:.1f} CPU s -> real-time factor {dur / wall:.2f}x wall, "
          f"{dur / cpu:.2f}x per busy core")  # fmt: skip
    if not args.quick:
        dur_m, wall_m, cpu_m = episode_rtf("mesh")
        print(f"episode (mesh visuals, baseline): {dur_m:.1f} s in {wall_m:.1f} s wall / "
              f"{cpu_m:.1f} CPU s -> {dur_m / cpu_m:.2f}x per busy core; primitive/mesh "
              f"speed-up {cpu_m / cpu:.2f}x (CPU)")  # fmt: skip
    print(f"projection: 200 demos x {dur:.0f} s on 2 busy cores ~ {200 * cpu / 2 / 60:.1f} min")


if __name__ == "__main__":
    main()
