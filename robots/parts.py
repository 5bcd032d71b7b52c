"""Parametric snap parts: the male camera cover (1, 2 or 4 cantilever snaps) and the female
tray with catches, written as URDFs for PyBullet.

Frames (parts.md 2): F = tray frame, origin at the centre of the rim opening in the rim
plane, X_F across the tray towards the far wall (the pivot edge), Y_F along the long axis,
Z_F up out of the opening. M = cover frame, equal to F when the parts are seated; the cover
skirt (seating plane) is Z_M = 0. Parameters are in mm (names say so) unless stated.

What was changed from the real part, and why (snap-sim.md: box-box contacts are exact,
hulls on child links are inflated by 1 mm, seams cost sharpness, contact points cost time):
- every collision shape is a box; the bowed far wall (R 164 mm) is straight, with its outer
  face at the bow's apex X = +22.5, so the pivot edge is a straight line;
- the domed top plate, holes, ribs, bosses, notches and feet are left out (the feet are merged
  into the floor); the cover is a solid shell box above the skirt (nothing reaches inside it);
- the seat is one frictionless support point midway between the two long rims
  (`seat_support_points`, a separate static body built by the world), and the rim and
  end-wall tops are 0.05 mm below it: the kinematic hand already holds the cover in the five
  non-axial degrees of freedom, so a flat, frictional seat (8 rim points) made the split of
  lateral force and moment between hand and seat statically indeterminate: the solver never
  converged (50 of 50 iterations) and the seated Fx, Fy, Mx, My were solver noise (measured
  -1.3..+6.9 N, changing with the iteration count). The point carries only the push along
  the insertion axis: the seated wrench is determinate (lateral force ~0.1 N) and a seated
  step costs less than half of what it did (~10 solver iterations instead of 50). A cover
  tilted by more than ~0.13 deg still lands on the rims (friction 0.3), so the pivot and the
  rim jams work as before, on an edge 0.05 mm lower. `seat_support="rims"` restores the flat
  rim seat;
- the lip is kept (it locates the cover in the rebate and jams on the rim when misaligned),
  made at most rebate width - 0.2 mm thick so that it fits the straightened far rebate, with
  0.1 mm clearance each side;
- each hook is a rigid head on a radial slide with the effective spring k_eff = 13.9 N/mm of
  beam + compliant tray wall (parts.md 6.2; a root hinge, k_theta = k_eff l^2, is available
  as `HookProfile(joint="hinge")`, see its docstring for why it is not the default), and the
  head mass is inflated to 20 g so that the explicit spring is integrable at 1 kHz
  (omega dt = 0.83; parts.md 8.2, snap-sim.md 3.2);
- the head is ONE box: lead-in 48 deg as measured, so its retention face is 90 - 48 = 42 deg
  (78 deg measured, probably 90 by design, parts.md 4.1). A steeper retention face makes the
  crest sharper than a box corner and needs a second box; its seam caught the catch land and
  jammed all four hooks at 0.55 mm deflection (measured: 146 N). The land variant stays
  available (`HookProfile(retention_deg=78)`), not as the default. A 42 deg face is
  separable: the cover is pulled in after the crest (a short negative Fz dip);
- the catch ledge is 3.4 mm below the rim instead of 3.65-3.85 so that the 42 deg retention
  face clears it once the hook has sprung back (otherwise the seated hooks stay loaded
  against the ledge and pull the cover down and sideways: measured 3-4 N lateral, 0.45 N m);
- friction mu = 0.3, the low end of the material range (parts.md 5.6), which matches the
  authors' real insertion forces (parts.md 7, reading 3) and keeps the straight 4-snap push
  of the tests below 100 N.

New snap templates reuse `robots.snaps.HookProfile` / `HookSite` / `CatchSpec` and the
shared writers `male_urdf_text` / `female_urdf_text` / `write_part_urdfs`: a template only
supplies its body boxes, hook sites and catch boxes (see `SnapTemplate`).
`robots.annular.AnnularCapParams` (round cap, continuous ring bead) is the second template;
a torsional snap would be a HookProfile(joint="hinge") site with its own catch boxes.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from robots.hiro import MALE_PART_IN_RARM_LINK5
from robots.snaps import MM, CatchSpec, HookProfile, HookSite, SnapParameterError, _positive
from robots.transforms import Pose
from robots.urdf_xml import Box, Inertial, Joint, Link, Mesh, robot_xml, write_text_atomic


class SnapTemplate(Protocol):
    """What a snap-part template supplies to the shared URDF writers."""

    hook: HookProfile
    friction: float

    def validate(self) -> None: ...
    def male_boxes(self) -> list[Box]: ...
    def male_inertial(self) -> Inertial: ...
    def hook_sites(self) -> list[HookSite]: ...
    def female_boxes(self) -> list[Box]: ...
    def female_collision_boxes(self) -> list[Box]: ...
    def seat_support_points(self) -> list[tuple[float, float, float]]: ...
    def seat_gap_tolerance_m(self) -> float: ...


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> Box:
    """Axis-aligned box from mm bounds (returned in metres)."""
    lo, hi = sorted((x0, x1)), sorted((y0, y1))
    zz = sorted((z0, z1))
    return Box(((lo[1] - lo[0]) * MM, (hi[1] - hi[0]) * MM, (zz[1] - zz[0]) * MM),
               ((lo[0] + lo[1]) / 2 * MM, (hi[0] + hi[1]) / 2 * MM, (zz[0] + zz[1]) / 2 * MM))


@dataclass(frozen=True)
class CoverTrayParams:
    """The 4-snap camera cover and its tray (parts.md 4, 8.3). Defaults = the measured part,
    simplified as listed in the module docstring. X_near < 0 < X_far."""

    snap_count: int = 4
    hook: HookProfile = field(default_factory=HookProfile)
    snap_pitch_mm: float = 32.0            # spacing of the two snaps on a wall (n = 4)
    snap_center_y_mm: float = -2.1
    hinge_z_mm: float = -0.1               # beam root, just below the skirt
    outer_near_x_mm: float = -22.55
    outer_far_x_mm: float = 22.5
    outer_y_mm: tuple[float, float] = (-34.9, 34.9)
    inner_near_x_mm: float = -20.71
    inner_far_x_mm: float = 19.59
    inner_y_mm: tuple[float, float] = (-33.7, 32.8)
    rebate_near_mm: float = 1.2
    rebate_far_mm: float = 0.7
    rebate_depth_mm: float = 1.4
    ledge_below_rim_mm: float = 3.4        # 3.65-3.85 measured; raised for the 42 deg face
    pocket_height_mm: float = 1.7
    pocket_depth_mm: float = 0.9
    pocket_width_mm: float = 6.5
    tray_height_mm: float = 14.24          # rim to the table (feet included)
    floor_thickness_mm: float = 1.4
    cover_height_mm: float = 6.0           # shell box above the skirt
    lip_height_mm: float = 1.3
    lip_thickness_mm: float = 0.8
    lip_clearance_mm: float = 0.1
    lip: bool = True                       # False: no lip (cheaper contacts, no lip jams)
    end_wall_relief_mm: float = 0.05       # end-wall tops below the seat plane
    seat_support: str = "point"            # "point": frictionless seat point, rims relieved;
    #                                        "rims": the cover seats on the two long rims
    rim_relief_mm: float = 0.05            # rim tops below the seat plane ("point" only)
    seat_pad_mm: float = 0.4               # edge of the vertex-up cube that is the seat point
    cover_mass_kg: float = 7.5e-3          # hiro.md 4 (PC/ABS mesh integral)
    cover_com_mm: tuple[float, float, float] = (-0.16, -2.81, 4.38)
    cover_inertia_kgm2: tuple[float, float, float] = (3.58e-6, 1.51e-6, 5.00e-6)
    friction: float = 0.3
    visual_mesh: str | None = None         # optional visual mesh of the cover (M frame, m)

    def validate(self) -> None:
        if self.seat_support not in ("point", "rims"):
            raise SnapParameterError(f"seat_support: must be 'point' or 'rims', got "
                                     f"{self.seat_support!r}")
        if self.snap_count not in (1, 2, 4):
            raise SnapParameterError(f"snap_count: must be 1, 2 or 4, got {self.snap_count!r}")
        self.hook.validate()
        _positive(self, ("snap_pitch_mm", "rebate_near_mm", "rebate_far_mm", "rebate_depth_mm",
                         "ledge_below_rim_mm", "pocket_height_mm", "pocket_depth_mm",
                         "pocket_width_mm", "tray_height_mm", "floor_thickness_mm",
                         "cover_height_mm", "lip_height_mm", "lip_thickness_mm", "cover_mass_kg",
                         "friction", "seat_pad_mm"))
        if self.seat_support == "point" and not 0 < self.rim_relief_mm < self.rebate_depth_mm:
            raise SnapParameterError(f"rim_relief_mm: must be > 0 and below rebate_depth_mm "
                                     f"({self.rebate_depth_mm}), got {self.rim_relief_mm!r}")
        if not (self.outer_near_x_mm < self.inner_near_x_mm < 0 < self.inner_far_x_mm
                < self.outer_far_x_mm):
            raise SnapParameterError("inner_near_x_mm/inner_far_x_mm: walls must satisfy "
                                     "outer_near < inner_near < 0 < inner_far < outer_far")
        h = self.hook
        if self.pocket_depth_mm <= h.required_deflection_mm:
            raise SnapParameterError(
                f"pocket_depth_mm: {self.pocket_depth_mm} must exceed the hook's required "
                f"deflection {h.required_deflection_mm:.3g} mm or the hook cannot spring back")
        if self.pocket_width_mm <= h.beam_width_mm:
            raise SnapParameterError(f"pocket_width_mm: {self.pocket_width_mm} must exceed "
                                     f"hook.beam_width_mm {h.beam_width_mm}")
        crest_z = self.hinge_z_mm - h.beam_length_mm
        if crest_z >= -self.ledge_below_rim_mm:
            raise SnapParameterError(
                f"beam_length_mm: the seated crest (Z {crest_z:.3g} mm) must lie below the "
                f"catch ledge (Z {-self.ledge_below_rim_mm:.3g} mm)")
        ret_z = crest_z + h.retention_rise_m / MM
        if ret_z > -self.ledge_below_rim_mm - 0.1:
            raise SnapParameterError(
                f"ledge_below_rim_mm: the retention face meets the catch land at Z {ret_z:.3g} "
                f"mm, so the ledge must lie at least 0.1 mm above it (ledge_below_rim_mm <= "
                f"{-ret_z - 0.1:.3g}), or the seated hooks stay loaded against it")
        tip_z = self.hinge_z_mm + h.tip_z_m / MM
        if tip_z <= -(self.ledge_below_rim_mm + self.pocket_height_mm):
            raise SnapParameterError(
                f"pocket_height_mm: the seated hook tip (Z {tip_z:.3g} mm) must stay above the "
                f"pocket bottom (Z {-(self.ledge_below_rim_mm + self.pocket_height_mm):.3g} mm)")
        if self.rebate_depth_mm >= self.ledge_below_rim_mm:
            raise SnapParameterError("rebate_depth_mm: must be less than ledge_below_rim_mm")
        if self.lip_height_mm >= self.rebate_depth_mm:
            raise SnapParameterError("lip_height_mm: must be less than rebate_depth_mm (the "
                                     "cover seats on the rim, not on the lip)")
        if self.snap_count == 4:
            half = self.snap_pitch_mm / 2 + self.pocket_width_mm / 2
            lo, hi = self.inner_y_mm
            if not (lo < self.snap_center_y_mm - half and self.snap_center_y_mm + half < hi):
                raise SnapParameterError("snap_pitch_mm: the pockets must fit between the end "
                                         "walls")
        if self.visual_mesh is not None and not os.path.isfile(self.visual_mesh):
            raise FileNotFoundError(f"visual_mesh: mesh file not found: {self.visual_mesh}")

    # ---- hook placement
    def snap_positions_y_mm(self) -> list[tuple[str, float]]:
        c, d = self.snap_center_y_mm, self.snap_pitch_mm / 2
        if self.snap_count == 1:
            return [("near", c)]
        if self.snap_count == 2:
            return [("near", c), ("far", c)]
        return [("near", c + d), ("near", c - d), ("far", c + d), ("far", c - d)]

    def hook_sites(self) -> list[HookSite]:
        h = self.hook
        off = h.radial_clearance_mm + h.beam_thickness_mm / 2
        sites = []
        for k, (side, y) in enumerate(self.snap_positions_y_mm()):
            if side == "near":
                x, yaw = self.inner_near_x_mm + off, math.pi
            else:
                x, yaw = self.inner_far_x_mm - off, 0.0
            catch = CatchSpec(
                ledge_z=(-self.ledge_below_rim_mm - self.hinge_z_mm) * MM,
                land_x=off * MM,
                half_width=self.pocket_width_mm / 2 * MM,
                depth_z=(-self.ledge_below_rim_mm - self.pocket_height_mm - self.hinge_z_mm) * MM)
            tag = "" if self.snap_count < 4 else ("_plus" if y > self.snap_center_y_mm else
                                                   "_minus")
            sites.append(HookSite(f"hook{k}_{side}{tag}", (x * MM, y * MM, self.hinge_z_mm * MM),
                                  yaw, catch))
        return sites

    # ---- male cover
    def male_boxes(self) -> list[Box]:
        y0, y1 = self.outer_y_mm
        boxes = [_box(self.outer_near_x_mm, self.outer_far_x_mm, y0, y1, 0.0, self.cover_height_mm)]
        if not self.lip:
            return boxes
        c, hz = self.lip_clearance_mm, -self.lip_height_mm
        tn = min(self.lip_thickness_mm, self.rebate_near_mm - 2 * c)
        tf = min(self.lip_thickness_mm, self.rebate_far_mm - 2 * c)
        xn0 = self.inner_near_x_mm - self.rebate_near_mm + c       # near lip, outer face
        xf0 = self.inner_far_x_mm + self.rebate_far_mm - c         # far lip, outer face
        iy0, iy1 = self.inner_y_mm
        boxes.append(_box(xn0, xn0 + tn, iy0 + c, iy1 - c, hz, 0.0))
        boxes.append(_box(xf0 - tf, xf0, iy0 + c, iy1 - c, hz, 0.0))
        xa, xb = self.inner_near_x_mm + c, self.inner_far_x_mm - c
        te = self.lip_thickness_mm
        boxes.append(_box(xa, xb, iy0 + c, iy0 + c + te, hz, 0.0))
        boxes.append(_box(xa, xb, iy1 - c - te, iy1 - c, hz, 0.0))
        return boxes

    def male_inertial(self) -> Inertial:
        ix, iy, iz = self.cover_inertia_kgm2
        return Inertial(self.cover_mass_kg, tuple(v * MM for v in self.cover_com_mm),
                        (ix, 0.0, 0.0, iy, 0.0, iz))

    # ---- female tray
    def female_collision_boxes(self) -> list[Box]:
        """The boxes that collide: all of them. (Trimming the parts below the seated hook tips
        to visual-only saved ~5 % of a step but broke a Pivot Approach trial, where tilted
        hooks reach lower; measured at commit 446f34c.)"""
        return self.female_boxes()

    def female_boxes(self) -> list[Box]:
        y0, y1 = self.outer_y_mm
        zf = -self.tray_height_mm + self.floor_thickness_mm     # floor top
        zl = -self.ledge_below_rim_mm
        zr = -self.rebate_depth_mm
        zp = zl - self.pocket_height_mm
        boxes = [_box(self.outer_near_x_mm, self.outer_far_x_mm, y0, y1, -self.tray_height_mm, zf)]
        pockets: dict[str, list[float]] = {"near": [], "far": []}
        for side, y in self.snap_positions_y_mm():
            pockets[side].append(y)
        z_rim = -self.rim_relief_mm if self.seat_support == "point" else 0.0
        for side, x_out, x_in, reb, sgn in (
                ("near", self.outer_near_x_mm, self.inner_near_x_mm, self.rebate_near_mm, -1.0),
                ("far", self.outer_far_x_mm, self.inner_far_x_mm, self.rebate_far_mm, 1.0)):
            boxes.append(_box(x_out, x_in + sgn * reb, y0, y1, zr, z_rim))    # rim
            boxes.append(_box(x_out, x_in, y0, y1, zl, zr))                     # catch land
            x_back = x_in + sgn * self.pocket_depth_mm
            ys = sorted(pockets[side])
            w2 = self.pocket_width_mm / 2
            edges = [y0] + [v for y in ys for v in (y - w2, y + w2)] + [y1]
            for a, b in zip(edges[0::2], edges[1::2], strict=True):             # plain wall
                boxes.append(_box(x_out, x_in, a, b, zf, zl))
            for y in ys:                                                        # pockets
                boxes.append(_box(x_out, x_back, y - w2, y + w2, zp, zl))       # pocket back
                boxes.append(_box(x_out, x_in, y - w2, y + w2, zf, zp))         # below pocket
        iy0, iy1 = self.inner_y_mm
        ze = -self.end_wall_relief_mm
        boxes.append(_box(self.inner_near_x_mm, self.inner_far_x_mm, y0, iy0, zf, ze))
        boxes.append(_box(self.inner_near_x_mm, self.inner_far_x_mm, iy1, y1, zf, ze))
        return boxes

    def seat_support_points(self) -> list[tuple[float, float, float]]:
        """Seat support points in F (m), each a frictionless vertex-up cube of edge
        `seat_pad_mm` whose top vertex lies in the seat plane, on a static body of its own (the
        world builds it; friction is per body in PyBullet). "point": one, midway between the
        two long rims' centre lines, at mid-length (where a flat cover pressed along the tool
        axis puts the resultant of the two rims' equal shares); "rims": none."""
        if self.seat_support != "point":
            return []
        x_near = (self.outer_near_x_mm + self.inner_near_x_mm - self.rebate_near_mm) / 2
        x_far = (self.outer_far_x_mm + self.inner_far_x_mm + self.rebate_far_mm) / 2
        y0, y1 = self.outer_y_mm
        return [((x_near + x_far) / 2 * MM, (y0 + y1) / 2 * MM, 0.0)]

    def seat_gap_tolerance_m(self) -> float:
        """Seated when the gap is below half the free travel left after the snap (from the
        point where the sprung-back retention face clears the ledge to the seat: 0.12 mm
        nominal, 0.1-0.35 mm on the real part, parts.md 4.3): a hook that has passed its
        ledge has the part within that travel, and half of it is 6x the contact slop
        (10 um) that a seated contact sits at."""
        crest_z = self.hinge_z_mm - self.hook.beam_length_mm
        free = (-self.ledge_below_rim_mm) - (crest_z + self.hook.retention_rise_m / MM)
        return 0.5 * free * MM

    def tilt_tolerance_rad(self) -> float:
        """Residual tilt that lifts one long edge by the seat tolerance over the width."""
        width = (self.outer_far_x_mm - self.outer_near_x_mm) * MM
        return math.atan2(self.seat_gap_tolerance_m(), width)


