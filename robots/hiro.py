"""Our HIRO model: joint table, inertials, frames, initial posture, and the URDF writer.

Every number follows `shared/spec/hiro.md` (section in brackets); the URDF header repeats the
source of each block. Frames (all URDF link frames, SI units, rpy = Rz(yaw) Ry(pitch) Rx(roll)):

- ``WAIST``: the robot base and the world frame W of the simulation (+x forward, +y left,
  +z up) [hiro.md 2]; the WAIST origin is the world origin (project-file override) [2].
- ``RARM_LINK5`` / ``LARM_LINK5``: the wrist-roll links; +x is the wrist-roll axis, pointing
  from the hand towards the wrist [5.1].
- ``r_wrist_ft`` / ``l_wrist_ft``: the wrist force-torque sensor frames, fixed at the
  wrist-roll link origins with the same axes (joints ``RARM_FT_JOINT`` / ``LARM_FT_JOINT``)
  [5.1]. Wrench moments of the world are taken about this point.
- ``r_tool``: the Pivot Approach TCP, ePh = (-0.051, 0.002, -0.0225) m in RARM_LINK5, axes of
  RARM_LINK5 [5.3]. ``l_tool``: the left-arm TCP (0.0715, 0, 0) of the authors' code [5.3].
- ``r_male_part``: the male cover's part frame M, fixed in the right hand at
  xyz (-0.05135, 0.00370, 0.00114), rpy (0, pi/2, 0) in RARM_LINK5 [5.2]; when the parts are
  mated M coincides with the tray frame F.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robots.urdf_xml import Box, Cylinder, Inertial, Joint, Link, robot_xml, write_text_atomic

FRAME_INERTIAL = Inertial(1e-6, (0.0, 0.0, 0.0), (1e-12, 0.0, 0.0, 1e-12, 0.0, 1e-12))

URDF_DIR = Path(__file__).resolve().parent / "urdf"

JOINT_NAMES: tuple[str, ...] = (
    "CHEST_JOINT0", "HEAD_JOINT0", "HEAD_JOINT1",
    "RARM_JOINT0", "RARM_JOINT1", "RARM_JOINT2", "RARM_JOINT3", "RARM_JOINT4", "RARM_JOINT5",
    "LARM_JOINT0", "LARM_JOINT1", "LARM_JOINT2", "LARM_JOINT3", "LARM_JOINT4", "LARM_JOINT5",
)
"""The 15 DoF in the order of the authors' `rs->angle[0..14]` [hiro.md 2]."""
RARM_JOINT_NAMES: tuple[str, ...] = JOINT_NAMES[3:9]
LARM_JOINT_NAMES: tuple[str, ...] = JOINT_NAMES[9:15]
RARM_INDICES: tuple[int, ...] = tuple(range(3, 9))
LARM_INDICES: tuple[int, ...] = tuple(range(9, 15))

BASE_FRAME = "WAIST"
R_WRIST_LINK = "RARM_LINK5"
L_WRIST_LINK = "LARM_LINK5"
R_WRIST_FT_FRAME = "r_wrist_ft"
L_WRIST_FT_FRAME = "l_wrist_ft"
R_TOOL_FRAME = "r_tool"
L_TOOL_FRAME = "l_tool"
R_PART_FRAME = "r_male_part"

RARM_J5_OFFSETS = {
    "sim": (-0.0486, 0.0, -0.092),    # PA main_pivot.wrl: the simulated world [hiro.md 0, 7.3]
    "ikfast": (-0.019, 0.0, -0.080),  # controller/ikfast chain: reproduces R_CartPos.dat [8]
}
TCP_IN_RARM_LINK5 = (-0.051, 0.002, -0.0225)          # ePh [hiro.md 5.3]
TCP_IN_LARM_LINK5 = (0.0715, 0.0, 0.0)                # left-arm ePh of the authors' code [5.3]
MALE_PART_IN_RARM_LINK5 = ((-0.05135, 0.00370, 0.00114), (0.0, math.pi / 2, 0.0))  # [5.2]

FEMALE_FRAME_IN_WAIST = (0.31071, -0.17180, 0.05075)  # frame F, R = I [hiro.md 7.1]
TABLE_TOP_Z = 0.0365                                   # female bottom = table top [7.1]

