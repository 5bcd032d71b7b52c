"""The lab's 7-column waypoint format and the Approach trajectory (pivot.md §2.6, §8).

A waypoint file holds whitespace-separated numbers read in groups of seven,
``time x y z roll pitch yaw``: absolute controller time (s) at which the TCP reaches the pose,
the TCP position in the world frame W (m), and OpenHRP rpy (rad), R = Rz(yaw) Ry(pitch) Rx(roll).
No header, no comments; the last line usually has no newline.

The trajectory starts at the TCP pose on Approach entry and blends each segment with
s = (1 - cos(pi tau)) / 2, component-wise in xyz and rpy (no angle wrapping), then holds the
last pose.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

WAYPOINT_COLUMNS = ("time", "x", "y", "z", "roll", "pitch", "yaw")


class WaypointFormatError(ValueError):
    """A defect in a waypoint file; the message is one line naming the file and group."""


def read_waypoints(path: str | os.PathLike) -> np.ndarray:
    """Read a waypoint file into an (n, 7) array (t, x, y, z, roll, pitch, yaw)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except FileNotFoundError:
        raise WaypointFormatError(f"{path}: no such waypoint file") from None
    except UnicodeDecodeError:
        raise WaypointFormatError(f"{path}: not an ASCII text file") from None
    tokens: list[tuple[int, str]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens.extend((lineno, tok) for tok in line.split())
    if not tokens:
        raise WaypointFormatError(f"{path}: empty waypoint file")
    if len(tokens) % 7:
        raise WaypointFormatError(
            f"{path}:{tokens[-1][0]}: {len(tokens)} numbers is not a multiple of 7 "
            "(time x y z roll pitch yaw per waypoint)"
        )
    values = []
    for lineno, tok in tokens:
        try:
            v = float(tok)
        except ValueError:
            raise WaypointFormatError(f"{path}:{lineno}: not a number: {tok!r}") from None
        if not math.isfinite(v):
            raise WaypointFormatError(f"{path}:{lineno}: non-finite value {tok!r}")
        values.append(v)
    wps = np.array(values).reshape(-1, 7)
    check_waypoints(wps, str(path))
    return wps


def check_waypoints(wps: np.ndarray, where: str = "waypoints") -> None:
    if wps.ndim != 2 or wps.shape[1] != 7 or wps.shape[0] == 0:
        raise WaypointFormatError(f"{where}: expected an (n, 7) array, got {wps.shape}")
    t = wps[:, 0]
    if t[0] <= 0 or np.any(np.diff(t) <= 0):
        raise WaypointFormatError(
            f"{where}: waypoint times must be positive and strictly increasing, got {t.tolist()}"
        )


def format_waypoints(wps: Sequence[Sequence[float]]) -> str:
    """Waypoints in the lab's format: tab-separated, one per line, no trailing newline."""
    return "\n".join("\t".join(f"{v:g}" for v in row) for row in wps)


def write_waypoints(path: str | os.PathLike, wps: Sequence[Sequence[float]]) -> None:
    Path(path).write_text(format_waypoints(wps), encoding="ascii")


def rot_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """OpenHRP rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rpy_from_rot(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rot_from_rpy` (pitch in [-pi/2, pi/2])."""
    return np.array(
        [
            math.atan2(R[2, 1], R[2, 2]),
            math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0])),
            math.atan2(R[1, 0], R[0, 0]),
        ]
    )


def rpy_near(R: np.ndarray, reference_rpy: Sequence[float]) -> np.ndarray:
    """The OpenHRP rpy of ``R`` closest to ``reference_rpy`` (rad): of the two equivalent
    triples (r, p, y) and (r + pi, pi - p, y + pi), each angle wrapped to within pi of the
    reference, the nearer one. The trajectory blends rpy component-wise, so a start pose given
    by :func:`rpy_from_rot` near pitch -pi/2 (e.g. a part tilted just past flat: roll and yaw
    near pi) would otherwise swing the tool through half turns on its way to a waypoint."""
    ref = np.asarray(reference_rpy, float).reshape(3)
    r, p, y = rpy_from_rot(np.asarray(R, float))
    best = None
    for cand in (np.array([r, p, y]), np.array([r + math.pi, math.pi - p, y + math.pi])):
        c = ref + (cand - ref + math.pi) % (2 * math.pi) - math.pi
        if best is None or np.linalg.norm(c - ref) < np.linalg.norm(best - ref):
            best = c
    return best


def cosine_blend(tau: float) -> float:
    """s = (1 - cos(pi tau)) / 2 for tau clipped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return 0.5 * (1.0 - math.cos(math.pi * tau))


class ApproachTrajectory:
    """TCP pose target over time from a start pose and 7-column waypoints (``moveRobot``).

    ``sample(t)`` returns (xyz_W m, rpy rad, segment index, blend s of that segment); past the
    last waypoint the final pose is held (segment = n).
    """

    def __init__(self, start_xyz_rpy: Sequence[float], waypoints: np.ndarray, t_start: float = 0.0):
        wps = np.asarray(waypoints, float)
        check_waypoints(wps)
        self.start = np.asarray(start_xyz_rpy, float).reshape(6)
        self.waypoints = wps
        self.t_start = float(t_start)

    @property
    def t_end(self) -> float:
        return float(self.waypoints[-1, 0])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, int, float]:
        prev_t, prev = self.t_start, self.start
        for i, wp in enumerate(self.waypoints):
            if t <= wp[0]:
                span = wp[0] - prev_t
                s = cosine_blend((t - prev_t) / span) if span > 0 else 1.0
                pose = prev + s * (wp[1:] - prev)
                return pose[:3], pose[3:], i, s
            prev_t, prev = wp[0], wp[1:]
        return prev[:3].copy(), prev[3:].copy(), len(self.waypoints), 1.0
