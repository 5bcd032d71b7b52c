"""Headless pictures of a `SnapWorld`: PNG snapshots and animated GIF/MP4 recordings, rendered
by PyBullet's software TinyRenderer (no display, no OpenGL)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pybullet as p

from robots import hiro
from robots.urdf_xml import write_atomic

VIEWS = {
    # camera target offset from the tray frame F (m), distance, yaw, pitch (deg)
    "side": ((0.0, 0.0, 0.01), 0.22, 0.0, -12.0),
    "close": ((0.0, 0.0, 0.0), 0.11, 20.0, -15.0),
    "robot": ((-0.15, 0.0, 0.25), 1.3, 40.0, -20.0),
}


def render(world, size: tuple[int, int], view: str = "side") -> np.ndarray:
    """RGB image (H, W, 3, uint8) of the world from a named view (see VIEWS)."""
    if view not in VIEWS:
        raise ValueError(f"view: unknown view {view!r}; known: {', '.join(VIEWS)}")
    off, dist, yaw, pitch = VIEWS[view]
    target = np.asarray(hiro.FEMALE_FRAME_IN_WAIST) + np.asarray(off)
    w, h = size
    vm = p.computeViewMatrixFromYawPitchRoll(list(target), dist, yaw, pitch, 0, 2)
    pm = p.computeProjectionMatrixFOV(45.0, w / h, 0.01, 5.0)
    img = p.getCameraImage(w, h, vm, pm, renderer=p.ER_TINY_RENDERER, shadow=0,
                           lightDirection=[0.6, -0.4, 1.0], physicsClientId=world.cid)
    rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (h, w, 4))
    return rgba[:, :, :3].copy()


def write_png(path: str | Path, image: np.ndarray) -> Path:
    return write_atomic(Path(path), lambda tmp: imageio.imwrite(tmp, image, format="png"))


class Recorder:
    """Collects frames every 1/fps s of simulated time; `close()` writes the animation."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int], view: str):
        if fps <= 0:
            raise ValueError(f"fps: must be > 0, got {fps}")
        self.path, self.fps, self.size, self.view = Path(path), fps, size, view
        self.frames: list[np.ndarray] = []
        self.next_t = 0.0

    def capture(self, world) -> None:
        self.frames.append(render(world, self.size, self.view))
        self.next_t = world.time_s + 1.0 / self.fps

    def due(self, world) -> bool:
        return world.time_s + 1e-9 >= self.next_t

    def close(self) -> Path:
        frames = self.frames
        if self.path.suffix.lower() == ".mp4":
            def write(tmp):
                imageio.mimwrite(tmp, frames, fps=self.fps, format="FFMPEG")
        else:
            def write(tmp):
                imageio.mimwrite(tmp, frames, format="GIF", duration=1.0 / self.fps, loop=0)
        return write_atomic(self.path, write)