# ---------------------------------------------------------------- shared URDF writers
@dataclass(frozen=True)
class HandMount:
    """The hand chain that carries the male part (snap-sim.md 9.5): a floating hand base
    (held at RARM_LINK5 by a constraint) -> wrist compliance along the tool axis (RARM_LINK5
    +x; the spring is applied by the world) -> flange (its frame is the sensor frame
    r_wrist_ft, = RARM_LINK5 at rest) -> FIXED sensor joint at the mount pose -> the part
    (frame M). PyBullet reports the sensor joint's reaction at the part frame; the world
    moves it to the sensor point. Every extra link in this chain costs solver time on every
    contact row, hence no separate sensor link.

    By default only the tool axis is compliant (the measured recipe). `lateral_compliance`
    adds springs along RARM_LINK5 y and z (WorldConfig.wrist_lateral_stiffness_N_per_m): stable
    and useful for force control in contact, but the parts have no lead-in chamfers on the
    rim, so a sideways shift lands the lip on the rim (measured: a 1-snap straight push
    shifts the cover 0.26 mm and jams). Rotational compliance was tried (explicit springs
    about the sensor point) and went unstable at 1 kHz with the hook joints; not offered."""

    base_mass_kg: float = 1.0
    flange_mass_kg: float = 0.3
    wrist_travel_m: float = 0.02
    lateral_compliance: bool = False   # also compliant along RARM_LINK5 y and z (see below)

    part_in_sensor: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        MALE_PART_IN_RARM_LINK5)