Q_INIT = np.array([
    0.0, 0.0, 0.0,
    0.0490075, 0.0219193, -2.01088, 0.262299, 0.529812, -0.011542,
    0.0, 0.0, -1.59965, 0.0, 0.0, 0.0,
])
"""Initial posture of the 2016 simulation runs, rad, JOINT_NAMES order [hiro.md 6]."""

ARMATURE = {  # rotorInertia * gear^2, kg m^2 [hiro.md 3.1 notes]; URDF has no tag for it
    "CHEST_JOINT0": 0.1118, "ARM_JOINT0": 0.1118, "ARM_JOINT1": 0.168, "ARM_JOINT2": 0.060,
    "ARM_JOINT3": 0.00374, "ARM_JOINT4": 0.01496, "ARM_JOINT5": 0.00756,
}


@dataclass(frozen=True)
class JointSpec:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float
    effort: float  # placeholder: no source gives HIRO effort limits [hiro.md 3.1 notes]


X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_TILT = 0.261799


def joint_table(rarm_j5: str = "sim") -> list[JointSpec]:
    """The 15 revolute joints of hiro.md 3.1 (origins/axes PA main_pivot.wrl; limits PA for the
    head, NX/NXO elsewhere; velocities NXO uvlimit; efforts NXO placeholders)."""
    if rarm_j5 not in RARM_J5_OFFSETS:
        raise ValueError(f"rarm_j5: unknown RARM_JOINT5 offset {rarm_j5!r}; "
                         f"known: {', '.join(RARM_J5_OFFSETS)}")
    j5 = RARM_J5_OFFSETS[rarm_j5]
    r = [
        ("CHEST_JOINT0", "WAIST", "CHEST_LINK0", (0, 0, 0), 0.0, Z, -2.84489, 2.84489, 1.9199, 100),
        ("HEAD_JOINT0", "CHEST_LINK0", "HEAD_LINK0", (0, 0, 0.4855), 0.0, Z,
         -0.785398, 0.785398, 2.6180, 100),
        ("HEAD_JOINT1", "HEAD_LINK0", "HEAD_LINK1", (0, 0, 0), 0.0, Y,
         -0.523599, 0.785398, 4.3633, 100),
        ("RARM_JOINT0", "CHEST_LINK0", "RARM_LINK0", (0, -0.150, 0.355), _TILT, Z,
         -1.53589, 1.53589, 3.0020, 150),
        ("RARM_JOINT1", "RARM_LINK0", "RARM_LINK1", (0, 0, 0), 0.0, Y,
         -2.44346, 1.04720, 2.3213, 200),
        ("RARM_JOINT2", "RARM_LINK1", "RARM_LINK2", (0, -0.080, -0.250), 0.0, Y,
         -2.75762, 0.0, 3.7525, 100),
        ("RARM_JOINT3", "RARM_LINK2", "RARM_LINK3", (-0.020, 0, 0), 0.0, Z,
         -2.87979, 1.83260, 4.6077, 100),
        ("RARM_JOINT4", "RARM_LINK3", "RARM_LINK4", (0, 0, -0.230), 0.0, Y,
         -1.74533, 1.74533, 3.9095, 100),
        ("RARM_JOINT5", "RARM_LINK4", "RARM_LINK5", j5, 0.0, X, -2.84489, 2.84489, 5.2360, 100),
        ("LARM_JOINT0", "CHEST_LINK0", "LARM_LINK0", (0, 0.150, 0.355), -_TILT, Z,
         -1.53589, 1.53589, 3.0020, 150),
        ("LARM_JOINT1", "LARM_LINK0", "LARM_LINK1", (0, 0, 0), 0.0, Y,
         -2.44346, 1.04720, 2.3213, 200),
        ("LARM_JOINT2", "LARM_LINK1", "LARM_LINK2", (0, 0.080, -0.250), 0.0, Y,
         -2.75762, 0.0, 3.9968, 100),
        ("LARM_JOINT3", "LARM_LINK2", "LARM_LINK3", (-0.020, 0, 0), 0.0, Z,
         -1.83260, 2.87979, 4.6077, 100),
        ("LARM_JOINT4", "LARM_LINK3", "LARM_LINK4", (0, 0, -0.230), 0.0, Y,
         -1.74533, 1.74533, 3.9095, 100),
        ("LARM_JOINT5", "LARM_LINK4", "LARM_LINK5", (-0.019, 0, -0.080), 0.0, X,
         -2.84489, 2.84489, 5.2360, 100),
    ]
    return [JointSpec(n, p, c, tuple(map(float, xyz)), (roll, 0.0, 0.0), ax, lo, hi, v, float(e))
            for (n, p, c, xyz, roll, ax, lo, hi, v, e) in r]


