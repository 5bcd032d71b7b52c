"""Ground truth of the snap assembly, read from the simulator (never from the F/T signal).

A hook is *engaged* when its crest is under its catch: below the retention ledge, above the
pocket bottom, within the pocket's width, and sprung back past the catch land by more than
half of the deflection it needed (a hook still riding on the land sits exactly at the land).
The assembly is `engaged` when every hook is engaged, the seat gap (height of the cover frame
M above the tray frame F) is below the template's tolerance, and the residual tilt too
(`CoverTrayParams.seat_gap_tolerance_m` / `tilt_tolerance_rad` justify the numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from robots.parts import site_pose_in_m
from robots.snaps import HookSite
from robots.transforms import Pose


@dataclass(frozen=True)
class HookState:
    """One hook: name, joint value (m for a slide, rad for a hinge; + = inward), crest
    deflection (m), crest position in
    the hook's seated frame (m: x outward, y along, z up), engaged flag."""

    name: str
    angle_rad: float
    deflection_m: float
    crest_in_site_m: tuple[float, float, float]
    engaged: bool


@dataclass(frozen=True)
class AssemblyState:
    """Ground truth at one instant (frames: F = tray, M = cover)."""

    hooks: tuple[HookState, ...]
    seat_gap_m: float            # Z_F of the M origin (0 = seated; > 0 above)
    lateral_offset_m: tuple[float, float]   # X_F, Y_F of the M origin
    tilt_rad: float              # angle between Z_M and Z_F
    penetration_m: float         # deepest loaded cover/tray contact (0 if none)
    overlap_m: float             # deepest geometric overlap of any contact point
    in_contact: bool
    seat_tolerance_m: float
    tilt_tolerance_rad: float

    @property
    def hooks_engaged(self) -> int:
        return sum(h.engaged for h in self.hooks)

    @property
    def seated(self) -> bool:
        return self.seat_gap_m < self.seat_tolerance_m and self.tilt_rad < self.tilt_tolerance_rad

    @property
    def engaged(self) -> bool:
        """All hooks under their catches and the cover seated within tolerance."""
        return self.hooks_engaged == len(self.hooks) and self.seated

    def as_dict(self) -> dict:
        return {"engaged": self.engaged, "hooks_engaged": self.hooks_engaged,
                "seat_gap_m": self.seat_gap_m, "tilt_rad": self.tilt_rad,
                "lateral_offset_m": list(self.lateral_offset_m),
                "penetration_m": self.penetration_m, "overlap_m": self.overlap_m,
                "in_contact": self.in_contact,
                "hooks": [{"name": h.name, "angle_rad": h.angle_rad,
                           "deflection_m": h.deflection_m, "engaged": h.engaged}
                          for h in self.hooks]}


LOADED_N = 0.5
"""Normal force above which a contact point counts for `penetration_m`."""


class GroundTruthProbe:
    """Reads the hook and part poses from PyBullet and evaluates the catches."""

    def __init__(self, template, sites: list[HookSite], hand: int, part_link: int,
                 hook_joints: list[int], tray: int, tray_pose_world: Pose, cid: int,
                 seat: int | None = None):
        self.template = template
        self.sites = sites
        self.hand, self.part_link, self.hook_joints = hand, part_link, hook_joints
        self.tray, self.cid = tray, cid
        self.female_bodies = [tray] + ([seat] if seat is not None else [])  # seat support body
        self.F_inv = tray_pose_world.inverse()
        self.site_inv = [site_pose_in_m(s).inverse() for s in sites]
        self.hook = template.hook
        self.crest = template.hook.crest_local
        self.need = template.hook.required_deflection_mm * 1e-3
        self.seat_tol = template.seat_gap_tolerance_m()
        self.tilt_tol = template.tilt_tolerance_rad()

    def measure(self) -> AssemblyState:
        cid = self.cid
        links = [self.part_link] + self.hook_joints
        ls = p.getLinkStates(self.hand, links, computeForwardKinematics=1, physicsClientId=cid)
        M = self.F_inv @ Pose.from_pos_quat(ls[0][4], ls[0][5])
        angles = [s[0] for s in p.getJointStates(self.hand, self.hook_joints,
                                                 physicsClientId=cid)]
        hooks = []
        for site, inv, st, q in zip(self.sites, self.site_inv, ls[1:], angles, strict=True):
            crest_w = Pose.from_pos_quat(st[4], st[5]).apply(self.crest)
            c = inv.apply(self.F_inv.apply(crest_w))
            cat = site.catch
            eng = bool(c[2] < cat.ledge_z and c[2] > cat.depth_z and abs(c[1]) < cat.half_width
                       and c[0] > cat.land_x + 0.5 * self.need)
            hooks.append(HookState(site.name, float(q), float(self.hook.deflection_m(q)),
                                   (float(c[0]), float(c[1]), float(c[2])), eng))
        cps = [cp for body in self.female_bodies
               for cp in p.getContactPoints(self.hand, body, physicsClientId=cid)]
        # penetration: points that carried >= LOADED_N in the last step (the solver is holding
        # them); overlap: also the points that came into overlap during the step's integration
        # and are resolved by the next steps (about one step of travel at an impact,
        # snap-sim.md 4: 0.25 mm at 1 kHz), which carry (almost) no force yet
        pen = max([0.0] + [-cp[8] for cp in cps if cp[9] >= LOADED_N])
        overlap = max([0.0] + [-cp[8] for cp in cps])
        return AssemblyState(tuple(hooks), float(M.p[2]), (float(M.p[0]), float(M.p[1])),
                             float(np.arccos(np.clip(M.R[2, 2], -1.0, 1.0))), float(pen),
                             float(overlap), bool(cps), self.seat_tol, self.tilt_tol)