HAND_BASE_LINK = "hand_base"
WRIST_JOINT = "wrist_compliance"      # the axial one (tool axis); with "6dof" also _y.._rz


def wrist_joint_names(mount: HandMount) -> list[str]:
    """Names of the wrist compliance joints, proximal first: the tool axis (RARM_LINK5 +x),
    then, with lateral compliance, +y and +z."""
    if not mount.lateral_compliance:
        return [WRIST_JOINT]
    return [WRIST_JOINT, WRIST_JOINT + "_y", WRIST_JOINT + "_z"]


SENSOR_JOINT = "r_wrist_ft_joint"
SENSOR_FRAME_LINK = "flange"
PART_LINK = "male_part"
TRAY_LINK = "tray"


def _hook_inertial(h: HookProfile, dt_s: float) -> Inertial:
    _, i_com = h.effective_inertia(dt_s)
    return Inertial(h.mass_kg, tuple(h.com_local), (i_com, 0.0, 0.0, i_com, 0.0, 0.1 * i_com))


def male_urdf_text(template: SnapTemplate, mount: HandMount = HandMount(),
                   dt_s: float = 1e-3) -> str:
    """The hand chain + male part + hooks as one floating-base URDF."""
    template.validate()
    h = template.hook
    links = [
        Link(HAND_BASE_LINK, Inertial(mount.base_mass_kg, (0.0, 0.0, 0.0),
                                      (0.01 * mount.base_mass_kg, 0.0, 0.0,
                                       0.01 * mount.base_mass_kg, 0.0, 0.01 * mount.base_mass_kg)),
             comment="held at RARM_LINK5 by the world's constraint"),
    ]
    flange = Link("flange", Inertial(mount.flange_mass_kg, (0.0, 0.0, 0.0),
                                     (3e-3, 0.0, 0.0, 3e-3, 0.0, 3e-3)))
    # intermediate links sit between two explicit springs: their own omega dt must stay < 1
    # (20 kN/m at 1 kHz needs >= 0.02 kg)
    mid = Inertial(0.05, (0.0, 0.0, 0.0), (1e-4, 0.0, 0.0, 1e-4, 0.0, 1e-4))
    names = wrist_joint_names(mount)
    axes = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    joints = []
    parent = HAND_BASE_LINK
    for k, name in enumerate(names):
        child = "flange" if k == len(names) - 1 else f"wrist_link_{k}"
        if child != "flange":
            links.append(Link(child, mid))
        joints.append(Joint(name, "prismatic", parent, child, axis=axes[k],
                            lower=-mount.wrist_travel_m, upper=mount.wrist_travel_m,
                            velocity=1.0, effort=1e4,
                            comment="wrist compliance along RARM_LINK5 " + "xyz"[k]))
        parent = child
    links.append(flange)
    joints += [
        Joint(SENSOR_JOINT, "fixed", "flange", PART_LINK, mount.part_in_sensor[0],
              mount.part_in_sensor[1],
              comment="the F/T sensor joint; flange frame = r_wrist_ft (sensor frame)"),
    ]
    visuals = list(template.male_boxes())
    mesh = getattr(template, "visual_mesh", None)
    if mesh:
        visuals = [Mesh(str(Path(mesh).resolve()))]
    links.append(Link(PART_LINK, template.male_inertial(), visuals, template.male_boxes(),
                      "orange", comment="male part, frame M"))
    for site in template.hook_sites():
        links.append(Link(site.name, _hook_inertial(h, dt_s), [h.beam_visual()] + h.head_boxes(),
                          h.head_boxes(), "blue"))
        kind = "prismatic" if h.joint == "slide" else "revolute"
        joints.append(Joint(site.name + "_joint", kind, PART_LINK, site.name, site.xyz,
                            (0.0, 0.0, site.yaw), h.joint_axis, 0.0, h.joint_limit, 10.0,
                            100.0, comment="+ = head deflected inward"))
    header = ("Male snap part on the HIRO hand chain, generated by robots/parts.py "
              f"(template {type(template).__name__}, {len(template.hook_sites())} hooks).")
    return robot_xml("male_part", links, joints, header)