# mass, CoM, (ixx, ixy, ixz, iyy, iyz, izz) about the CoM in link axes [hiro.md 4, PA wrl]
_INERTIALS_RIGHT = {
    "WAIST": (3.11081, (-0.00038809, 0.00000166, 0.16466017),
              (0.0347318, 5.78e-6, -3.341e-5, 0.03474816, 6.3e-7, 0.00438238)),
    "CHEST_LINK0": (6.20761, (-0.00493378, -0.00097682, 0.34405202),
                    (0.06395752, -2.2833e-4, 1.1172e-4, 0.03108451, 6.48e-5, 0.05011067)),
    "HEAD_LINK0": (0.317929, (-0.00002292, 0.00547848, -0.00784016),
                   (2.7682e-4, 3e-8, -3.3e-7, 1.3009e-4, -1.092e-5, 2.0954e-4)),
    "HEAD_LINK1": (0.08085931, (0.00000502, -0.01667768, 0.01631533),
                   (8.07e-5, -3e-8, 0.0, 3.025e-5, -1.277e-5, 6.637e-5)),
    "RARM_LINK0": (1.32626, (-0.00226388, 0.00521383, 0.01560807),
                   (0.00207537, -1.1276e-4, 8.927e-5, 0.00240295, 4.57e-5, 0.00141912)),
    "RARM_LINK1": (1.14898, (-0.00005236, -0.05831338, -0.10706059),
                   (0.01541678, -9.7e-7, 3.52e-6, 0.01471175, -0.00213705, 0.00126575)),
    "RARM_LINK2": (0.57751838, (-0.00002254, -0.00167107, -0.07151163),
                   (0.00143966, 3e-7, 1.2e-6, 0.00141763, 7.596e-5, 1.972e-4)),
    "RARM_LINK3": (0.45741788, (-0.00001788, 0.00395812, -0.20273050),
                   (6.9205e-4, -3e-8, 5.2e-7, 6.8903e-4, 1.915e-5, 1.3509e-4)),
    "RARM_LINK4": (0.41843443, (0.00243131, -0.00379733, -0.05770359),
                   (5.2016e-4, -1.69e-6, 7.9e-6, 5.0569e-4, 5.377e-5, 1.4004e-4)),
    "RARM_LINK5": (1.05156, (-0.04847597, 0.00000320, -0.03889875),
                   (0.00194072, -1.1e-7, -4.2482e-4, 0.00209392, -1.2e-7, 3.5788e-4)),
}


def inertials() -> dict[str, Inertial]:
    """Inertials of every link; LARM = RARM mirrored in y (CoM y, ixy, iyz negated) [hiro.md 4]."""
    out = {}
    for name, (m, com, inertia) in _INERTIALS_RIGHT.items():
        out[name] = Inertial(m, com, inertia)
        if name.startswith("RARM"):
            ixx, ixy, ixz, iyy, iyz, izz = inertia
            out["L" + name[1:]] = Inertial(m, (com[0], -com[1], com[2]),
                                           (ixx, -ixy, ixz, iyy, -iyz, izz))
    return out


