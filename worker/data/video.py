"""MP4 files from (T, H, W, 3) uint8 frames and back, through the ffmpeg that imageio-ffmpeg
ships (no system ffmpeg, no PyAV). Two codecs:

- ``lossless``: H.264 RGB (libx264rgb, ``-qp 0``, rgb24): decodes to the exact bytes that were
  encoded, so a zarr -> MP4 -> zarr round trip is bit-identical. ffmpeg-based readers (PyAV,
  torchcodec, so LeRobot) decode it; browsers do not play it.
- ``h264``: H.264 yuv420p, CRF 18, GOP 2 (libx264): browsers play it; lossy (chroma
  subsampling), see docs/specs/lerobot_v3.md for the measured error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

VideoCodecName = Literal["lossless", "h264"]


@dataclass(frozen=True)
class VideoCodec:
    """ffmpeg settings of one codec choice and what info.json says about it."""

    ffmpeg_codec: str
    pix_fmt: str
    params: tuple[str, ...]
    codec_name: str  # as ffprobe names the stream codec
    lossless: bool


CODECS: dict[str, VideoCodec] = {
    "lossless": VideoCodec(
        "libx264rgb", "rgb24", ("-qp", "0", "-preset", "veryfast", "-g", "2"), "h264", True
    ),
    "h264": VideoCodec(
        "libx264", "yuv420p", ("-crf", "18", "-preset", "veryfast", "-g", "2"), "h264", False
    ),
}


class VideoError(RuntimeError):
    """A video could not be written or read."""


class VideoWriter:
    """Frames appended episode by episode into one MP4, published atomically on `close()`.

    ffmpeg writes to a temporary name in the same folder; `close()` renames it, so a reader
    never sees a half-written file and an abandoned writer leaves only the temporary file.
    """

    def __init__(self, path: Path, width: int, height: int, fps: int, codec: str) -> None:
        import imageio_ffmpeg

        if codec not in CODECS:
            raise VideoError(f"unknown codec {codec!r}; choose one of {sorted(CODECS)}")
        if codec == "h264" and (width % 2 or height % 2):
            raise VideoError(f"h264 (yuv420p) needs even frame sizes, got {width}x{height}")
        spec = CODECS[codec]
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}{self.path.suffix}")
        self.size = (int(width), int(height))
        self.frames = 0
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp),
            self.size,
            pix_fmt_in="rgb24",
            pix_fmt_out=spec.pix_fmt,
            fps=int(fps),
            quality=None,
            codec=spec.ffmpeg_codec,
            macro_block_size=1,
            ffmpeg_log_level="error",
            output_params=[*spec.params, "-movflags", "+faststart"],
        )
        self._gen.send(None)

    def write(self, frames: np.ndarray) -> None:
        frames = np.asarray(frames)
        W, H = self.size
        if frames.dtype != np.uint8 or frames.shape[1:] != (H, W, 3):
            raise VideoError(f"frames must be (T, {H}, {W}, 3) uint8, got {frames.shape}")
        for frame in frames:
            self._gen.send(np.ascontiguousarray(frame).tobytes())
        self.frames += len(frames)

    def bytes_written(self) -> int:
        """Size of the file so far (ffmpeg buffers a little: an estimate for rolling files)."""
        return self._tmp.stat().st_size if self._tmp.exists() else 0

    def close(self) -> Path:
        self._gen.close()
        if self.frames == 0:
            raise VideoError(f"{self.path}: no frames written")
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._gen.close()
        finally:
            self._tmp.unlink(missing_ok=True)


def read_video(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    """All frames of an MP4 as (N, H, W, 3) uint8, and ffmpeg's metadata (size, fps, codec)."""
    import imageio_ffmpeg

    if not Path(path).is_file():
        raise VideoError(f"{path}: no such video")
    try:
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
        meta = gen.__next__()
        W, H = meta["size"]
        frames = [np.frombuffer(b, dtype=np.uint8).reshape(H, W, 3) for b in gen]
    except (RuntimeError, OSError, StopIteration) as exc:
        raise VideoError(f"{path}: cannot decode ({exc})") from exc
    out = np.stack(frames) if frames else np.zeros((0, H, W, 3), dtype=np.uint8)
    return out, meta


def write_video(path: Path, frames: np.ndarray, fps: int, codec: VideoCodecName = "h264") -> Path:
    """One MP4 of `frames` (T, H, W, 3) uint8."""
    T, H, W, _ = np.asarray(frames).shape
    writer = VideoWriter(path, W, H, fps, codec)
    try:
        writer.write(frames)
    except BaseException:
        writer.abort()
        raise
    return writer.close()


def tile(frames: list[np.ndarray]) -> np.ndarray:
    """Cameras side by side, each (T, H, W, 3) with one T; shorter heights padded black."""
    H = max(f.shape[1] for f in frames)
    padded = [np.pad(f, ((0, 0), (0, H - f.shape[1]), (0, 0), (0, 0))) for f in frames]
    return np.concatenate(padded, axis=2)
