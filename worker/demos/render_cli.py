"""Render one scripted episode to an animated GIF (or MP4) and a PNG contact sheet.

    python -m worker.demos.render_cli --seed 3 --out var/render [--size 192] [--format gif|mp4]
        [--cameras cam_front,cam_side] [--distribution train|eval] [--fps 10] [--mesh]
        [--world tight-9N|firm-16N]

Outputs (never committed; default directory ./var/render): episode_<seed>.gif|mp4 with the
chosen cameras side by side at the policy rate, episode_<seed>_sheet.png (8 moments x cameras,
phase names in the margin), episode_<seed>.json (the episode attrs: outcome, lock intervals).
MP4 needs the optional imageio-ffmpeg package; GIF needs only Pillow.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from control.vocab import CAMERA_NAMES, OBS_JOINTS
from control.world import DEFAULT_WORLD, WORLDS, WorldConfig, resolve_world
from worker.data.episode import Episode
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.sim.world import make_env


def render_world(name: str, size: int, cameras: tuple[str, ...], visual: str) -> WorldConfig:
    """The named world rendering `cameras` at size x size with `visual` arm links."""
    fields = {"physics.visual": visual, "cameras.names": cameras, "cameras.width": size,
              "cameras.height": size}  # fmt: skip
    return resolve_world(name, fields)


def record(world: WorldConfig, seed: int, distribution: str) -> Episode:
    env = make_env(world)
    try:
        return Demonstrator(env, ExpertConfig(images=True)).run(seed, distribution)
    finally:
        env.close()


def frames(ep: Episode, cameras: tuple[str, ...]) -> np.ndarray:
    """(T, H, W * n_cameras, 3) uint8: cameras side by side."""
    return np.concatenate([ep.data[c] for c in cameras], axis=2)


def contact_sheet(ep: Episode, cameras: tuple[str, ...], n: int = 8) -> Image.Image:
    T = len(ep.data[OBS_JOINTS])
    idx = np.linspace(0, T - 1, n).round().astype(int)
    h, w = ep.data[cameras[0]].shape[1:3]
    label_w = 110
    sheet = Image.new("RGB", (label_w + w * len(cameras), h * n), "white")
    draw = ImageDraw.Draw(sheet)
    t_stream = ep.stream["t"]
    for r, k in enumerate(idx):
        for c, cam in enumerate(cameras):
            sheet.paste(Image.fromarray(ep.data[cam][k]), (label_w + c * w, r * h))
        tick = min(int(np.searchsorted(t_stream, k / ep.attrs["policy_hz"])), len(t_stream) - 1)
        draw.text((4, r * h + 4), f"t={k / ep.attrs['policy_hz']:.1f}s", fill="black")
        draw.text((4, r * h + 18), str(ep.stream["phase"][tick]), fill="black")
    draw.text((4, h * n - 14), f"outcome {ep.outcome}", fill="black")
    return sheet


def write_video(path: Path, video: np.ndarray, fps: float) -> None:
    if path.suffix == ".gif":
        imgs = [Image.fromarray(f) for f in video]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
        return
    import imageio.v3 as iio  # MP4 through imageio's ffmpeg plugin (optional dependency)

    iio.imwrite(path, video, fps=fps)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--distribution", default="train", choices=("train", "eval"))
    ap.add_argument("--out", type=Path, default=Path("var/render"))
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--format", default="gif", choices=("gif", "mp4"))
    ap.add_argument("--cameras", default="cam_front,cam_side")
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--mesh", action="store_true", help="render the iiwa meshes (slower)")
    ap.add_argument("--world", default=DEFAULT_WORLD, choices=sorted(WORLDS))
    args = ap.parse_args(argv)
    cams = tuple(c for c in args.cameras.split(",") if c)
    unknown = set(cams) - set(CAMERA_NAMES)
    if unknown:
        ap.error(f"unknown cameras {sorted(unknown)}; choose from {CAMERA_NAMES}")
    try:
        world = render_world(args.world, args.size, cams, "mesh" if args.mesh else "primitive")
    except ValueError as err:
        ap.error(str(err))
    ep = record(world, args.seed, args.distribution)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"episode_{args.seed}"
    video = stem.with_suffix(f".{args.format}")
    write_video(video, frames(ep, cams), args.fps)
    sheet = stem.parent / f"{stem.name}_sheet.png"
    contact_sheet(ep, cams).save(sheet)
    stem.with_suffix(".json").write_text(json.dumps(ep.attrs, indent=1))
    result = {"video": str(video), "sheet": str(sheet), "outcome": ep.outcome}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
