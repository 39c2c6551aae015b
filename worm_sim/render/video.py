"""Frames to files: an animated GIF (Pillow), an H.264 MP4 (an ffmpeg executable), a PNG still.

The GIF uses one palette for every frame (fitted to a sample of the frames), without dithering, so a
part of the picture that does not change keeps its exact pixels from frame to frame, and the
file stays small. The MP4 is encoded by the ``ffmpeg`` on ``PATH`` or, failing that, the one
the ``imageio-ffmpeg`` package ships, if installed; with neither, :func:`mp4_encoder` is None.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

#: Frames the GIF's palette is fitted to.
PALETTE_SAMPLES = 8
NO_ENCODER = "no MP4 encoder (no ffmpeg on PATH, and imageio-ffmpeg is not installed)"


def mp4_encoder() -> str | None:
    """Path of an ffmpeg executable, or None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    return imageio_ffmpeg.get_ffmpeg_exe()


def write_gif(frames: Sequence[np.ndarray], path: Path, fps: float) -> None:
    """An animated GIF of ``frames`` (H x W x 3, uint8) at ``fps``, looping."""
    step = max(1, len(frames) // PALETTE_SAMPLES)
    palette = Image.fromarray(np.concatenate(frames[::step], axis=0)).quantize(
        colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE)
              for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps),
                   loop=0, optimize=False, disposal=1)


def write_mp4(frames: Sequence[np.ndarray], path: Path, fps: float, encoder: str) -> None:
    """An H.264 MP4 (yuv420p, which needs even sizes) of ``frames`` at ``fps``, by ``encoder``."""
    height, width = frames[0].shape[:2]
    if width % 2 or height % 2:
        raise ValueError(f"--width/--height: an MP4 needs even sizes, got {width}x{height}")
    command = [encoder, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-", "-an",
               "-vcodec", "libx264", "-pix_fmt", "yuv420p", str(path)]
    with subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as encoder_run:
        for frame in frames:
            encoder_run.stdin.write(np.ascontiguousarray(frame, np.uint8).tobytes())
        _, errors = encoder_run.communicate()
    if encoder_run.returncode != 0:
        raise RuntimeError(f"{encoder} failed (exit {encoder_run.returncode}): "
                           f"{errors.decode(errors='replace').strip()[-500:]}")


def write_png(frame: np.ndarray, path: Path) -> None:
    """One frame as a PNG."""
    Image.fromarray(frame).save(path, optimize=True)
