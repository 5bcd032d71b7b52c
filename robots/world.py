"""The PyBullet world: HIRO + table + female tray + male cover in the right hand, with a wrist
force-torque sensor and ground truth of the snap engagement.

Units SI (m, rad, N, N m, s). World frame = W = HIRO's WAIST frame (+x forward, +y left,
+z up, hiro.md 2); the WAIST origin is the world origin. The tray frame F sits at
`FEMALE_FRAME_IN_WAIST` = (0.31071, -0.17180, 0.05075) with R = I, on a table whose top is at
z = 0.0365 (hiro.md 7.1).

How the robot is simulated (snap-sim.md 9, measured there): the arm is *kinematic*. Joint
commands (position or velocity) are tracked by an ideal servo limited to the joint
velocity limits and joint ranges; the right wrist-roll link RARM_LINK5 follows the forward
kinematics (Pinocchio on our URDF), and the hand chain is a separate floating body held at
that pose by a moving JOINT_FIXED constraint, updated every physics step. A dynamic arm in
the solve runs at 3-6x real time and biases the snap signature; this configuration
reproduces the reference signature at the highest speed. The HIRO body enters the world only
while a picture is rendered (collisions off, joints from the kinematic state).

Hand chain (robots.parts.HandMount): hand base (= RARM_LINK5) -> wrist compliance along the
tool axis (RARM_LINK5 +x; spring 20 kN/m, zeta 0.3, snap-sim.md 3.5: it stands for the arm's
servo compliance and makes the snap drop and the seated level physical; optional lateral
springs along y, z) -> flange 0.3 kg (its frame = the sensor frame r_wrist_ft) -> FIXED sensor
joint -> male part (frame M) -> hooks. Springs (wrist and hooks) are explicit joint forces
computed every physics step.

Physics: 1 kHz, 50 solver iterations, deterministic overlapping pairs, soft contacts of
1e7 N/m per contact point (hard contacts leave spurious seated moments, snap-sim.md 3.6).
A stiff contact overlaps for about one step of travel at an impact (0.25 mm at 1 kHz) and is
resolved by the next steps; `AssemblyState.penetration_m` counts loaded points only.
Sensor samples at the control rate are the mean over the period's physics steps; the
physics-rate stream of the last period is `wrench_sensor_physics_rate()`.

Speed (benchmarks/sim_speed.py, one core, CPU time): 1.4-1.6x the speed of snap-sim's own
4-hook scene run as a peer in the same process (the former flat rim seat: 0.82x), i.e.
19-24x real time at 1 kHz on the shared dev machine (load average 3-7; 24x with the peer at
its quiet-machine speed); 30-50x with WorldConfig(physics_hz=500, control_hz=100,
solver_iterations=20) and 60 g hooks. The springs run inside PyBullet (pdControlPlugin); the
Python per physics step (pose interpolation, constraint update, sensor read) is ~10 us. The
seat is one frictionless support point (robots/parts.py): with the former flat, frictional
rim seat the seated clamp was statically indeterminate (the kinematic hand constraint locks
the 5 non-axial DoF of the flange/part and the 8 seat contacts with friction resist the same
DoF), so PGS always ran all 50 iterations (remaining residual 1e-3-1e-2, threshold 1e-6),
the seated Fx, Fy, Mx, My were whatever split it stopped at, and a seated step cost ~3.5x a
free-air one. With the point seat the seated solve converges in ~10 iterations (residual
< 1e-7); the contact phase averages ~11 iterations per step, the most (50) while the hooks
slide over the catches.

Wrench sign convention (pivot.md 4.3): the wrench *exerted on the robot* (the sensor's parent
side) by the hand and everything touching it: the environment's contact reaction plus the
tool weight and inertia. Pressing the part down onto the tray gives a positive upward force
(+z_W, about +x_S at the nominal attitude); a freely hanging tool reads its weight pointing
down (removed by the tare). Moments are taken about the sensor point, the origin of
r_wrist_ft (= the RARM_JOINT5 origin when the compliance is at rest), never about the TCP.
`wrench_sensor()` is in the r_wrist_ft axes (= RARM_LINK5 axes); `wrench_world()` is the same
wrench rotated into W, f_W = R f_S, m_W = R m_S (pivot.md 4.2), same point. The tare (at
reset, the mean over the last third of `tare_time_s` at the initial posture) removes the
weight of the part below the sensor (~0.9 N) at that attitude only; when the attitude
changes the weight reappears as a small bias, as on the original (no gravity compensation,
pivot.md 4.4).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as p

from robots import hiro
from robots.ground_truth import AssemblyState, GroundTruthProbe
from robots.parts import (
    PART_LINK,
    SENSOR_JOINT,
    CoverTrayParams,
    HandMount,
    SnapTemplate,
    wrist_joint_names,
    write_part_urdfs,
)
from robots.sensor import WrenchPipeline
from robots.transforms import Pose

_PIVOT_IIR = (0.018299, 0.054897, 0.92681)  # pivot.md 4.5, as coded (first-order)
_PD_FORCE_CAP = 1e9   # N: the plugin clamps its PD force; the springs are unclamped
# The hooks' outward stop sits this far (m, or rad for hinges) beyond their rest position:
# PyBullet adds a joint-limit row to every solve while a joint sits exactly on its limit, and
# a hook at rest on a stop at 0 cost ~10 % of every step (measured, benchmarks/sim_speed.py);
# 10 um of outward travel leaves the signature unchanged (peak, crest drop, click, seated
# level equal to 4 digits)
_HOOK_STOP_CLEARANCE = 1e-5
_RARM = list(hiro.RARM_INDICES)
_ARMS = list(hiro.RARM_INDICES) + list(hiro.LARM_INDICES)


@dataclass
class WorldConfig:
    """Settings of a `SnapWorld` (defaults = snap-sim.md 0/9 recipe)."""

    physics_hz: float = 1000.0
    control_hz: float = 200.0
    solver_iterations: int = 50
    gui: bool = False
    wrist_stiffness_N_per_m: float = 20000.0          # along the tool axis (snap-sim.md 3.5)
    wrist_lateral_stiffness_N_per_m: float = 20000.0  # along RARM_LINK5 y, z (if compliant)
    wrist_damping_ratio: float = 0.3
    contact_stiffness_N_per_m: float | None = 1e7   # soft contacts (N/m per point); None = hard
    contact_damping_ratio: float = 0.3
    constraint_max_force_N: float = 2000.0
    ft_filter: str = "none"                        # "none" | "pivot" (pivot.md 4.5 IIR)
    ft_noise_force_N: float = 0.0                  # uniform noise amplitude, +-N
    ft_noise_moment_Nm: float = 0.0
    tare_time_s: float = 0.15
    joint_speed_scale: float = 1.0                 # x the URDF velocity limits
    q_init: Sequence[float] = field(default_factory=lambda: hiro.Q_INIT.copy())
    render_size: tuple[int, int] = (480, 360)
    contact_breaking_threshold_m: float | None = None   # PyBullet default 0.02 m
    # PGS stops when the residual is below this; 1e-6 instead of PyBullet's 1e-7 is 15 %
    # faster with the same signature (measured: peak 43.635 vs 43.637 N, crest drop equal
    # to 4 digits); 1e-5 lowers the crest drop by 6 %
    solver_residual_threshold: float | None = 1e-6
    table_collision: bool = True

    def validate(self) -> None:
        for name in ("physics_hz", "control_hz", "wrist_stiffness_N_per_m",
                     "constraint_max_force_N", "joint_speed_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"control_hz: physics_hz/control_hz must be a whole number >= 1, "
                             f"got {self.physics_hz}/{self.control_hz}")
        if self.ft_filter not in ("none", "pivot"):
            raise ValueError(f"ft_filter: must be 'none' or 'pivot', got {self.ft_filter!r}")
        if self.contact_stiffness_N_per_m is not None and self.contact_stiffness_N_per_m <= 0:
            raise ValueError("contact_stiffness_N_per_m: must be > 0 or None (hard contacts)")
        if self.ft_noise_force_N < 0 or self.ft_noise_moment_Nm < 0:
            raise ValueError("ft_noise_force_N/ft_noise_moment_Nm: must be >= 0")
        if len(self.q_init) != len(hiro.JOINT_NAMES):
            raise ValueError(f"q_init: needs {len(hiro.JOINT_NAMES)} values (JOINT_NAMES order)")
        q = np.asarray(self.q_init, dtype=float)
        lo, hi, _ = hiro.joint_limits()
        bad = np.where(~np.isfinite(q) | (q < lo - 1e-9) | (q > hi + 1e-9))[0]
        if len(bad):
            k = int(bad[0])
            raise ValueError(f"q_init: {hiro.JOINT_NAMES[k]} = {q[k]:.4g} rad is outside its "
                             f"limits [{lo[k]:.4g}, {hi[k]:.4g}]")


class SnapWorld:
    """HIRO holding the male part over the female tray, stepped at the control rate.

    >>> w = SnapWorld()                 # DIRECT, 1 kHz physics, 200 Hz control
    >>> w.reset(seed=0)                 # rebuild, settle, tare; time_s = 0
    >>> w.step(q_rarm_target_rad)       # one control period (5 ms)
    >>> w.wrench_sensor(), w.wrench_world(), w.ground_truth().engaged

    Parameters: `parts` a snap template (default `CoverTrayParams()`, the 4-snap cover),
    `config` a `WorldConfig`, `robot` the robot name (only "hiro").
    """

    def __init__(self, parts: SnapTemplate | None = None, config: WorldConfig | None = None,
                 robot: str = "hiro", mount: HandMount | None = None):
        self.config = config or WorldConfig()
        self.config.validate()
        self.robot_urdf = hiro.robot_urdf_path(robot)
        self.parts = parts if parts is not None else CoverTrayParams()
        self.mount = mount or HandMount()
        c = self.config
        self.dt = 1.0 / c.physics_hz
        self.n_sub = int(round(c.physics_hz / c.control_hz))
        self.control_period_s = self.n_sub * self.dt
        self._dir = Path(tempfile.mkdtemp(prefix="snapworld_"))
        self.files = write_part_urdfs(self._dir, self.parts, self.mount, self.dt)
        self.model = pin.buildModelFromUrdf(str(self.robot_urdf))
        self.data = self.model.createData()
        self._fid_l5 = self.model.getFrameId(hiro.R_WRIST_LINK)
        self._qidx = np.array([self.model.joints[self.model.getJointId(n)].idx_q
                               for n in hiro.JOINT_NAMES])
        self.q_lower, self.q_upper, vel = hiro.joint_limits()
        self.v_max = vel * c.joint_speed_scale
        self._step_max = self.v_max * self.control_period_s   # largest joint step per period
        self.tray_pose_world = Pose(np.eye(3), hiro.FEMALE_FRAME_IN_WAIST)
        """Pose of the tray frame F in W (R = I)."""
        self.cid: int | None = None
        self._pd_plugin: int | None = None     # pdControlPlugin id on this connection
        self._seed = 0
        try:
            self.reset(0)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ build
    def _connect(self) -> int:
        if self.cid is not None:
            p.resetSimulation(physicsClientId=self.cid)
            return self.cid
        if not self.config.gui:
            return p.connect(p.DIRECT)
        cid = p.connect(p.GUI)
        if cid < 0:
            raise RuntimeError("gui: cannot open the PyBullet GUI (no display?); use gui=False "
                               "and snapshot()/start_recording() for pictures")
        return cid

    def reset(self, seed: int = 0) -> None:
        """Rebuild the scene at the initial posture, settle, tare the sensor; time_s = 0.
        `seed` drives the sensor noise only (the physics is deterministic)."""
        c = self.config
        c.validate()          # the config may have been edited since (e.g. q_init)
        self._seed = int(seed)
        self.cid = cid = self._connect()
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSolverIterations=c.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        if c.solver_residual_threshold is not None:
            p.setPhysicsEngineParameter(solverResidualThreshold=c.solver_residual_threshold,
                                        physicsClientId=cid)
        if c.contact_breaking_threshold_m is not None:
            p.setPhysicsEngineParameter(contactBreakingThreshold=c.contact_breaking_threshold_m,
                                        physicsClientId=cid)
        if c.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        # table (static box), its top at TABLE_TOP_Z
        fx, fy, _ = hiro.FEMALE_FRAME_IN_WAIST
        half = [0.20, 0.35, 0.02]
        tcs = (p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
               if c.table_collision else -1)
        tvs = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.72, 0.58, 0.42, 1],
                                  physicsClientId=cid)
        self.table = p.createMultiBody(0, tcs, tvs, [fx + 0.05, fy + 0.1, hiro.TABLE_TOP_Z - 0.02],
                                       useMaximalCoordinates=True, physicsClientId=cid)
        # static table and tray as maximal-coordinate (rigid) bodies, not 0-DoF multibodies:
        # the same bits, and the seat contact rows are ~8 % cheaper to set up (measured)
        self.tray = p.loadURDF(str(self.files.female_urdf), list(self.tray_pose_world.p),
                               [0, 0, 0, 1], useFixedBase=True, useMaximalCoordinates=True,
                               physicsClientId=cid)
        self.seat = self._build_seat_support()
        # robot (visual only) and kinematic state
        self.q = np.asarray(c.q_init, dtype=float).copy()
        self._check_q(self.q, "q_init")

        self.robot: int | None = None      # loaded only while rendering (see _load_robot_body)
        if c.gui:
            self._load_robot_body()
        # hand chain at RARM_LINK5
        l5 = self._fk_l5(self.q)
        self.hand = p.loadURDF(str(self.files.male_urdf), list(l5.p), list(l5.quat()),
                               physicsClientId=cid)
        names = self._joint_names(self.hand)
        self.wrist_joints = [names[n] for n in wrist_joint_names(self.mount)]
        self.wrist_joint = self.wrist_joints[0]
        self.flange_link = self._link_index(self.hand, "flange")
        self.sensor_joint = names[SENSOR_JOINT]
        self.part_link = self._link_index(self.hand, PART_LINK)
        self.sites = self.parts.hook_sites()
        self.hook_joints = [names[s.name + "_joint"] for s in self.sites]
        nj = p.getNumJoints(self.hand, physicsClientId=cid)
        mu = self.parts.friction
        for j in range(-1, nj):
            p.changeDynamics(self.hand, j, lateralFriction=mu, linearDamping=0.0,
                             angularDamping=0.0, jointDamping=0.0, physicsClientId=cid)
        p.changeDynamics(self.tray, -1, lateralFriction=mu, physicsClientId=cid)
        if self.seat is not None:    # frictionless: it carries only the push (parts.py)
            p.changeDynamics(self.seat, -1, lateralFriction=0.0, physicsClientId=cid)
        if c.contact_stiffness_N_per_m is not None:
            k = c.contact_stiffness_N_per_m
            d = 2.0 * c.contact_damping_ratio * math.sqrt(k)
            for j in range(-1, nj):
                p.changeDynamics(self.hand, j, contactStiffness=k, contactDamping=d,
                                 physicsClientId=cid)
            for body in (self.tray, self.seat):
                if body is not None:
                    p.changeDynamics(body, -1, contactStiffness=k, contactDamping=d,
                                     physicsClientId=cid)
        for j in range(nj):
            p.setJointMotorControl2(self.hand, j, p.VELOCITY_CONTROL, force=0, physicsClientId=cid)
        h = self.parts.hook
        self.k_hook = h.spring_constant
        c_hook = h.damping(self.dt)
        ratio = c_hook * self.dt / h.effective_inertia(self.dt)[0]
        if ratio > 0.5:
            raise ValueError(f"damping_ratio: {h.damping_ratio} gives c dt / m = {ratio:.2f} "
                             f"> 0.5 at dt = {self.dt} s; PyBullet's explicit joint damping "
                             f"would make the hooks flutter")
        limit = 1.0 if h.spring == "explicit" else 3.0
        if h.omega_dt(self.dt) > limit:
            raise ValueError(f"mass_kg: hook omega*dt = {h.omega_dt(self.dt):.2f} > {limit:g} "
                             f"at dt = {self.dt} s for a {h.spring} spring (snap-sim.md 0, 3.2); "
                             f"raise the hook mass")
        self.c_hook = c_hook
        self._explicit = h.spring == "explicit"
        for j in self.hook_joints:
            p.changeDynamics(self.hand, j, jointDamping=0.0 if self._explicit else c_hook,
                             jointLowerLimit=-_HOOK_STOP_CLEARANCE, jointUpperLimit=h.joint_limit,
                             physicsClientId=cid)
        p.enableJointForceTorqueSensor(self.hand, self.sensor_joint, 1, physicsClientId=cid)
        # wrist spring at its static deflection
        self.m_tool = sum(p.getDynamicsInfo(self.hand, j, physicsClientId=cid)[0]
                          for j in range(nj))
        x_axis = l5.R[:, 0]
        q_w = -self.m_tool * 9.81 * x_axis[2] / c.wrist_stiffness_N_per_m
        p.resetJointState(self.hand, self.wrist_joint, q_w, physicsClientId=cid)
        # wrist spring: the distal mass (flange, part, hooks) sets the damping
        m_dist = sum(p.getDynamicsInfo(self.hand, j, physicsClientId=cid)[0]
                     for j in range(self.flange_link, nj))
        ks = [c.wrist_stiffness_N_per_m] + [c.wrist_lateral_stiffness_N_per_m] * (
            len(self.wrist_joints) - 1)
        cs = [2 * c.wrist_damping_ratio * math.sqrt(k * m_dist) for k in ks]
        self.k_wrist, self.c_wrist = ks, cs
        self.con = p.createConstraint(self.hand, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                      list(l5.p), [0, 0, 0, 1], list(l5.quat()),
                                      physicsClientId=cid)
        p.changeConstraint(self.con, maxForce=c.constraint_max_force_N, physicsClientId=cid)
        self._spring_joints = self.wrist_joints + self.hook_joints
        self._con_pose: tuple[list, list] | None = None   # last pose sent to the constraint
        self._pd_springs = self._install_pd_springs()
        self._raw_rows: list = [(0.0,) * 6] * self.n_sub
        # PyBullet reports a joint's reaction moment about the child link's CoM (its inertial
        # frame), in the child link's axes (measured: test_free_hanging_tool_reads_its_weight)
        mount = Pose.from_xyz_rpy(*self.mount.part_in_sensor)
        com_m = np.asarray(p.getDynamicsInfo(self.hand, self.part_link, physicsClientId=cid)[3])
        self._R_sm, self._p_sm = mount.R, mount.apply(com_m)
        self._p_sm_floats = self._p_sm.tolist()
        self._n_hooks = len(self.hook_joints)
        self._l5, self._l5_quat = l5, l5.quat()
        self.probe = GroundTruthProbe(self.parts, self.sites, self.hand, self.part_link,
                                      self.hook_joints, self.tray, self.tray_pose_world, cid,
                                      seat=self.seat)
        self.sensor = WrenchPipeline(
            iir=_PIVOT_IIR if c.ft_filter == "pivot" else None,
            noise_force_N=c.ft_noise_force_N, noise_moment_Nm=c.ft_noise_moment_Nm,
            seed=self._seed)
        # settle and tare at the initial posture
        self._sensor = Pose(l5.R.copy(), l5.p.copy())
        self.time_s = 0.0
        n_tare = max(1, int(round(c.tare_time_s / self.control_period_s)))
        raw = []
        for _ in range(n_tare):
            raw.append(self._advance(self.q, self.q))
        self.sensor.tare(np.mean(raw[2 * n_tare // 3:], axis=0))
        self.sensor.update(raw[-1], self._sensor.R)
        self.time_s = 0.0
        self.steps = 0
        self._gt: AssemblyState | None = None
        self._recorder = None

    def _build_seat_support(self) -> int | None:
        """The template's seat support points (F frame) as vertex-up cubes on one static body
        of their own (frictionless, see parts.py); None if the template has none."""
        pts = self.parts.seat_support_points()
        if not pts:
            return None
        cid, s = self.cid, self.parts.seat_pad_mm * 1e-3
        # a cube standing on a vertex: box-box contact with the cover's face is one exact point
        tip_down = p.getQuaternionFromEuler([math.pi / 4, math.atan(1 / math.sqrt(2)), 0.0])
        h = s * math.sqrt(3) / 2           # centre to vertex
        n = len(pts)
        shape = p.createCollisionShapeArray(
            [p.GEOM_BOX] * n, halfExtents=[[s / 2] * 3] * n,
            collisionFramePositions=[[x, y, z - h] for x, y, z in pts],
            collisionFrameOrientations=[list(tip_down)] * n, physicsClientId=cid)
        return p.createMultiBody(0, shape, -1, list(self.tray_pose_world.p), [0, 0, 0, 1],
                                 useMaximalCoordinates=True, physicsClientId=cid)

    def _install_pd_springs(self) -> bool:
        """Hand the explicit springs (-k q - c qdot) to PyBullet's built-in pdControlPlugin,
        which evaluates them in C++ before every physics step, from the same joint state and
        with the same arithmetic as the Python loop did (same bits, measured). That removes
        the per-step Python read-compute-write of the springs (~25 us of a ~75 us step).
        False (springs stay in Python) if the plugin is unavailable or the hooks are motors."""
        cid = self.cid
        if not self._explicit:
            return False
        if self._pd_plugin is None:
            self._pd_plugin = p.loadPlugin("pdControlPlugin", physicsClientId=cid)
        if self._pd_plugin < 0:
            return False
        nw, nh = len(self.wrist_joints), len(self.hook_joints)
        gains_p = list(self.k_wrist) + [self.k_hook] * nh
        gains_d = list(self.c_wrist) + [self.c_hook] * nh
        p.setJointMotorControlArray(self.hand, self._spring_joints, p.PD_CONTROL,
                                    targetPositions=[0.0] * (nw + nh),
                                    targetVelocities=[0.0] * (nw + nh),
                                    positionGains=gains_p, velocityGains=gains_d,
                                    forces=[_PD_FORCE_CAP] * (nw + nh), physicsClientId=cid)
        return True

    # ------------------------------------------------------------------ helpers
    def _joint_names(self, body: int) -> dict[str, int]:
        return {p.getJointInfo(body, j, physicsClientId=self.cid)[1].decode(): j
                for j in range(p.getNumJoints(body, physicsClientId=self.cid))}

    def _joint_index(self, body: int, names: Sequence[str]) -> list[int]:
        m = self._joint_names(body)
        return [m[n] for n in names]

    def _link_index(self, body: int, link: str) -> int:
        for j in range(p.getNumJoints(body, physicsClientId=self.cid)):
            if p.getJointInfo(body, j, physicsClientId=self.cid)[12].decode() == link:
                return j
        raise KeyError(link)

    def _check_q(self, q: np.ndarray, name: str) -> None:
        if not np.isfinite(q).all():
            raise ValueError(f"{name}: joint values must be finite, got {q}")

    def _pin_q(self, q15: np.ndarray) -> np.ndarray:
        qp = np.zeros(self.model.nq)
        qp[self._qidx] = q15
        return qp

    def _fk_l5(self, q15: np.ndarray) -> Pose:
        pin.forwardKinematics(self.model, self.data, self._pin_q(q15))
        M = pin.updateFramePlacement(self.model, self.data, self._fid_l5)
        return Pose(M.rotation.copy(), M.translation.copy())

    def frame_pose_world(self, frame: str, q: Sequence[float] | None = None) -> Pose:
        """Pose in W of any URDF frame of our HIRO (e.g. hiro.R_TOOL_FRAME, 'r_wrist_ft',
        'r_male_part') at joint vector `q` (default: the current kinematic state)."""
        qq = self.q if q is None else np.asarray(q, dtype=float)
        fid = self.model.getFrameId(frame)
        if fid >= self.model.nframes:
            raise ValueError(f"frame: unknown frame {frame!r}")
        pin.forwardKinematics(self.model, self.data, self._pin_q(qq))
        M = pin.updateFramePlacement(self.model, self.data, fid)
        return Pose(M.rotation.copy(), M.translation.copy())

    def _load_robot_body(self) -> None:
        """Put the HIRO body into the world for pictures: collisions off, joints set from the
        kinematic state. It is kept out of the physics otherwise: a 15-DoF multibody costs
        ~30 % of a step even when nothing touches it (snap-sim.md 9.0 measured 25 %)."""
        cid = self.cid
        if self.robot is None:
            self.robot = p.loadURDF(str(self.robot_urdf), [0, 0, 0], [0, 0, 0, 1],
                                    useFixedBase=True, physicsClientId=cid)
            self._robot_joints = self._joint_index(self.robot, hiro.JOINT_NAMES)
            for j in range(-1, p.getNumJoints(self.robot, physicsClientId=cid)):
                p.setCollisionFilterGroupMask(self.robot, j, 0, 0, physicsClientId=cid)
            for j in range(p.getNumJoints(self.robot, physicsClientId=cid)):
                p.setJointMotorControl2(self.robot, j, p.VELOCITY_CONTROL, force=0,
                                        physicsClientId=cid)
        p.resetJointStatesMultiDof(self.robot, self._robot_joints, [[v] for v in self.q],
                                   physicsClientId=cid)

    def _unload_robot_body(self) -> None:
        if self.robot is not None and not self.config.gui:   # the GUI shows it all the time
            p.removeBody(self.robot, physicsClientId=self.cid)
            self.robot = None

    # ------------------------------------------------------------------ stepping
    def _servo_target(self, q_target: Sequence[float] | None,
                      qd_target: Sequence[float] | None) -> np.ndarray:
        T = self.control_period_s
        if q_target is not None and qd_target is not None:
            raise ValueError("q_target_rad/qd_target_rad_s: give one of them, not both")
        if q_target is not None:
            q_cmd = self._expand(q_target, "q_target_rad")
        elif qd_target is not None:
            q_cmd = self.q + T * self._expand(qd_target, "qd_target_rad_s", base=np.zeros(15))
        else:
            q_cmd = self.q
        # np.clip(x, lo, hi) is minimum(maximum(x, lo), hi), at a fraction of the call cost
        step = np.minimum(np.maximum(q_cmd - self.q, -self._step_max), self._step_max)
        return np.minimum(np.maximum(self.q + step, self.q_lower), self.q_upper)

    def _expand(self, v: Sequence[float], name: str, base: np.ndarray | None = None) -> np.ndarray:
        a = np.asarray(v, dtype=float).ravel()
        self._check_q(a, name)
        out = (self.q if base is None else base).copy()
        if a.size == 6:
            out[_RARM] = a
        elif a.size == 12:
            out[_ARMS] = a
        elif a.size == 15:
            out[:] = a
        else:
            raise ValueError(f"{name}: needs 6 (right arm), 12 (right + left arm) or 15 "
                             f"(JOINT_NAMES) values, got {a.size}")
        return out

    def _advance(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """n_sub physics steps with the arm moving linearly from q0 to q1; returns the mean raw
        sensor wrench (pivot sign, sensor frame) over the period: the sensor's own averaging
        over the control period (a 200 Hz sample of a 1 kHz stream without aliasing)."""
        cid, hand = self.cid, self.hand
        n = self.n_sub
        # forward kinematics once per control period; the 1 kHz poses in between are
        # interpolated (position linear, quaternion nlerp). Joint motion is linear within the
        # period, so the error is ~r dtheta^2 / 8: 3e-9 m at 0.05 rad/s, 3e-5 m at full speed.
        # Plain floats: on 5 x 7 numbers numpy's call overhead costs more than the arithmetic
        # (same operations in the same order as the numpy version, same bits).
        a, qa = self._l5, self._l5_quat
        moving = bool((q0 != q1).any())
        if moving:
            b = self._fk_l5(q1)
            qb = b.quat()
            ax, ay, az, aw = qa
            bx, by, bz, bw = qb
            if ax * bx + ay * by + az * bz + aw * bw < 0:
                bx, by, bz, bw = -bx, -by, -bz, -bw
            dx, dy, dz, dw = bx - ax, by - ay, bz - az, bw - aw
            px, py, pz = a.p.tolist()
            qx, qy, qz = b.p.tolist()
            ex, ey, ez = qx - px, qy - py, qz - pz
            pivots, quats = [], []
            for k in range(1, n + 1):
                t = k / n
                x, y, z, w = ax + dx * t, ay + dy * t, az + dz * t, aw + dw * t
                norm = math.sqrt(x * x + y * y + z * z + w * w)
                quats.append([x / norm, y / norm, z / norm, w / norm])
                pivots.append([px + ex * t, py + ey * t, pz + ez * t])
        else:
            b, qb = a, qa
            pivots = [a.p.tolist()] * n
            quats = [list(qa)] * n
        sensor = self.sensor_joint
        con = self.con
        maxf = self.config.constraint_max_force_N
        raw = []
        if self._pd_springs:    # springs applied by the plugin inside stepSimulation
            step, joint_state, change = p.stepSimulation, p.getJointState, p.changeConstraint
            if not moving and self._con_pose == (pivots[0], quats[0]):
                for _ in range(n):    # an unchanged constraint pose need not be sent again
                    step(physicsClientId=cid)
                    raw.append(joint_state(hand, sensor, physicsClientId=cid)[2])
            else:
                for piv, qu in zip(pivots, quats, strict=True):
                    change(con, jointChildPivot=piv, jointChildFrameOrientation=qu, maxForce=maxf,
                           physicsClientId=cid)
                    step(physicsClientId=cid)
                    raw.append(joint_state(hand, sensor, physicsClientId=cid)[2])
            self._con_pose = (pivots[-1], quats[-1])
        else:
            for i in range(n):
                p.changeConstraint(con, jointChildPivot=pivots[i],
                                   jointChildFrameOrientation=quats[i], maxForce=maxf,
                                   physicsClientId=cid)
                self._python_springs()
                p.stepSimulation(physicsClientId=cid)
                raw.append(p.getJointState(hand, sensor, physicsClientId=cid)[2])
        self._l5, self._l5_quat = b, qb
        fl = p.getLinkState(hand, self.flange_link, computeForwardKinematics=1,
                            physicsClientId=cid)
        self._sensor = Pose.from_pos_quat(fl[4], fl[5])
        self._raw_rows = raw
        # mean over the period: numpy's axis-0 mean adds the rows in order, then divides
        total = list(raw[0])
        for row in raw[1:]:
            total = [x + y for x, y in zip(total, row, strict=True)]
        return self._mean_to_sensor([v / n for v in total])

    def _python_springs(self) -> None:
        """Wrist and hook springs from Python, for one physics step (when the pdControlPlugin is
        unavailable, or the hooks are force-limited position motors)."""
        cid, hand = self.cid, self.hand
        k_w, c_w = self.k_wrist, self.c_wrist
        nw = len(k_w)
        k_h, c_h = self.k_hook, self.c_hook
        st = p.getJointStates(hand, self._spring_joints, physicsClientId=cid)
        fw = [-kw * s[0] - cw * s[1] for kw, cw, s in zip(k_w, c_w, st[:nw], strict=True)]
        if self._explicit:   # wrist and hook springs as joint forces, one call
            p.setJointMotorControlArray(
                hand, self._spring_joints, p.TORQUE_CONTROL,
                forces=fw + [-k_h * s[0] - c_h * s[1] for s in st[nw:]], physicsClientId=cid)
            return
        nh = self._n_hooks
        floor = 1e-5 * k_h * (1e-3 if self.parts.hook.joint == "slide" else 1e-2)
        p.setJointMotorControlArray(hand, self.wrist_joints, p.TORQUE_CONTROL, forces=fw,
                                    physicsClientId=cid)
        p.setJointMotorControlArray(hand, self.hook_joints, p.POSITION_CONTROL,
                                    targetPositions=[0.0] * nh,
                                    forces=[k_h * abs(s[0]) + floor for s in st[nw:]],
                                    positionGains=[1.0] * nh, velocityGains=[0.0] * nh,
                                    physicsClientId=cid)

    def _mean_to_sensor(self, w_m: list[float]) -> np.ndarray:
        """`_to_sensor` of one wrench given as 6 floats: the same operations (numpy for the
        rotations, so the same bits), without the array bookkeeping of the batched version."""
        RT = self._R_sm.T
        w = np.array(w_m)
        f0, f1, f2 = (-(w[:3] @ RT)).tolist()
        m0, m1, m2 = (w[3:] @ RT).tolist()
        p0, p1, p2 = self._p_sm_floats
        return np.array([f0, f1, f2, (p1 * f2 - p2 * f1) - m0, (p2 * f0 - p0 * f2) - m1,
                         (p0 * f1 - p1 * f0) - m2])

    def _to_sensor(self, w_m: np.ndarray) -> np.ndarray:
        """PyBullet reports the reaction about the part's CoM, in M axes, with the opposite sign
        of pivot.md 4.3 (calibrated in test_world.py::test_free_hanging_tool_reads_its_weight);
        move it to the sensor point, in sensor axes: f_S = R f_M, m_S = R m_M + p x f_S.
        Linear, so it applies to a mean as well as to each row."""
        R, pv = self._R_sm, self._p_sm
        w_m = np.asarray(w_m, dtype=float)
        f = -(w_m[..., :3] @ R.T)
        # p x f written out (np.cross costs more than the rest of this function; same bits)
        fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
        out = np.empty(w_m.shape)
        out[..., :3] = f
        out[..., 3] = pv[1] * fz - pv[2] * fy
        out[..., 4] = pv[2] * fx - pv[0] * fz
        out[..., 5] = pv[0] * fy - pv[1] * fx
        out[..., 3:] -= w_m[..., 3:] @ R.T
        return out

    def step(self, q_target_rad: Sequence[float] | None = None, *,
             qd_target_rad_s: Sequence[float] | None = None) -> None:
        """Advance one control period (n_sub physics steps).

        q_target_rad: joint position targets (rad): 6 values = right arm (RARM_JOINT0..5),
            12 = right then left arm, 15 = all in JOINT_NAMES order; joints not given hold.
        qd_target_rad_s: alternatively joint velocity commands (rad/s), same layouts.
        The servo reaches the target within the period unless a velocity limit
        (URDF limit x joint_speed_scale) or a joint range clips it. Nothing given = hold."""
        q1 = self._servo_target(q_target_rad, qd_target_rad_s)
        q0 = self.q
        raw = self._advance(q0, q1)
        self.q = q1
        if not np.isfinite(raw).all():
            raise FloatingPointError(f"simulation diverged at t = {self.time_s:.3f} s")
        self.sensor.update(raw, self._sensor.R)
        self.time_s += self.control_period_s
        self.steps += 1
        self._gt = None
        if self.config.gui:
            self._load_robot_body()
        if self._recorder is not None and self._recorder.due(self):
            self._load_robot_body()
            self._recorder.capture(self)
            self._unload_robot_body()

    # ------------------------------------------------------------------ readings
    def joint_positions(self) -> np.ndarray:
        """Current joint positions (rad), 15 values in hiro.JOINT_NAMES order."""
        return self.q.copy()

    def right_arm_positions(self) -> np.ndarray:
        """RARM_JOINT0..5 (rad)."""
        return self.q[list(hiro.RARM_INDICES)].copy()

    def wrench_sensor(self) -> np.ndarray:
        """(Fx, Fy, Fz, Mx, My, Mz) in N / N m, r_wrist_ft axes, moments about the sensor point;
        tared, optionally filtered and noisy; pivot.md 4.3 sign (reaction on the robot)."""
        return self.sensor.wrench_sensor.copy()

    def wrench_world(self) -> np.ndarray:
        """The same wrench in W axes (f_W = R f_S, m_W = R m_S), about the sensor point."""
        return self.sensor.wrench_world.copy()

    def wrench_sensor_physics_rate(self) -> np.ndarray:
        """The last control period's wrench at every physics step, (n_sub, 6), sensor frame,
        tared, unfiltered and noise-free (for signature analysis at 1 kHz)."""
        return self._to_sensor(np.asarray(self._raw_rows)) - self.sensor.offset

    def sensor_pose_world(self) -> Pose:
        """Pose of the sensor frame r_wrist_ft in W: the flange, i.e. RARM_LINK5 displaced by
        the wrist compliance (< 1 mm, < 1 deg in normal use)."""
        return Pose(self._sensor.R.copy(), self._sensor.p.copy())

    def wrist_link_pose_world(self) -> Pose:
        """Pose of RARM_LINK5 in W from the kinematic arm (no compliance)."""
        return Pose(self._l5.R.copy(), self._l5.p.copy())

    def tcp_pose_world(self) -> Pose:
        """Pose of the TCP (r_tool) in W from the kinematic arm (the commanded joints; the
        wrist compliance is not included: see `part_pose_world` for the simulated part)."""
        return self.frame_pose_world(hiro.R_TOOL_FRAME)

    def ground_truth(self) -> AssemblyState:
        """The assembly state now (hooks, seat gap, tilt, penetration, `engaged`)."""
        if self._gt is None:
            self._gt = self.probe.measure()
        return self._gt

    def part_pose_world(self) -> Pose:
        """Simulated pose of the male part frame M in W (includes the wrist deflection)."""
        st = p.getLinkState(self.hand, self.part_link, computeForwardKinematics=1,
                            physicsClientId=self.cid)
        return Pose.from_pos_quat(st[4], st[5])

    def wrist_deflection(self) -> np.ndarray:
        """Wrist compliance deflection in RARM_LINK5 axes: (x, y, z) in m, then (rx, ry, rz) in
        rad for the "6dof" mount (only x for "axial"); + x = the tool pushed towards the
        wrist."""
        return np.array([s[0] for s in p.getJointStates(self.hand, self.wrist_joints,
                                                         physicsClientId=self.cid)])

    # ------------------------------------------------------------------ pictures
    def snapshot(self, path: str | Path, size: tuple[int, int] | None = None,
                 view: str = "side") -> Path:
        """Write a PNG of the scene (software TinyRenderer; no display needed)."""
        from robots.pictures import render, write_png
        self._load_robot_body()
        try:
            image = render(self, size or self.config.render_size, view)
        finally:
            self._unload_robot_body()
        return write_png(path, image)

    def start_recording(self, path: str | Path, fps: float = 20.0,
                        size: tuple[int, int] | None = None, view: str = "side") -> None:
        """Record an animated GIF (or .mp4 if the name says so) while stepping; finish with
        `stop_recording()`."""
        from robots.pictures import Recorder
        self._recorder = Recorder(Path(path), fps, size or self.config.render_size, view)
        self._load_robot_body()
        self._recorder.capture(self)
        self._unload_robot_body()

    def stop_recording(self) -> Path | None:
        rec, self._recorder = self._recorder, None
        return rec.close() if rec is not None else None

    def close(self) -> None:
        if self.cid is not None:
            try:
                p.disconnect(physicsClientId=self.cid)
            except p.error:
                pass
            self.cid = None
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> SnapWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

