"""Named parameter profiles of the Pivot Approach: every number of pivot.md in one place.

Two profiles:

* ``paper`` (default) — the seed paper §III-A and code-2012 (pivot.md §5): f_ref = {10, 0,
  0.25} N, m_ref = {0, 20, 0} N m in the sensor frame S, Approach -> Rotation on Fx > 9 N,
  Rotation -> Snap on My > 0.60 N m, a true 2nd-order Butterworth filter (9.5 Hz at 200 Hz).
* ``code-2016`` — the SIMULATION numbers of the authors' master HEAD (pivot.md §5 "code-2016
  SIM"): f_ref,z = -4 N and m_ref,y = 60 N m in Rotation, joint-angle transitions, the
  as-coded first-order filter (2.42 Hz), the Insertion and SubInsertion references.

Where our physics (PyBullet, our URDF and parts, a compliant wrist) needs other numbers, the
profile field says so in ``deviations_from_source`` with the reason; the behaviour stays the
paper's: force/moment-driven pivoting, then the snap.

Units: N, N m, rad, s, m. Wrench references are in the sensor frame S (the RARM_JOINT5 link
frame, pivot.md §2.2): x_S ≈ up, z_S ≈ backward at the nominal attitude.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Waypoint = tuple[float, float, float, float, float, float, float]  # t x y z roll pitch yaw

# pivot.md §8: data/PivotApproach/HIRO/sideApproachState1.dat (code-2016, the one run).
SIDE_APPROACH_WAYPOINTS_2016: tuple[Waypoint, ...] = (
    (2.51, 0.326, -0.1726, 0.536, 0.000, -1.3281, 0.000),
    (4.50, 0.331, -0.1726, 0.531, 0.000, -1.3781, 0.000),
)

# Our cell (robots: HIRO URDF with the simulated J5 offset, tray frame F at W (0.31071,
# -0.17180, 0.05075), hiro.md §7.1): the seated TCP, i.e. the cover's pivot point on the far
# bottom edge, is at W (0.33435, -0.1735, 0.0511). The authors' waypoints are in their
# controller frame (ikfast chain, WAIST at z = 0.45) and do not transfer; relative to the
# tray they end (their first contact, hiro.md §7.3) 0.8 mm from the seated TCP, coming 5 mm
# forward and 5 mm down over segment 2 with the same pitches. We keep times, pitches and the
# segment-2 motion, and put waypoint 2 on the seated TCP, 1 mm low so that the wrist spring
# builds the contact force that ends the Approach (Fx > 9 N).
CELL_WAYPOINTS: tuple[Waypoint, ...] = (
    (2.51, 0.32935, -0.1735, 0.0551, 0.000, -1.3281, 0.000),
    (4.50, 0.33435, -0.1735, 0.0501, 0.000, -1.3781, 0.000),
)

# pivot.md Appendix / hiro.md §6: RARM_JOINT0..5 at t = 0 in the authors' simulation.
INITIAL_POSTURE_SIM: tuple[float, ...] = (
    0.0490074648916289,
    0.021919274442720637,
    -2.0108816089530137,
    0.262299,
    0.5298115503218156,
    -0.011541986508434847,
)

# pivot.md §4.5: intended Butterworth butter(2, 0.095) and the as-coded first-order recursion.
BUTTER2_9HZ5 = ((0.018299, 0.036598, 0.018299), (1.0, -1.58255, 0.65574))
AS_CODED_1ST_ORDER = ((0.018299, 0.054897), (1.0, -0.92681))


@dataclass(frozen=True)
class StateGains:
    """References and gains of one force/moment state (pivot.md §2.3-2.5, §5).

    ``f_ref_S_N`` / ``m_ref_S_Nm``: references in the sensor frame S. ``k_force`` and
    ``k_moment``: Jacobian-transpose gains in rad per (N m) per 5 ms cycle; the force acts on
    shoulder/elbow joints (q0-q2) and the moment on the wrist joints (q3-q5).
    """

    f_ref_S_N: Vec3
    m_ref_S_Nm: Vec3
    k_force: float
    k_moment: float
    dominant: str = "force"  # "force": F ▷ M (ForceMomentComposition); "moment": M ▷ F
    force_axes_W: Vec3 = (1.0, 1.0, 1.0)  # per-axis weight of the force gain, world axes
    moment_axes_W: Vec3 = (1.0, 1.0, 1.0)  # per-axis weight of the moment gain, world axes


@dataclass(frozen=True)
class PivotProfile:
    """All numbers of one Pivot Approach variant. Frozen; derive with :meth:`replace`."""

    name: str
    description: str
    # -- loop, pivot.md §2.1
    control_period_s: float = 0.005
    # -- Approach, pivot.md §5.1, §8
    waypoints: tuple[Waypoint, ...] = CELL_WAYPOINTS
    approach_time_gate_fraction: float = 0.8  # t > 0.8 * t_last_waypoint (code-2016 ex_time[1])
    approach_fx_threshold_N: float = 9.0  # avgSig(Fx) > 9 N, sensor frame
    approach_timeout_s: float | None = 8.0  # auto_failure_generation flag; None = wait forever
    # -- Rotation (π_ROT, F ▷ M), pivot.md §5.2
    rotation: StateGains = StateGains(
        (10.0, 0.0, 0.25), (0.0, 20.0, 0.0), 5.0e-5, 1.05e-5, moment_axes_W=(0.0, 1.0, 0.0)
    )
    rotation_time_gate_s: float = 0.0  # code-2016: t > ex_time[1] = 4.50 s
    rotation_my_threshold_Nm: float | None = 0.60  # paper: My > 0.60 N m (sensor frame)
    rotation_q4_threshold_rad: float | None = None  # code-2016: q4 < 0.4455
    rotation_min_time_s: float = 0.0  # minimum dwell in Rotation before its exit is tested
    rotation_timeout_s: float = 10.0  # no pivoting within this time -> End (failure)
    # -- Snap / compliant insertion (π_CI), pivot.md §5.3-5.4: Insertion (F ▷ M, logged as
    #    Snap) until the part is flat, then SubInsertion (M ▷ F, m_ref = 0, not logged in
    #    R_State.dat, as the code-2016 SIMULATION branch) until the snap event
    snap: StateGains = StateGains((10.0, 0.0, 0.25), (0.0, 20.0, 0.0), 5.0e-5, 1.05e-5)
    snap_mode: str = "force-moment"  # or "hybrid": pose-held x, y, attitude + vertical force
    subinsertion_mode: str = "hybrid"  # or "moment-force" (code-2016), "push"
    push_forward_offset_m: float = 0.0  # SubInsertion: hold the cover this far toward the pivot
    push_tilt_rad: float = 0.002  # SubInsertion: near edge this much below flat (presses it)
    push_speed_m_s: float = 0.01
    push_depth_m: float = 0.004
    snap_pose_gain_per_cycle: float = 0.05
    snap_rotation_rate_rad_s: float = 0.042  # hybrid Snap: attitude to flat at this rate
    snap_forward_offset_m: float = 0.0  # hybrid Snap: hold the cover this far toward the pivot
    snap_flat_pitch_rad: float = -1.552  # pitch_W below this = part flat -> SubInsertion
    subinsertion: StateGains = StateGains(
        (25.0, 0.0, 0.25), (0.0, 0.0, 0.0), 5.0e-5, 3.5e-5, dominant="moment"
    )
    snap_drop_rate_N_per_s: float = 1000.0  # snap impulse: filtered Fz_W falls faster (N/s)
    snap_min_force_N: float = 15.0  # ... from at least this pressing force
    seated_force_fraction: float = 0.8  # or: Fz_W held above this x the push reference ...
    seated_hold_s: float = 1.0  # ... for this long (the seat stops the push)
    snap_timeout_s: float = 6.0  # no snap event within this time -> End (failure)
    # -- Mating (π_MAT): hold and settle, pivot.md §1.2, §1.4
    mating_settle_s: float = 1.0  # mating2EndTime
    # Mating's retention check (ours, beyond the paper: 0 = hold, as the paper): lift the TCP
    # this far and back within mating_pull_test_s; see pivot.templates.PullTestTemplate
    mating_pull_test_m: float = 0.0
    mating_pull_test_s: float = 0.6
    # -- sensing, pivot.md §4.5-4.6
    filter_ba: tuple[tuple[float, ...], tuple[float, ...]] = BUTTER2_9HZ5
    force_noise_N: float = 0.0  # uniform ±, off by default (pivot.md §10.7)
    moment_noise_Nm: float = 0.0
    # -- safety
    wrench_limit_N: float = 60.0  # |F| above this -> Abort
    # -- start pose, hiro.md §6
    initial_posture: tuple[float, ...] = INITIAL_POSTURE_SIM
    # -- failure offsets, pivot.md §7
    lower_z_when_dx_m: float = 0.005  # z -0.005 whenever dx > 0 ("so there is contact")
    # -- end of the run
    max_time_s: float = 16.0
    deviations_from_source: tuple[str, ...] = field(default_factory=tuple)

    def replace(self, **changes: object) -> PivotProfile:
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def t_last_waypoint_s(self) -> float:
        return float(self.waypoints[-1][0])


OUR_PHYSICS = (
    "waypoints: the authors' file is in their controller frame (ikfast chain, WAIST at "
    "z 0.45) and does not transfer; ours keep times, pitches and the segment-2 motion and "
    "end on the seated pivot point of our tray, 1 mm low (CELL_WAYPOINTS).",
    "K_M (Rotation) 1.05e-5 rad/(N m) per cycle: the paper gives no gain; with m_ref,y = 20 "
    "N m this pivots at the authors' simulated rate, 0.042 rad/s (pivot.md §2.5), so the "
    "Rotation lasts ~4 s as in their logs instead of ~13 s with code-2016's K_M.",
    "moment controller on the world y axis only (moment_axes_W = 0,1,0): our tray's pivot "
    "edge is straight (robots straightened the bowed wall), so the contact jumps between the "
    "edge's ends and Mx flips sign; a roll/yaw moment loop on that signal rolls the cover "
    "sideways into the pockets' 0.2 mm lateral clearance.",
    "Snap: the paper gives no numbers for pi_CI; code-2016 splits it into Insertion and an "
    "unlogged SubInsertion. In our box-geometry parts the near hooks meet their land at ~4 "
    "deg of tilt, where a force/moment pivot about the wrist swings them 0.3-0.5 mm outward "
    "onto the land corner (measured). So Insertion pivots the cover flat about the TCP "
    "(the pivot edge) with x, y held (hybrid pose/force), and SubInsertion pushes with 25 N "
    "vertically (the far pair has passed its land during the pivot; robots' straight "
    "4-hook insertion needs ~42 N peak).",
    "SubInsertion attitude 0.002 rad (0.1 deg) past flat, near edge down: the authors' "
    "Mating shows the near side loaded (My > 0 in all their successes); 0.1 deg stays "
    "inside the ground truth's seat tilt tolerance (0.35 deg).",
    "snap event: the paper's 1000 N/s impulse on the filtered Fz_W, or the push holding its "
    "force for 1 s (our seated cover under force control shows a small drop only).",
    "cell: hook radial clearance 0.3 mm (robots default 0.12) and robots' lateral wrist "
    "compliance on (pivot.world): see pivot.world.default_parts.",
)

PAPER = PivotProfile(
    name="paper",
    description=(
        "Seed paper §III-A (= code-2012): f_ref {10,0,0.25} N, m_ref {0,20,0} N m in S, "
        "Fx > 9 N, My > 0.60 N m, Butterworth 2nd order 9.5 Hz."
    ),
    deviations_from_source=OUR_PHYSICS,
)

CODE_2016 = PivotProfile(
    name="code-2016",
    description=(
        "PivotApproach master 9f928fd SIMULATION numbers: Rotation f_ref {10,0,-4} N, "
        "m_ref {0,60,0} N m, exit t > 4.5 s and q4 < 0.4455; Insertion f_ref {13,0.6,-3.25}, "
        "m_ref {0,75,0}; as-coded 1st-order filter (2.42 Hz)."
    ),
    rotation=StateGains((10.0, 0.0, -4.0), (0.0, 60.0, 0.0), 5.0e-5, 3.5e-6),
    approach_time_gate_fraction=0.8,
    rotation_time_gate_s=4.50,
    rotation_my_threshold_Nm=None,
    rotation_q4_threshold_rad=0.44550,
    snap=StateGains((13.0, 0.6, -3.25), (0.0, 75.0, 0.0), 5.0e-5, 3.5e-6),
    snap_mode="force-moment",
    snap_flat_pitch_rad=-1.552,
    subinsertion=StateGains((15.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5.0e-5, 3.5e-5, dominant="moment"),
    subinsertion_mode="moment-force",
    filter_ba=AS_CODED_1ST_ORDER,
    deviations_from_source=(
        "code-2016 numbers as far as our model allows: Rotation, Insertion (F ▷ M, pivoting "
        "about the wrist) and SubInsertion (M ▷ F, m_ref = 0) as coded, with the q4 and "
        "pitch thresholds of pivot.md §6; waypoints as in the paper profile. Not tuned for "
        "our parts: the near hooks jam at the tilt where they meet the land (see paper).",
    ),
)

PAPER_PULL_TEST = PAPER.replace(
    name="paper-pull-test",
    description=(
        PAPER.description + " Plus a retention check in Mating (ours): the TCP rises 2.5 mm "
        "and returns within 0.6 s, so an engaged cover pulls on the wrist and one that is not "
        "rises with the hand."
    ),
    mating_pull_test_m=0.0025,
    mating_pull_test_s=0.6,
)

PROFILES: dict[str, PivotProfile] = {p.name: p for p in (PAPER, CODE_2016, PAPER_PULL_TEST)}
DEFAULT_PROFILE = "paper"


def get_profile(name: str) -> PivotProfile:
    """The named profile; unknown names raise ``ValueError`` listing the known ones."""
    key = name.replace("_", "-").lower()
    if key == "code2016":
        key = "code-2016"
    if key not in PROFILES:
        raise ValueError(f"profile: unknown profile {name!r}; known: {', '.join(PROFILES)}")
    return PROFILES[key]