def _arm_shapes(side: float) -> dict[str, list]:
    """Primitive geometry of one arm (side = -1 right, +1 left), link frames of hiro.md 3.1."""
    s = side
    return {
        "LINK0": [Cylinder(0.045, 0.09, (0.0, 0.0, 0.0))],
        "LINK1": [Box((0.07, 0.06, 0.30), (0.0, 0.05 * s, -0.12))],
        "LINK2": [Cylinder(0.04, 0.08, (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0))],
        "LINK3": [Box((0.06, 0.06, 0.20), (-0.005, 0.0, -0.13))],
        "LINK4": [Cylinder(0.035, 0.07, (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0)),
                  Box((0.05, 0.05, 0.07), (-0.02, 0.0, -0.05))],
        "LINK5": [Cylinder(0.022, 0.02, (-0.01, 0.0, 0.0), (0.0, math.pi / 2, 0.0))],
    }


# gripper stand-in in RARM_LINK5 (hiro.md 5.2 bbox x -0.051..0, y +-0.040, z -0.0565..0.097),
# kept clear of the male part (x -0.0567..-0.0425) so that the picture shows the part
_GRIPPER = [Box((0.010, 0.024, 0.05), (-0.037, 0.0, 0.03)),
            Box((0.03, 0.03, 0.03), (-0.018, 0.0, 0.04))]

HEADER = """HIRO (Kawada HIRO, 15 DoF: chest yaw, head yaw/pitch, two 6-DoF arms), written for
snapsense by robots/hiro.py from shared/spec/hiro.md. Regenerate with
`python -m robots.hiro`; do not edit by hand.

Sources per block (tags of hiro.md 1):
- joint origins, axes, rpy: PA model/main_pivot.wrl (hiro.md 3.1); RARM_JOINT5 offset
  {j5} ({j5name}: 'sim' = main_pivot.wrl, the simulated world; 'ikfast' = the controller /
  logged chain, hiro.md 3.2, 8).
- position limits: PA main_pivot.wrl for the head; NX HiroNX.urdf / NXO for the rest
  (LARM_JOINT3 mirrored as NXO).
- velocity limits: NXO main.wrl uvlimit.
- effort limits: PLACEHOLDERS (NXO 100 / 150 / 200 N m); no source gives real values.
- inertials: PA main_pivot.wrl (= HIRO-NX VRML), tensors about the CoM in link axes; the
  left arm mirrors the right arm in y (hiro.md 4).
- r_wrist_ft / l_wrist_ft: wrist F/T sensor frames at the wrist-roll link origins, link axes
  (PA main_pivot.wrl ForceSensor lfsensor, hiro.md 5.1).
- r_tool: TCP ePh = (-0.051, 0.002, -0.0225) in RARM_LINK5, eRh = I (PA
  forceSensorPlugin_impl.cpp, PIVOTAPPROACH; hiro.md 5.3). l_tool: (0.0715, 0, 0) (5.3).
- r_male_part: male cover part frame M, xyz (-0.05135, 0.0037, 0.00114) rpy (0, pi/2, 0) in
  RARM_LINK5 (hiro.md 5.2, parts.md 2).
- visual/collision geometry: our own simple primitives (not from any source).
Frame links (r_wrist_ft, r_tool, ...) are frames, not bodies: they carry a 1e-6 kg token
inertial only because PyBullet would otherwise give each of them 1 kg."""


