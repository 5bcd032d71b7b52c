"""Annular snap template: a round cap whose skirt carries a continuous ring bead, snapping into
a round socket with a continuous groove (e.g. a lens cap, a pen cap).

The continuous ring is simulated as `segments` radial ring segments, each a
`robots.snaps.HookProfile` head on a radial slide: the same head, spring and catch code as
the cantilever cover (robots.parts), placed around a circle instead of on two walls. The
female socket is a ring of box segments (land, groove back wall, lower wall) in the same
per-segment frame. Frames as in robots.parts: F at the centre of the socket opening in the
rim plane, Z up; M = F when seated. Parameters in mm unless the name says otherwise.

Simplifications, and why: every collision shape is a box (PyBullet box-box contacts are
exact); the ring's hoop stiffness is lumped into per-segment radial springs that add up to
`ring_stiffness_N_per_mm` (a rigid socket and a flexible cap skirt, Bayer's annular-snap
case with the whole deflection in the skirt); only four rim segments carry the seat (the
others are 0.05 mm lower), which keeps the seat statically determinate and cheap.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from robots.snaps import MM, CatchSpec, HookProfile, HookSite, SnapParameterError, _positive
from robots.urdf_xml import Box, Inertial


def _default_ring_hook() -> HookProfile:
    # a shorter, stiffer bead than the cover's cantilever; the per-segment stiffness is set
    # by AnnularCapParams from ring_stiffness_N_per_mm
    return HookProfile(beam_length_mm=4.0, beam_thickness_mm=1.0, beam_width_mm=5.0,
                       undercut_mm=0.5, radial_clearance_mm=0.1, lead_in_deg=35.0,
                       retention_deg=55.0, mass_kg=5e-3)


@dataclass(frozen=True)
class AnnularCapParams:
    """A round cap (skirt radius at the bead root) in a round socket.

    segments: ring segments (>= 6, a multiple of 2); ring_stiffness_N_per_mm: total radial
    stiffness of the bead ring (sum over segments); socket_wall_mm: socket wall thickness;
    groove_*: the continuous groove (the catch) below the land."""

    hook: HookProfile = field(default_factory=_default_ring_hook)
    segments: int = 12
    skirt_radius_mm: float = 12.0          # beam mid-plane radius of the bead ring
    ring_stiffness_N_per_mm: float = 40.0
    socket_wall_mm: float = 2.0
    land_height_mm: float = 3.5            # rim to groove ledge
    groove_height_mm: float = 1.6
    groove_depth_mm: float = 0.8
    socket_depth_mm: float = 10.0          # rim to the table
    cap_height_mm: float = 5.0
    cap_mass_kg: float = 5e-3
    seat_relief_mm: float = 0.05
    friction: float = 0.3
    hinge_z_mm: float = -0.1
    visual_mesh: str | None = None         # optional visual mesh of the cap (M frame, m)

    def __post_init__(self) -> None:
        if isinstance(self.segments, int) and self.segments > 0:
            k = self.ring_stiffness_N_per_mm / self.segments
            chord = 2 * math.pi * self.skirt_radius_mm / self.segments
            object.__setattr__(self, "hook", _replace(self.hook, stiffness_N_per_mm=k,
                                                      beam_width_mm=0.8 * chord))

    def validate(self) -> None:
        if not isinstance(self.segments, int) or self.segments < 6 or self.segments % 2:
            raise SnapParameterError(f"segments: must be an even integer >= 6, got "
                                     f"{self.segments!r}")
        _positive(self, ("skirt_radius_mm", "ring_stiffness_N_per_mm", "socket_wall_mm",
                         "land_height_mm", "groove_height_mm", "groove_depth_mm",
                         "socket_depth_mm", "cap_height_mm", "cap_mass_kg", "friction"))
        self.hook.validate()
        h = self.hook
        if self.groove_depth_mm <= h.required_deflection_mm:
            raise SnapParameterError(f"groove_depth_mm: {self.groove_depth_mm} must exceed the "
                                     f"bead's required deflection {h.required_deflection_mm:.3g}")
        crest_z = self.hinge_z_mm - h.beam_length_mm
        if crest_z >= -self.land_height_mm:
            raise SnapParameterError("land_height_mm: the seated bead crest must lie below the "
                                     "groove ledge")
        tip_z = self.hinge_z_mm + h.tip_z_m / MM
        if tip_z <= -(self.land_height_mm + self.groove_height_mm):
            raise SnapParameterError("groove_height_mm: the seated bead tip must stay above "
                                     "the groove bottom")
        if self.visual_mesh is not None and not os.path.isfile(self.visual_mesh):
            raise FileNotFoundError(f"visual_mesh: mesh file not found: {self.visual_mesh}")

    # ---- geometry helpers
    @property
    def inner_radius_mm(self) -> float:
        h = self.hook
        return self.skirt_radius_mm + h.beam_thickness_mm / 2 + h.radial_clearance_mm

    @property
    def outer_radius_mm(self) -> float:
        return self.inner_radius_mm + self.socket_wall_mm

    def _angles(self) -> list[float]:
        return [2 * math.pi * k / self.segments for k in range(self.segments)]

    @staticmethod
    def _in_f(phi: float, x0: float, x1: float, w: float, z0: float, z1: float) -> Box:
        """A box given in the segment frame (x radial out, y tangential), in F (metres)."""
        xc, zc = (x0 + x1) / 2, (z0 + z1) / 2
        return Box(((x1 - x0) * MM, w * MM, (z1 - z0) * MM),
                   (xc * math.cos(phi) * MM, xc * math.sin(phi) * MM, zc * MM), (0.0, 0.0, phi))

    # ---- SnapTemplate
    def hook_sites(self) -> list[HookSite]:
        catch = CatchSpec(ledge_z=(-self.land_height_mm - self.hinge_z_mm) * MM,
                          land_x=(self.hook.beam_thickness_mm / 2
                                  + self.hook.radial_clearance_mm) * MM,
                          half_width=math.pi * self.inner_radius_mm / self.segments * MM,
                          depth_z=(-self.land_height_mm - self.groove_height_mm
                                   - self.hinge_z_mm) * MM)
        r = self.skirt_radius_mm * MM
        return [HookSite(f"ring{k}", (r * math.cos(phi), r * math.sin(phi), self.hinge_z_mm * MM),
                         phi, catch) for k, phi in enumerate(self._angles())]

    def male_boxes(self) -> list[Box]:
        ro = self.outer_radius_mm
        return [Box((2 * ro * MM, 2 * ro * MM, self.cap_height_mm * MM),
                    (0.0, 0.0, self.cap_height_mm / 2 * MM))]

    def male_inertial(self) -> Inertial:
        r, hgt, m = self.outer_radius_mm * MM, self.cap_height_mm * MM, self.cap_mass_kg
        ixx = m * (3 * r * r + hgt * hgt) / 12
        return Inertial(m, (0.0, 0.0, hgt / 2), (ixx, 0.0, 0.0, ixx, 0.0, m * r * r / 2))

    def female_boxes(self) -> list[Box]:
        ri, ro = self.inner_radius_mm, self.outer_radius_mm
        w_in = 2 * ri * math.tan(math.pi / self.segments)          # tiles the inner face
        w_out = 2 * ro * math.tan(math.pi / self.segments)
        zl = -self.land_height_mm
        zg = zl - self.groove_height_mm
        zb = -self.socket_depth_mm
        boxes = [Box((2 * ro * MM, 2 * ro * MM, 1.0 * MM), (0.0, 0.0, (zb + 0.5) * MM))]
        seat_every = self.segments // 4 if self.segments % 4 == 0 else self.segments // 2
        for k, phi in enumerate(self._angles()):
            top = 0.0 if k % seat_every == 0 else -self.seat_relief_mm
            boxes.append(self._in_f(phi, ri, ro, w_out, zl, top))                  # land
            boxes.append(self._in_f(phi, ri + self.groove_depth_mm, ro, w_out, zg, zl))  # groove
            boxes.append(self._in_f(phi, ri, ro, w_in, zb + 1.0, zg))              # lower wall
        return boxes

    def female_collision_boxes(self) -> list[Box]:
        z_cut = (self.hinge_z_mm + self.hook.tip_z_m / MM) - 1.0
        out = []
        for b in self.female_boxes():
            top = b.xyz[2] + b.size[2] / 2
            bot = b.xyz[2] - b.size[2] / 2
            if top <= z_cut * MM + 1e-12:
                continue
            if bot < z_cut * MM:
                bot = z_cut * MM
                b = Box((b.size[0], b.size[1], top - bot), (b.xyz[0], b.xyz[1], (top + bot) / 2),
                        b.rpy)
            out.append(b)
        return out

    def seat_support_points(self) -> list[tuple[float, float, float]]:
        """None: the cap seats on its four raised land segments."""
        return []

    def seat_gap_tolerance_m(self) -> float:
        """Half the free travel left after the bead passes the groove ledge (see
        CoverTrayParams.seat_gap_tolerance_m for the reasoning)."""
        crest_z = self.hinge_z_mm - self.hook.beam_length_mm
        return 0.5 * ((-self.land_height_mm) - crest_z) * MM

    def tilt_tolerance_rad(self) -> float:
        return math.atan2(self.seat_gap_tolerance_m(), 2 * self.outer_radius_mm * MM)



def _replace(h: HookProfile, **kw) -> HookProfile:
    import dataclasses
    return dataclasses.replace(h, **kw)
