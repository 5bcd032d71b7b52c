"""Deviations of the approach target, applied like the authors' failure cases (pivot.md §7).

``dx``, ``dy`` (m, world frame W) shift the Approach target position; ``dyaw`` (rad) rotates
the target orientation about the world vertical through the TCP. As in the original
``moveRobot``: segment 1 (start -> waypoint 1) carries no offset, segment 2 blends the offset
in with the same cosine profile, and the final hold carries the full offset; whenever
dx > 0 the target z is lowered by 5 mm "such that there is contact after moving forward".

Seeded start-pose noise perturbs the initial joint posture (rad, i.i.d. normal), so that
every seed starts the Approach from a slightly different place.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Deviation:
    """An offset of the approach target: position (m, world W) and yaw about W's z (rad)."""

    dx_m: float = 0.0
    dy_m: float = 0.0
    dyaw_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dx_m", "dy_m", "dyaw_rad"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{name}: must be a finite number, got {v!r}")
        if abs(self.dx_m) > 0.1 or abs(self.dy_m) > 0.1:
            raise ValueError(
                f"dx_m/dy_m: offsets above 0.1 m leave the workspace (got {self.dx_m}, "
                f"{self.dy_m})"
            )
        if abs(self.dyaw_rad) > math.pi / 2:
            raise ValueError(f"dyaw_rad: must be within ±pi/2, got {self.dyaw_rad}")

    @property
    def is_zero(self) -> bool:
        return self.dx_m == 0.0 and self.dy_m == 0.0 and self.dyaw_rad == 0.0

    def to_json(self) -> dict[str, float]:
        return asdict(self)

    def position_offset_W(self, lower_z_when_dx_m: float = 0.005) -> np.ndarray:
        """Full target position offset in W (m), including the z drop when dx > 0."""
        dz = -lower_z_when_dx_m if self.dx_m > 0 else 0.0
        return np.array([self.dx_m, self.dy_m, dz])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def apply_deviation(
    p_tcp_W: np.ndarray,
    R_tcp_W: np.ndarray,
    deviation: Deviation,
    blend: float,
    lower_z_when_dx_m: float = 0.005,
) -> tuple[np.ndarray, np.ndarray]:
    """The deviated target (position m in W, rotation W<-TCP) at blend factor 0..1."""
    if not 0.0 <= blend <= 1.0:
        raise ValueError(f"blend: must be within [0, 1], got {blend}")
    p = np.asarray(p_tcp_W, float) + blend * deviation.position_offset_W(lower_z_when_dx_m)
    R = rot_z(blend * deviation.dyaw_rad) @ np.asarray(R_tcp_W, float)
    return p, R


def start_pose_noise(seed: int, n_joints: int, sigma_rad: float) -> np.ndarray:
    """Seeded i.i.d. normal joint offsets (rad) for the start posture."""
    if sigma_rad < 0 or not math.isfinite(sigma_rad):
        raise ValueError(f"sigma_rad: must be finite and >= 0, got {sigma_rad}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    return rng.normal(0.0, sigma_rad, size=n_joints) if sigma_rad > 0 else np.zeros(n_joints)