def hiro_urdf_text(rarm_j5: str = "sim") -> str:
    """The URDF document of our HIRO."""
    joints_spec = joint_table(rarm_j5)
    inert = inertials()
    links: list[Link] = [Link("WAIST", inert["WAIST"],
                              [Box((0.20, 0.22, 0.30), (0.0, 0.0, 0.15))],
                              [Box((0.20, 0.22, 0.30), (0.0, 0.0, 0.15))], "white",
                              comment="base = world frame W")]
    body = {
        "CHEST_LINK0": [Box((0.20, 0.26, 0.26), (-0.01, 0.0, 0.30))],
        "HEAD_LINK0": [Cylinder(0.03, 0.05, (0.0, 0.0, -0.02))],
        "HEAD_LINK1": [Box((0.10, 0.14, 0.10), (0.0, 0.0, 0.05))],
    }
    for side, pre in ((-1.0, "RARM_"), (1.0, "LARM_")):
        for k, v in _arm_shapes(side).items():
            body[pre + k] = v
    joints: list[Joint] = []
    for js in joints_spec:
        shapes = body[js.child]
        mat = "dark" if js.child.endswith(("LINK5", "HEAD_LINK1")) else "white"
        links.append(Link(js.child, inert[js.child], list(shapes), list(shapes), mat))
        joints.append(Joint(js.name, "revolute", js.parent, js.child, js.xyz, js.rpy, js.axis,
                            js.lower, js.upper, js.velocity, js.effort))
    links.append(Link(R_WRIST_FT_FRAME, FRAME_INERTIAL, list(_GRIPPER), [], "dark",
                      comment="wrist F/T sensor frame; carries the gripper stand-in (visual)"))
    joints.append(Joint("RARM_FT_JOINT", "fixed", R_WRIST_LINK, R_WRIST_FT_FRAME))
    links.append(Link(L_WRIST_FT_FRAME, FRAME_INERTIAL))
    joints.append(Joint("LARM_FT_JOINT", "fixed", L_WRIST_LINK, L_WRIST_FT_FRAME))
    links.append(Link(R_TOOL_FRAME, FRAME_INERTIAL, comment="Pivot Approach TCP (ePh)"))
    joints.append(Joint("RARM_TOOL_JOINT", "fixed", R_WRIST_FT_FRAME, R_TOOL_FRAME,
                        TCP_IN_RARM_LINK5))
    links.append(Link(L_TOOL_FRAME, FRAME_INERTIAL))
    joints.append(Joint("LARM_TOOL_JOINT", "fixed", L_WRIST_FT_FRAME, L_TOOL_FRAME,
                        TCP_IN_LARM_LINK5))
    links.append(Link(R_PART_FRAME, FRAME_INERTIAL,
                      comment="male cover frame M (coincides with F when mated)"))
    joints.append(Joint("RARM_PART_JOINT", "fixed", R_WRIST_FT_FRAME, R_PART_FRAME,
                        MALE_PART_IN_RARM_LINK5[0], MALE_PART_IN_RARM_LINK5[1]))
    header = HEADER.format(j5=RARM_J5_OFFSETS[rarm_j5], j5name=rarm_j5)
    return robot_xml("hiro", links, joints, header)


def write_hiro_urdf(path: str | Path, rarm_j5: str = "sim") -> Path:
    """Write our HIRO URDF to `path` (atomically) and return the path."""
    return write_text_atomic(path, hiro_urdf_text(rarm_j5))


def hiro_urdf_path(rarm_j5: str = "sim") -> Path:
    """Path of the shipped HIRO URDF (`robots/urdf/hiro.urdf`, or `hiro_ikfast.urdf` for the
    controller chain of hiro.md 8). No meshes: every shape is a primitive."""
    if rarm_j5 not in RARM_J5_OFFSETS:
        raise ValueError(f"rarm_j5: unknown RARM_JOINT5 offset {rarm_j5!r}; "
                         f"known: {', '.join(RARM_J5_OFFSETS)}")
    return URDF_DIR / ("hiro.urdf" if rarm_j5 == "sim" else f"hiro_{rarm_j5}.urdf")


KNOWN_ROBOTS = {"hiro": hiro_urdf_path}


def robot_urdf_path(name: str) -> Path:
    """URDF path of a robot by name; raises ValueError naming the parameter when unknown."""
    key = name.lower() if isinstance(name, str) else name
    if key not in KNOWN_ROBOTS:
        raise ValueError(f"robot: unknown robot name {name!r}; known: {', '.join(KNOWN_ROBOTS)}")
    return KNOWN_ROBOTS[key]()


def pinocchio_configuration(model, q15) -> np.ndarray:
    """A Pinocchio configuration vector from a 15-vector in JOINT_NAMES order (Pinocchio orders
    the joints depth-first, LARM before RARM)."""
    q = np.zeros(model.nq)
    for k, name in enumerate(JOINT_NAMES):
        q[model.joints[model.getJointId(name)].idx_q] = q15[k]
    return q


def joint_limits() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, velocity) arrays in JOINT_NAMES order (rad, rad/s)."""
    t = joint_table()
    return (np.array([j.lower for j in t]), np.array([j.upper for j in t]),
            np.array([j.velocity for j in t]))


if __name__ == "__main__":
    for variant in RARM_J5_OFFSETS:
        print(write_hiro_urdf(hiro_urdf_path(variant), variant))
