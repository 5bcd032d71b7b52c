"""The simulated HIRO cell as the Pivot Approach sees it (an adapter over ``robots``).

Kinematics come from our HIRO URDF through ``controlbasis`` (right arm only; chest, head and
left arm locked at the authors' posture). The physics world is ``robots``' PyBullet world.
:class:`ArmSnapWorld` is the same cell with another arm's kinematics (any ``controlbasis``
model, e.g. example-robot-data's Panda) holding the hand.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pinocchio as pin

from controlbasis.effector import Effector
from controlbasis.model import RobotModel

RADIAL_CLEARANCE_MM = 0.3
LATERAL_COMPLIANCE = True
SENSOR_FRAME = "r_wrist_ft"
TOOL_FRAME = "r_tool"


@cache
def _arm_model_cached() -> tuple[RobotModel, Effector]:
    from robots.hiro import JOINT_NAMES, Q_INIT, RARM_JOINT_NAMES, hiro_urdf_path

    locked = {n: float(Q_INIT[i]) for i, n in enumerate(JOINT_NAMES) if n not in RARM_JOINT_NAMES}
    model = RobotModel.from_urdf(hiro_urdf_path(), locked_joints=locked)
    return model, Effector(model, list(RARM_JOINT_NAMES), name="RARM")


def hiro_arm_model() -> tuple[RobotModel, Effector]:
    """(model, right-arm effector); one per process, its kinematics reset by each trial."""
    model, arm = _arm_model_cached()
    return model, arm


def seated_tcp_W() -> np.ndarray:
    """Where the TCP (the cover's pivot point) is when the parts are mated: F + TCP in M, m."""
    from robots.hiro import FEMALE_FRAME_IN_WAIST, MALE_PART_IN_RARM_LINK5, TCP_IN_RARM_LINK5

    xyz_m, rpy_m = MALE_PART_IN_RARM_LINK5
    from pivot.waypoints import rot_from_rpy

    R_L5_M = rot_from_rpy(*rpy_m)
    tcp_in_m = R_L5_M.T @ (np.asarray(TCP_IN_RARM_LINK5) - np.asarray(xyz_m))
    return np.asarray(FEMALE_FRAME_IN_WAIST, float) + tcp_in_m


def default_parts():
    """The camera cover and tray of ``robots`` with the hook's radial clearance at 0.3 mm
    instead of 0.12 mm.

    Why: ``robots`` builds every part from boxes, so the hook tip's bottom edge is a sharp
    corner 0.12 mm inside the catch land. Any misalignment of the cover above ~0.1 mm at
    the moment the hooks meet the land (the pivot leaves 0.1-0.3 mm, measured) puts that
    corner on top of the land corner and jams the hook, at any force up to the 60 N limit.
    The real part has rounded edges and an elastic wall; 0.3 mm of clearance restores that
    tolerance (the needed deflection drops from 0.61 to 0.43 mm).
    """
    from robots.parts import CoverTrayParams
    from robots.snaps import HookProfile

    return CoverTrayParams(hook=HookProfile(radial_clearance_mm=RADIAL_CLEARANCE_MM))


class HiroSnapWorld:
    """The trial's view of ``robots.world.SnapWorld``: the right arm commanded by angle, the
    wrist wrench raw (tared, unfiltered: the trial filters it), the ground truth as a dict.

    The world is built on the first :meth:`reset` (with that start posture) and rebuilt in
    place by later resets, so a caller may reuse one across trials.
    """

    sensor_frame = SENSOR_FRAME
    tool_frame = TOOL_FRAME

    #: World settings the Pivot Approach relies on. Soft contacts (snap-sim.md §0: "if
    #: moments matter"): the Rotation -> Snap transition reads My, and hard box contacts
    #: under force control chatter and give spurious moments.
    WORLD_SETTINGS: dict = {"contact_stiffness_N_per_m": 1e6}

    def __init__(self, gui: bool = False, parts: object | None = None,
                 lateral_compliance: bool | None = None, **world_settings):
        self.gui = gui
        if lateral_compliance is None:
            lateral_compliance = LATERAL_COMPLIANCE
        self.lateral_compliance = lateral_compliance
        self.parts = parts if parts is not None else default_parts()
        self.settings = {**self.WORLD_SETTINGS, **world_settings}
        self._w = None

    @property
    def snap_world(self):
        """The underlying ``robots.world.SnapWorld`` (None before the first reset)."""
        return self._w

    def reset(self, seed: int, q_arm_rad: np.ndarray) -> None:
        from robots.hiro import Q_INIT, RARM_INDICES
        from robots.world import SnapWorld, WorldConfig

        q15 = np.array(Q_INIT, float)
        q15[list(RARM_INDICES)] = np.asarray(q_arm_rad, float)
        if self._w is None:
            config = WorldConfig(q_init=q15, gui=self.gui, **self.settings)
            mount = None
            if self.lateral_compliance:
                from robots.parts import HandMount

                mount = HandMount(lateral_compliance=True)
            self._w = SnapWorld(parts=self.parts, config=config, mount=mount)
            if seed != 0:
                self._w.reset(seed)
        else:
            self._w.config.q_init = q15
            self._w.reset(seed)

    def step(self, q_arm_rad: np.ndarray) -> None:
        self._w.step(np.asarray(q_arm_rad, float))

    def wrench_sensor(self) -> np.ndarray:
        """Wrench on the robot in the r_wrist_ft axes about its origin (N, N m), tared."""
        return self._w.wrench_sensor()

    def ground_truth(self) -> dict:
        return self._w.ground_truth().as_dict()

    def approach_waypoints(self, profile) -> np.ndarray:
        """The profile's 7-column waypoints (TCP, world frame of this cell)."""
        return np.asarray(profile.waypoints, float)

    def start_recording(self, path) -> None:
        self._w.start_recording(path, fps=10.0)

    def stop_recording(self):
        return self._w.stop_recording()

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
            self._w = None


class ArmSnapWorld(HiroSnapWorld):
    """The same snap cell with another arm holding the hand: the hand chain of ``robots``
    (wrist compliance, sensor, male part) follows ``model``'s frame ``sensor_frame`` (the hand
    base, the role of HIRO's RARM_LINK5; the sensor frame at rest) from the arm's forward
    kinematics; tray, table, parts, springs, sensor and ground truth are unchanged.

    ``model`` must also define ``tool_frame`` (the TCP) and place its base in the cell's world
    frame W (tray frame F at ``robots.hiro.FEMALE_FRAME_IN_WAIST``). The arm is commanded by
    angle (``arm``'s joints, rad), servoed under ``arm``'s position and velocity limits.

    ``robots.world.SnapWorld`` simulates HIRO's joint vector; the arm's angles ride in its
    first ``arm.size`` slots and its one kinematic method is answered by the arm's model. The
    HIRO body (loaded only for pictures) is not drawn.
    """

    def __init__(self, model: RobotModel, arm: Effector, gui: bool = False,
                 parts: object | None = None, lateral_compliance: bool | None = None,
                 sensor_frame: str = SENSOR_FRAME, tool_frame: str = TOOL_FRAME,
                 **world_settings):
        from robots.hiro import JOINT_NAMES

        if arm.size > len(JOINT_NAMES):
            raise ValueError(f"arm: at most {len(JOINT_NAMES)} joints, got {arm.size}")
        for frame in (sensor_frame, tool_frame):
            model.frame_id(frame)  # raises naming an unknown frame
        super().__init__(gui=gui, parts=parts, lateral_compliance=lateral_compliance,
                         **world_settings)
        self.model, self.arm = model, arm
        self.sensor_frame, self.tool_frame = sensor_frame, tool_frame
        # own kinematics data: the trial's model (and its sensors' update count) stays untouched
        self._fk_data = model.model.createData()
        self._fk_q = np.array(model.q, float)
        self._fk_qidx = np.asarray(arm.q_indices, int)
        self._fk_frame = model.frame_id(sensor_frame)

    def _joint_vector(self, q_arm_rad: np.ndarray, base: np.ndarray) -> np.ndarray:
        q = np.array(base, float)
        q[: self.arm.size] = np.asarray(q_arm_rad, float)
        return q

    def reset(self, seed: int, q_arm_rad: np.ndarray) -> None:
        from robots.hiro import Q_INIT

        q_all = self._joint_vector(q_arm_rad, Q_INIT)
        if self._w is None:
            world_cls, config_cls = _arm_world_classes()
            mount = None
            if self.lateral_compliance:
                from robots.parts import HandMount

                mount = HandMount(lateral_compliance=True)
            config = config_cls(q_init=q_all, gui=self.gui, **self.settings)
            config.arm_limits = (self.arm.position_lower, self.arm.position_upper)
            self._w = world_cls(self, parts=self.parts, config=config, mount=mount)
        self._w.config.q_init = q_all
        self._w.reset(seed)

    def step(self, q_arm_rad: np.ndarray) -> None:
        self._w.step(self._joint_vector(q_arm_rad, self._w.joint_positions()))

    def hand_base_pose(self, q_arm_rad: np.ndarray):
        """Pose (``robots.transforms.Pose``) in W of the hand base at the arm angles, rad."""
        from robots.transforms import Pose

        self._fk_q[self._fk_qidx] = np.asarray(q_arm_rad, float)[: self.arm.size]
        pin.framesForwardKinematics(self.model.model, self._fk_data, self._fk_q)
        M = self._fk_data.oMf[self._fk_frame]
        return Pose(M.rotation.copy(), M.translation.copy())


@cache
def _arm_world_classes():
    """(SnapWorld subclass, WorldConfig subclass) for :class:`ArmSnapWorld` (robots is
    imported lazily, as everywhere in this module)."""
    from robots.hiro import Q_INIT
    from robots.world import SnapWorld, WorldConfig

    class _ArmWorldConfig(WorldConfig):
        arm_limits: tuple[np.ndarray, np.ndarray] | None = None

        def validate(self) -> None:
            # the arm's slots against the arm's limits, everything else as robots checks it
            q = np.asarray(self.q_init, float)
            if self.arm_limits is not None:
                lo, hi = self.arm_limits
                n = len(lo)
                bad = np.where(~np.isfinite(q[:n]) | (q[:n] < lo - 1e-9) | (q[:n] > hi + 1e-9))[0]
                if len(bad):
                    k = int(bad[0])
                    raise ValueError(f"q_init: arm joint {k} = {q[k]:.4g} rad is outside its "
                                     f"limits [{lo[k]:.4g}, {hi[k]:.4g}]")
                self.q_init = np.array(Q_INIT, float)
            try:
                super().validate()
            finally:
                self.q_init = q

    class _ArmSnapWorld(SnapWorld):
        def __init__(self, cell: ArmSnapWorld, **kwargs):
            self._cell = cell
            super().__init__(**kwargs)
            n = cell.arm.size
            self.q_lower[:n] = cell.arm.position_lower
            self.q_upper[:n] = cell.arm.position_upper
            self.v_max[:n] = cell.arm.velocity_limit * self.config.joint_speed_scale

        def _fk_l5(self, q: np.ndarray):
            return self._cell.hand_base_pose(q)

        def _load_robot_body(self) -> None:  # the HIRO body is not this cell's robot
            pass

    return _ArmSnapWorld, _ArmWorldConfig
