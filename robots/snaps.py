"""Snap hooks as a compliant-joint model: a rigid hook head on a hinge with a torsional spring.

This module is template-independent: a `HookProfile` is the cross-section of one hook (beam,
undercut, lead-in and retention faces, spring), a `HookSite` says where a hook sits on a
part, and a `CatchSpec` what it must get under. The cantilever cover/tray template
(`robots.parts`) places hooks on the long walls; an annular template would place N ring
segments around a round cap with the same profile code (snap-sim.md 3.2: revolute hook with
a force-limited position motor as the spring; prismatic latches behave alike).

Hook frame H (metres): origin at the hinge = the beam root on the beam mid-plane;
+x outward (towards the catch), +y along the hinge axis, +z up (out of the female, against the
insertion direction). A positive hinge angle deflects the head inward (-x).

Collision shapes are boxes only: PyBullet box-box contacts are exact, whereas hulls on child
links are inflated by a fixed 1 mm margin (snap-sim.md 2). An acute crest (retention angle
alpha' > 90 deg - lead-in alpha) cannot be one box, so it is a thin lead-in plate plus a
"land" box whose top face is the retention face (snap-sim.md 4: two boxes, one seam).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robots.urdf_xml import Box

MM = 1e-3


class SnapParameterError(ValueError):
    """An invalid snap/part parameter; the message names the parameter."""


def _require(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise SnapParameterError(f"{name}: {msg}")


def _positive(obj: object, names: tuple[str, ...]) -> None:
    for n in names:
        v = getattr(obj, n)
        _require(isinstance(v, (int, float)) and math.isfinite(v), n, f"must be a finite number, "
                 f"got {v!r}")
        _require(v > 0, n, f"must be > 0, got {v!r}")


@dataclass(frozen=True)
class HookProfile:
    """One snap hook (units in the names; defaults = the measured camera cover, parts.md 4.1/8).

    beam_length_mm: hinge (beam root) to hook crest, along -z.
    beam_thickness_mm / beam_width_mm: beam section (the beam itself has no collision shape).
    undercut_mm: crest protrusion beyond the beam's outer face.
    radial_clearance_mm: beam outer face to the catch land when seated; the head must
        deflect undercut - clearance to pass.
    lead_in_deg / retention_deg: faces measured from the insertion axis (0 = parallel to it);
        retention must lie in [90 - lead_in, 90].
    crest_land_mm: height of the land box above the crest (only for retention > 90 - lead_in).
    joint: "slide" (default) = the head translates radially on a prismatic joint, or
        "hinge" = it rotates about the beam root (revolute). This beam is stubby (l/t = 4.2)
        and most of its 0.61 mm deflection is the tray wall giving way (parts.md 6.2: the beam
        takes 0.21 mm), so the head translates rather than rotates; a root hinge would steepen
        the lead-in by the deflection angle (8 deg) and its lever through the hinge nearly
        vanishes (measured: 4 hinge hooks jam at 150 N). Long slender beams want "hinge".
    stiffness_N_per_mm: effective radial stiffness at the crest, beam and wall in series
        (parts.md 6.2: 13.9); a hinge gets k_theta = k l^2 (parts.md 8.1: 0.246 N m/rad).
    damping_ratio: zeta of the hook spring; c = 2 zeta sqrt(k m_eff). 0.1, not parts.md's 0.3:
        PyBullet applies joint damping explicitly and c dt / m_eff > ~1 makes the hooks
        flutter (measured with 0.3 on a hinge at 1 kHz).
    travel_limit_mm: how far the head can deflect inward (joint limit; hinge: asin(t/l)).
    spring: "explicit" (default) = a joint force -k q - c qdot applied every physics step, or
        "motor" = snap-sim.md's force-limited position motor (target 0, force k |q|), which is
        stable up to omega dt ~ 3 but adds a solver row per hook that costs ~25 us per step in
        contact here (measured: 182 -> 76 us per seated step without the hook motors).
        An explicit spring needs omega dt <= 1 (snap-sim.md 3.2: fine at omega dt 0.86).
    mass_kg: hook mass, inflated for stability (parts.md 8.2; a real hook is 40 mg and cannot
        be integrated at 1 kHz): 20 g gives omega dt = 0.83 with the explicit spring; snap-sim.md
        found the signature unchanged from 3 g to 30 g.
    """

    beam_length_mm: float = 4.2
    beam_thickness_mm: float = 1.0
    beam_width_mm: float = 6.1
    undercut_mm: float = 0.73
    radial_clearance_mm: float = 0.12
    lead_in_deg: float = 48.0
    retention_deg: float = 42.0
    crest_land_mm: float = 0.3
    joint: str = "slide"
    stiffness_N_per_mm: float = 13.9
    damping_ratio: float = 0.1
    travel_limit_mm: float = 1.0
    spring: str = "explicit"
    mass_kg: float = 0.02

    def validate(self) -> None:
        _require(self.joint in ("slide", "hinge"), "joint",
                 f"must be 'slide' or 'hinge', got {self.joint!r}")
        _require(self.spring in ("explicit", "motor"), "spring",
                 f"must be 'explicit' or 'motor', got {self.spring!r}")
        _positive(self, ("beam_length_mm", "beam_thickness_mm", "beam_width_mm", "undercut_mm",
                         "lead_in_deg", "retention_deg", "stiffness_N_per_mm",
                         "travel_limit_mm", "mass_kg"))
        _require(self.radial_clearance_mm >= 0, "radial_clearance_mm",
                 f"must be >= 0, got {self.radial_clearance_mm!r}")
        _require(self.damping_ratio >= 0, "damping_ratio",
                 f"must be >= 0, got {self.damping_ratio!r}")
        _require(self.crest_land_mm >= 0, "crest_land_mm", f"must be >= 0, got "
                 f"{self.crest_land_mm!r}")
        _require(self.lead_in_deg < 80, "lead_in_deg",
                 f"must be < 80 deg (a steeper face cannot be pushed over), got {self.lead_in_deg}")
        _require(self.retention_deg <= 90, "retention_deg",
                 f"must be <= 90 deg, got {self.retention_deg}")
        _require(self.retention_deg >= 90 - self.lead_in_deg - 1e-9, "retention_deg",
                 f"must be >= 90 - lead_in_deg = {90 - self.lead_in_deg:g} deg (a crest sharper "
                 f"than a box corner needs the land variant), got {self.retention_deg}")
        _require(self.undercut_mm > self.radial_clearance_mm, "undercut_mm",
                 f"must exceed radial_clearance_mm ({self.radial_clearance_mm}) or the hook "
                 f"never catches, got {self.undercut_mm}")
        need = self.required_deflection_mm
        can = min(self.travel_limit_mm, 0.999 * self.beam_length_mm)
        _require(need < can, "undercut_mm",
                 f"undercut {self.undercut_mm} mm needs {need:.3g} mm of deflection, but the "
                 f"beam can deflect only travel_limit_mm = {can:.3g} mm")
        if not self.single_box:
            _require(self.crest_land_mm > 0, "crest_land_mm",
                     "must be > 0 when retention_deg > 90 - lead_in_deg")
            t2, _, _, _, xb = self._profile()
            _require(xb - t2 > 0.05 * MM, "crest_land_mm",
                     f"{self.crest_land_mm} mm of land at retention {self.retention_deg} deg "
                     f"leaves no lead-in within the undercut")

    # ---- derived quantities (SI)
    @property
    def required_deflection_mm(self) -> float:
        return self.undercut_mm - self.radial_clearance_mm

    @property
    def joint_axis(self) -> tuple[float, float, float]:
        """Joint axis in the hook frame; + = head deflected inward."""
        return (-1.0, 0.0, 0.0) if self.joint == "slide" else (0.0, 1.0, 0.0)

    @property
    def joint_limit(self) -> float:
        """Upper joint limit (m for a slide, rad for a hinge); the lower limit is 0."""
        if self.joint == "slide":
            return self.travel_limit_mm * MM
        return math.asin(min(self.travel_limit_mm / self.beam_length_mm, 0.999))

    @property
    def spring_constant(self) -> float:
        """N/m (slide) or N m/rad (hinge, k l^2)."""
        k = self.stiffness_N_per_mm * 1e3
        return k if self.joint == "slide" else k * (self.beam_length_mm * MM) ** 2

    def deflection_m(self, q: float) -> float:
        """Inward crest deflection (m) for joint value q."""
        return q if self.joint == "slide" else self.beam_length_mm * MM * math.sin(q)

    def crest_at(self, q: float) -> np.ndarray:
        """Crest position in the hook frame's rest pose for joint value q (m)."""
        c = self.crest_local
        if self.joint == "slide":
            return c - np.array([q, 0.0, 0.0])
        ca, sa = math.cos(q), math.sin(q)
        return np.array([ca * c[0] + sa * c[2], 0.0, -sa * c[0] + ca * c[2]])

    def effective_inertia(self, dt_s: float) -> tuple[float, float]:
        """(m_eff, I_com_yy): the joint-space inertia (kg or kg m^2) and the CoM inertia the
        URDF gets. A hinge gets I_com raised so that omega dt <= 2 (snap-sim.md 0: <= 3)."""
        d2 = float(np.sum(self.com_local[[0, 2]] ** 2))
        i_com = 0.1 * self.mass_kg * d2
        if self.joint == "slide":
            return self.mass_kg, i_com
        i_min = self.spring_constant * dt_s ** 2 / (0.8 if self.spring == "explicit" else 2.0) ** 2
        i_com = max(i_min - self.mass_kg * d2, i_com)
        return i_com + self.mass_kg * d2, i_com

    def omega_dt(self, dt_s: float) -> float:
        return math.sqrt(self.spring_constant / self.effective_inertia(dt_s)[0]) * dt_s

    def damping(self, dt_s: float) -> float:
        """Joint damping c = 2 zeta sqrt(k m_eff) (N s/m or N m s/rad)."""
        return 2 * self.damping_ratio * math.sqrt(self.spring_constant
                                                  * self.effective_inertia(dt_s)[0])

    @property
    def single_box(self) -> bool:
        """True when the head is one box (retention = 90 - lead-in, a 90 deg crest corner)."""
        return abs(self.retention_deg - (90 - self.lead_in_deg)) < 1e-9

    def _profile(self) -> tuple[float, float, float, float, float]:
        """(t/2, crest x, crest z, land height, foot-of-land x) in the hook frame (m).

        Profile from the top: retention face from the crest C inward-up at retention_deg; the
        land face from C down (tilted inward by 90 - retention) over crest_land_mm; the lead-in
        face from the foot of the land B down-inward at lead_in_deg to the tip on the beam face."""
        t2 = self.beam_thickness_mm * MM / 2
        xc = t2 + self.undercut_mm * MM
        zc = -self.beam_length_mm * MM
        land = 0.0 if self.single_box else self.crest_land_mm * MM
        phi = math.radians(90 - self.retention_deg)
        return t2, xc, zc, land, xc - land * math.tan(phi)

    @property
    def lead_height_m(self) -> float:
        """Axial height of the lead-in face (foot of the land to the tip)."""
        t2, _, _, _, xb = self._profile()
        return (xb - t2) / math.tan(math.radians(self.lead_in_deg))

    @property
    def crest_local(self) -> np.ndarray:
        """Crest point (the outermost corner, where the retention face starts), hook frame (m)."""
        _, xc, zc, _, _ = self._profile()
        return np.array([xc, 0.0, zc])

    @property
    def tip_z_m(self) -> float:
        _, _, zc, land, _ = self._profile()
        return zc - land - self.lead_height_m

    @property
    def retention_rise_m(self) -> float:
        """Height of the retention face above the crest where it meets the catch land (the
        crest sprung back by the required deflection): the catch ledge must lie above this or
        the hook cannot spring back fully and pulls the part down (snapscene.py's ret_z)."""
        d = self.required_deflection_mm * MM
        return d / math.tan(math.radians(self.retention_deg))

    @property
    def com_local(self) -> np.ndarray:
        """Hook CoM in the hook frame: the head (m)."""
        t2, xc, zc, land, _ = self._profile()
        return np.array([(t2 + xc) / 2, 0.0, zc - (land + self.lead_height_m) / 2])

    def bayer_strain(self) -> float:
        """Outer-fibre strain of a rigidly rooted beam at the required deflection, Bayer
        eps = y h / (0.67 l^2) (parts.md 5.1); an upper bound for short beams (5.5)."""
        return self.required_deflection_mm * self.beam_thickness_mm / (
            0.67 * self.beam_length_mm ** 2)

    # ---- geometry in the hook frame
    def head_boxes(self) -> list[Box]:
        """Collision boxes of the head, in the hook frame."""
        t2, xc, zc, land, xb = self._profile()
        hw = self.beam_width_mm * MM
        a = math.radians(self.lead_in_deg)
        s = self.lead_height_m
        zb = zc - land
        face_len = math.hypot(xb - t2, s)
        n = np.array([math.cos(a), 0.0, -math.sin(a)])           # lead-in face outward normal
        mid = np.array([(xb + t2) / 2, 0.0, zb - s / 2])           # lead-in face midpoint
        if self.single_box:
            # one box; its top face is the retention face at 90 - lead_in (snap-sim.md 3.1)
            th = max(2.2 * MM, 1.2 * (xc + t2) / math.cos(a))
        else:
            # thin plate: its top face (from B inward-up) must stay inside the land box
            th = min(0.9 * land / math.sin(a), 1.5 * MM)
        boxes = [Box((th, hw, face_len), tuple(mid - n * th / 2), (0.0, a, 0.0))]
        if not self.single_box:
            # land box: top-outer edge at the crest C, rotated by phi = 90 - retention, so that
            # its top face is the retention face and its outer face the crest land
            phi = math.radians(90 - self.retention_deg)
            zhat = np.array([math.sin(phi), 0.0, math.cos(phi)])
            xhat = np.array([math.cos(phi), 0.0, -math.sin(phi)])
            h = land / math.cos(phi)
            depth = xc + t2 + 0.5 * MM
            c2 = np.array([xc, 0.0, zc]) - xhat * depth / 2 - zhat * h / 2
            boxes.append(Box((depth, hw, h), tuple(c2), (0.0, phi, 0.0)))
        return boxes

    def beam_visual(self) -> Box:
        length = self.beam_length_mm * MM
        return Box((self.beam_thickness_mm * MM, self.beam_width_mm * MM, length),
                   (0.0, 0.0, -length / 2))


@dataclass(frozen=True)
class CatchSpec:
    """The catch a hook must get under, in the hook's *seated* frame (hook frame at its nominal
    pose on the female when the parts are mated), metres.

    ledge_z: height of the retention ledge (the crest is under the catch when below it).
    land_x: x of the catch land (the female face the crest slides on); the crest is in the
        pocket when beyond it (x > land_x).
    half_width: lateral (y) half extent of the pocket.
    depth_z: the pocket bottom (crest must be above it).
    """

    ledge_z: float
    land_x: float
    half_width: float
    depth_z: float


@dataclass(frozen=True)
class HookSite:
    """Where a hook sits: name, hinge position in the male frame M (m), yaw of the hook
    frame about Z_M (rad; 0 = outward along +X_M), and its catch."""

    name: str
    xyz: tuple[float, float, float]
    yaw: float
    catch: CatchSpec