def female_urdf_text(template: SnapTemplate) -> str:
    """The female part as one static link whose frame is F."""
    template.validate()
    link = Link(TRAY_LINK, Inertial(0.0097, (0.0, 0.0, -0.0096), (5e-6, 0, 0, 2.4e-6, 0, 7e-6)),
                template.female_boxes(), template.female_collision_boxes(), "green",
                comment="female part, frame F")
    header = ("Female snap part, generated by robots/parts.py "
              f"(template {type(template).__name__}); load with useFixedBase=True.")
    return robot_xml("female_part", [link], [], header)


@dataclass(frozen=True)
class PartFiles:
    male_urdf: Path
    female_urdf: Path


def write_part_urdfs(out_dir: str | os.PathLike, template: SnapTemplate,
                     mount: HandMount = HandMount(), dt_s: float = 1e-3) -> PartFiles:
    """Validate the template and write `male_part.urdf` and `female_part.urdf` to `out_dir`
    (each written to a temporary file, then renamed)."""
    male = male_urdf_text(template, mount, dt_s)
    female = female_urdf_text(template)
    out = Path(out_dir)
    return PartFiles(write_text_atomic(out / "male_part.urdf", male),
                     write_text_atomic(out / "female_part.urdf", female))


def site_pose_in_m(site: HookSite) -> Pose:
    return Pose.from_xyz_rpy(site.xyz, (0.0, 0.0, site.yaw))
