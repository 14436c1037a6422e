"""Example 02: one scripted bimanual pick-and-place episode in PyBullet.

The expert plans from the box pose (pushing it first if it lies far off-centre or rotated),
sends teleop commands (tool targets + elbow angle psi + transform lock + gripper) through the
analytic SEW IK and the transform lock at 100 Hz, and records the episode at 10 Hz.

    .venv/bin/python examples/02_scripted_episode.py [seed]

Render the same episode to a GIF + contact sheet with
    .venv/bin/python -m worker.demos.render_cli --seed <seed> --out var/render
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.demos.expert import Demonstrator, ExpertConfig  # noqa: E402
from worker.sim.cameras import CameraConfig  # noqa: E402
from worker.sim.env import BimanualBoxEnv, EnvConfig  # noqa: E402


def main(seed: int = 0) -> dict:
    # Two small scene cameras keep the example quick; the default records all four.
    cams = CameraConfig(width=64, height=64, names=("cam_front", "cam_side"))
    env = BimanualBoxEnv(EnvConfig(cameras=cams))
    ep = Demonstrator(env, ExpertConfig()).run(seed, distribution="train")
    env.close()
    a = ep.attrs
    b = a["box_start"]
    print(f"box start x={b['x']:+.3f} m, y={b['y']:.3f} m, theta={b['theta']:+.3f} rad; "
          f"pushed: {a['pushed']} {a['push_strokes']}")  # fmt: skip
    print(f"outcome {a['outcome']['outcome']}: {a['outcome']['reason']}")
    print(f"lock intervals (s): {a['lock_intervals']}")
    print(f"commanded relative-pose error while locked: {a['cmd_lock_error_max']['pos']:.1e} m, "
          f"{a['cmd_lock_error_max']['rot']:.1e} rad; simulated: "
          f"{a['meas_lock_error']['pos_max']:.1e} m")  # fmt: skip
    print("recorded at 10 Hz:", {k: v.shape for k, v in ep.data.items()})
    return a


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
