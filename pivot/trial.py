"""One Pivot Approach trial on the simulated HIRO: ``run_trial(config) -> TrialResult``.

The trial is a pure function of its :class:`TrialConfig` (seed included): the same config
gives the same bytes in every log file. The loop follows the original (pivot.md §1.3, §2.1):
every 5 ms of simulated time

1. read the raw wrist wrench (sensor frame S, environment on robot), low-pass filter it and
   add the profile's seeded noise;
2. run the current state's controller template and resolve its command through the QP under
   joint limits; integrate onto the *commanded* angles (open-loop command integration);
3. evaluate guards and transitions (the new state's controller runs next cycle);
4. log the cycle; send the commanded angles to the simulator and step it 5 ms.

Safety never raises: a QP failure, a non-finite sensor value or a force above the limit sends
the automaton to ``Abort`` (hold position) and the reason goes to ``trial.json``. An
exception inside the simulator step is caught and recorded the same way.
"""

from __future__ import annotations

import math
import shutil
import time as _time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controlbasis.effector import Effector
from controlbasis.model import RobotModel
from controlbasis.qp import QPResolver
from controlbasis.sensors import FrameSensor, WrenchSensor
from pivot.automaton import Automaton, Guard
from pivot.deviations import Deviation, apply_deviation, rot_z, start_pose_noise
from pivot.logs import TrialLog, write_trial
from pivot.pivot_approach import PIVOT_STATES, pivot_approach
from pivot.plot import plot_wrench_states
from pivot.predicates import Signals
from pivot.profiles import PivotProfile, get_profile
from pivot.sensing import UniformWrenchNoise, WrenchFilter
from pivot.templates import Rig
from pivot.waypoints import ApproachTrajectory, rot_from_rpy, rpy_from_rot
from pivot.world import HiroSnapWorld, hiro_arm_model

SOFTWARE_VERSION_FALLBACK = "0.1.0"


def software_version() -> str:
    try:
        from importlib.metadata import version

        return version("snapsense")
    except Exception:  # noqa: BLE001 - not installed: running from the work tree
        return SOFTWARE_VERSION_FALLBACK


@dataclass(frozen=True)
class Faults:
    """Injected faults for safety tests and online-verifier studies (all off by default).

    ``nan_sensor_at_s``: from this time on the raw wrench reads NaN.
    ``qp_failure_at_s``: at this time the QP result is replaced by a solver failure.
    """

    nan_sensor_at_s: float | None = None
    qp_failure_at_s: float | None = None


@dataclass(frozen=True)
class TrialConfig:
    """Everything a trial depends on.

    out_dir: the trial folder to write (must not exist; written atomically). None: no files.
    dx, dy: approach-target offsets in the world frame W, m. dyaw: rad about W's vertical.
    seed: seeds the start-pose noise, the sensor noise and nothing else.
    profile: a profile name (``"paper"``, ``"code-2016"``) or a :class:`PivotProfile`.
    start_noise_rad: std of the seeded normal noise on the six start joint angles, rad.
    wrench_limit_N: overrides the profile's safety limit on |F| (N) when given.
    max_time_s: overrides the profile's maximum trial length (s) when given.
    plot: also write ``wrench_states.png`` (Fig. 5 style) into the folder.
    gif_path: write an animated GIF of the run there (software renderer, slow).
    gui: open the PyBullet GUI (needs a display).
    faults: injected faults, see :class:`Faults`.
    """

    out_dir: Path | str | None = None
    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0
    seed: int = 0
    profile: str | PivotProfile = "paper"
    start_noise_rad: float = 1e-3
    wrench_limit_N: float | None = None
    max_time_s: float | None = None
    plot: bool = False
    gif_path: Path | str | None = None
    gui: bool = False
    faults: Faults = field(default_factory=Faults)

    def resolved_profile(self) -> PivotProfile:
        p = get_profile(self.profile) if isinstance(self.profile, str) else self.profile
        changes: dict[str, Any] = {}
        if self.wrench_limit_N is not None:
            if not self.wrench_limit_N > 0:
                raise ValueError(f"wrench_limit_N: must be > 0, got {self.wrench_limit_N}")
            changes["wrench_limit_N"] = float(self.wrench_limit_N)
        if self.max_time_s is not None:
            if not self.max_time_s > 0:
                raise ValueError(f"max_time_s: must be > 0, got {self.max_time_s}")
            changes["max_time_s"] = float(self.max_time_s)
        return p.replace(**changes) if changes else p

    @property
    def deviation(self) -> Deviation:
        return Deviation(float(self.dx), float(self.dy), float(self.dyaw))


@dataclass
class TrialResult:
    """What one trial produced (also written to ``trial.json`` when ``out_dir`` is set).

    outcome: simulator ground truth, "success" (every hook engaged and seated) or "failure".
    failed_state: None on success, else the last Pivot state entered (Approach, Rotation,
        Snap, Mating).
    state_times: [(state, start time s)] of the logged states, in order.
    end_reason: why the run ended ("settled", "snap timeout", an abort reason, ...).
    abort_reason: the Abort reason, or None.
    ground_truth: the simulator's final assembly state (per-hook engagement, seat gap, ...).
    time_s / wrench_W / wrench_S: the logged filtered wrench (n,), (n, 6), N and N m.
    tcp_pose_W / q_cmd: logged TCP pose (x y z m, OpenHRP rpy rad) and commanded angles.
    recovery: with in-loop recovery, its record (attempts, diagnoses, decisions; see
        :meth:`pivot.recovery.InLoopRecovery.to_json`), else None.
    """

    config: TrialConfig
    profile: PivotProfile
    outcome: str
    failed_state: str | None
    state_times: list[tuple[str, float]]
    end_reason: str
    abort_reason: str | None
    ground_truth: dict
    duration_s: float
    wall_s: float
    time_s: np.ndarray
    wrench_W: np.ndarray
    wrench_S: np.ndarray
    tcp_pose_W: np.ndarray
    q_cmd: np.ndarray
    recovery: dict | None = None
    folder: Path | None = None

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def peak_forces(self) -> dict[str, float]:
        """Largest |value| per axis of the logged world-frame wrench (N, N m)."""
        names = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
        if self.wrench_W.size == 0:
            return dict.fromkeys(names, 0.0)
        peaks = np.nanmax(np.abs(self.wrench_W), axis=0)
        return {n: float(v) for n, v in zip(names, peaks, strict=True)}

    def summary(self) -> dict:
        return {
            "outcome": self.outcome,
            "failed_state": self.failed_state,
            "state_times_s": {n: round(t, 3) for n, t in self.state_times},
            "end_reason": self.end_reason,
            "abort_reason": self.abort_reason,
            "duration_s": round(self.duration_s, 3),
            "wall_s": round(self.wall_s, 3),
            "peak_abs_wrench_W": {k: round(v, 3) for k, v in self.peak_forces().items()},
            "hooks_engaged": self.ground_truth.get("hooks_engaged"),
            "profile": self.profile.name,
            "seed": self.config.seed,
            "deviation": self.config.deviation.to_json(),
            "folder": str(self.folder) if self.folder else None,
        } | ({} if self.recovery is None else {"recovery": self.recovery})


# ---------------------------------------------------------------------------------------------


class ApproachTargets:
    """The Approach and Snap targets of one trial, re-planned by a retry.

    :meth:`approach` (t -> TCP position m, rotation in W): the waypoints from the pose where
    the attempt started, the world's ``deviation`` blended in over the last segment and held
    (pivot.md §7), minus the ``estimate`` of that deviation a recovery has made (zero before
    any retry). :meth:`insertion`: the Snap target, the Approach's final position with the
    part flat (pitch -pi/2) and the remaining yaw; constant in time.

    :meth:`retarget` starts a new attempt at ``t0_s``: the waypoint times are shifted by
    ``t0_s`` (the Approach replays its schedule) and the correction is the new estimate. The
    estimate is subtracted as the generator applies a deviation (including its 5 mm z drop
    when the estimated dx > 0), so an exact estimate restores the nominal target.
    """

    def __init__(self, profile: PivotProfile, start_xyz_rpy: np.ndarray, deviation: Deviation,
                 waypoints_W: np.ndarray):
        self.profile = profile
        self.deviation = deviation
        self.waypoints_W = np.asarray(waypoints_W, float)
        self.estimate = Deviation()
        self._plan(np.asarray(start_xyz_rpy, float), 0.0)

    def _plan(self, start_xyz_rpy: np.ndarray, t0_s: float) -> None:
        wps = self.waypoints_W.copy()
        if t0_s:
            wps[:, 0] += t0_s
        self.t0_s = float(t0_s)
        self._traj = ApproachTrajectory(start_xyz_rpy, wps, t_start=t0_s)
        self._n = len(wps)
        self._p_hold, _ = self.approach(float(wps[-1, 0]) + 1.0)
        yaw = self.deviation.dyaw_rad - self.estimate.dyaw_rad
        self._R_flat = rot_z(yaw) @ rot_from_rpy(0.0, -math.pi / 2, 0.0)

    def retarget(self, t0_s: float, start_xyz_rpy: np.ndarray, estimate: Deviation) -> None:
        """A new attempt from ``start_xyz_rpy`` (TCP x y z m, rpy rad in W) at ``t0_s``, with
        ``estimate`` (the deviation believed applied) subtracted from the target."""
        self.estimate = estimate
        self._plan(np.asarray(start_xyz_rpy, float), float(t0_s))

    def approach(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        xyz, rpy, seg, s = self._traj.sample(t)
        R = rot_from_rpy(*rpy)
        n = self._n
        if seg < n - 1:
            blend = 0.0
        elif seg == n - 1:
            blend = s
        else:
            blend = 1.0
        lower_z = self.profile.lower_z_when_dx_m
        if self.estimate.is_zero:
            if self.deviation.is_zero:
                return xyz, R
            return apply_deviation(xyz, R, self.deviation, blend, lower_z)
        p, R = apply_deviation(xyz, R, self.deviation, blend, lower_z)
        p = p - blend * self.estimate.position_offset_W(lower_z)
        return p, rot_z(-blend * self.estimate.dyaw_rad) @ R

    def insertion(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self._p_hold, self._R_flat


def _failed_state(outcome: str, history: Sequence[tuple[str, float]]) -> str | None:
    if outcome == "success":
        return None
    entered = [name for name, _ in history if name in PIVOT_STATES]
    return entered[-1] if entered else "Approach"


@dataclass(frozen=True)
class RobotSetup:
    """Another robot for the same templates: its model and effector, the joints of the
    force (shoulder/elbow) and moment (wrist) primitives, and its start posture (rad)."""

    model: RobotModel
    arm: Effector
    force_joints: Sequence[str]
    moment_joints: Sequence[str]
    initial_posture: Sequence[float]


def run_trial(
    config: TrialConfig,
    *,
    observers: Sequence[Callable[[Signals, str], None]] = (),
    world: HiroSnapWorld | None = None,
    guards: Sequence[Guard] = (),
    robot: RobotSetup | None = None,
    recovery: Any = None,
) -> TrialResult:
    """Run one trial; never raises on simulation trouble (it aborts and records why).

    ``observers`` are called once per cycle with the cycle's :class:`Signals` and the current
    state name (e.g. an online verifier); ``world`` lets a caller reuse a built world (it is
    reset with the config's seed); ``guards`` are extra safety guards of the automaton (e.g.
    :class:`pivot.online_hook.VerifierSaysFailed`: abort when the online verifier says a
    state failed); ``robot`` another robot for the same templates (default: HIRO's right
    arm), with ``world`` a cell for it; ``recovery`` a :class:`pivot.recovery.InLoopRecovery`
    (the automaton then declares the ``Recover`` state: a sensed failure backs off, diagnoses
    the attempt's log, corrects the approach target and retries from Approach in the same run;
    see :mod:`pivot.recovery`).
    """
    wall0 = _time.perf_counter()
    profile = config.resolved_profile()
    deviation = config.deviation
    dt = profile.control_period_s

    if robot is None:
        model, arm = hiro_arm_model()
        robot = RobotSetup(model, arm, arm.joint_names[:3], arm.joint_names[3:],
                           profile.initial_posture)
    model, arm = robot.model, robot.arm
    q_cmd = np.asarray(robot.initial_posture, float) + start_pose_noise(
        config.seed, arm.size, config.start_noise_rad
    )
    own_world = world is None
    if world is None:
        world = HiroSnapWorld(gui=config.gui)
    world.reset(config.seed, q_cmd)
    gif_tmp: Path | None = None
    if config.gif_path is not None:
        import tempfile

        gif_tmp = Path(tempfile.mkdtemp(prefix="snapsense-gif-")) / "run.gif"
        world.start_recording(gif_tmp)

    wrench_filter = WrenchFilter(*profile.filter_ba)
    noise = UniformWrenchNoise(config.seed, profile.force_noise_N, profile.moment_noise_Nm)
    filtered_S = np.zeros(6)
    wsensor = WrenchSensor(model, world.sensor_frame, lambda: filtered_S, expressed_in="sensor")
    tcp = FrameSensor(model, world.tool_frame)
    rig = Rig(
        model=model,
        arm=arm,
        wrench=wsensor,
        tcp=tcp,
        sensor_frame=world.sensor_frame,
        force_joints=tuple(robot.force_joints),
        moment_joints=tuple(robot.moment_joints),
        dt=dt,
    )
    model.update(q_cmd)
    start = np.concatenate([tcp.position(), rpy_from_rot(tcp.rotation())])
    waypoints = world.approach_waypoints(profile)
    targets = ApproachTargets(profile, start, deviation, waypoints)
    automaton: Automaton = pivot_approach(rig, profile, targets.approach, targets.insertion,
                                          recovery=recovery)
    if guards:
        automaton.guards = [*automaton.guards, *guards]
        automaton.check_guards()
    resolver = QPResolver(arm, dt=dt)
    log = TrialLog()

    n_max = int(round(profile.max_time_s / dt))
    if recovery is not None:
        recovery.bind(log, targets, tcp)
        n_max = recovery.max_cycles(profile)
    end_reason = "maximum trial time"
    fall = FallDetector(dt)
    t = 0.0
    for k in range(n_max + 1):
        t = round(k * dt, 9)
        # 1. sensing: filtered (+ noise) wrench in S, and its axes in W at the commanded pose
        raw = np.asarray(world.wrench_sensor(), float)
        if config.faults.nan_sensor_at_s is not None and t >= config.faults.nan_sensor_at_s:
            raw = np.full(6, np.nan)
        filtered_S[:] = wrench_filter.update(raw) + noise.sample()
        finite = bool(np.all(np.isfinite(filtered_S)))
        # the model already stands at q_cmd: updated before the loop and after every QP step
        R_WS = model.frame_rotation(rig.sensor_frame)
        wrench_W = np.concatenate([R_WS @ filtered_S[:3], R_WS @ filtered_S[3:]])
        drop_rate, recent_peak = fall.update(float(wrench_W[2]))
        if k == 0:
            automaton.start(_signals(t, 0.0, rig, filtered_S, wrench_W, q_cmd, finite, 0.0, 0.0,
                                     0.0))
        # 2. the state's controller through the QP, integrated onto the command
        state = automaton.current
        if state.controller is not None and not state.terminal and finite:
            cmd = state.controller.command(t)
            res = resolver.solve(cmd, q_cmd)
            if config.faults.qp_failure_at_s is not None and t >= config.faults.qp_failure_at_s:
                res.ok, res.reason = False, "injected solver failure"
            if res.ok:
                q_cmd = np.asarray(res.q_next, float)
                model.update(q_cmd)
            else:
                sig = _signals(t, automaton.time_in_state(t), rig, filtered_S, wrench_W, q_cmd,
                               finite, drop_rate, recent_peak, automaton.time_in_attempt(t))
                automaton.abort(sig, f"QP failure: {res.status.value}: {res.reason}")
        # 3. guards and transitions on the post-update command (pivot.md §6)
        sig = _signals(t, automaton.time_in_state(t), rig, filtered_S, wrench_W, q_cmd, finite,
                       drop_rate, recent_peak, automaton.time_in_attempt(t))
        entry = automaton.evaluate(sig)
        state_name = automaton.current.name
        for obs in observers:
            obs(sig, state_name)
        # 4. log, then step the simulator by one control period
        log.append(t, wrench_W, filtered_S, _tcp_pose(tcp), q_cmd, state_name)
        if automaton.finished:
            end_reason = automaton.abort_reason or (entry.reason if entry else "finished")
            break
        try:
            world.step(q_cmd)
        except Exception as exc:  # noqa: BLE001 - a simulator failure must not crash the trial
            automaton.abort(sig, f"simulator error: {type(exc).__name__}: {exc}")
            end_reason = automaton.abort_reason or "simulator error"
            break
    truth = world.ground_truth()
    if gif_tmp is not None:
        world.stop_recording()
    if own_world:
        world.close()
    outcome = "success" if truth.get("engaged") else "failure"
    history = [(e.name, e.t_start) for e in automaton.history]
    # R_State.dat, state_times and failed_state: the last attempt (all of them without retries)
    last = max(i for i, (n, _) in enumerate(history) if n == automaton.initial)
    logged = [(n, t0) for n, t0 in history[last:] if n in PIVOT_STATES]
    failed = _failed_state(outcome, history[last:])
    arrays = log.arrays()
    result = TrialResult(
        config=config,
        profile=profile,
        outcome=outcome,
        failed_state=failed,
        state_times=logged,
        end_reason=end_reason,
        abort_reason=automaton.abort_reason,
        ground_truth=truth,
        duration_s=t,
        wall_s=0.0,
        time_s=arrays["time_s"],
        wrench_W=arrays["wrench_W"],
        wrench_S=arrays["wrench_S"],
        tcp_pose_W=arrays["tcp_pose_W"],
        q_cmd=arrays["q_cmd"],
        recovery=None if recovery is None else recovery.to_json(automaton),
    )
    if config.out_dir is not None:
        meta = _trial_meta(result, history)

        def extras(folder: Path) -> None:
            if config.plot:
                # with retries: every attempt's states and the Recover back-offs
                shown = logged if recovery is None else [
                    (n, t0) for n, t0 in history if n in PIVOT_STATES or n == "Recover"]
                plot_wrench_states(
                    folder / "wrench_states.png", result.time_s, result.wrench_W, shown,
                    title=f"Pivot Approach, seed {config.seed}, {outcome}",
                )
            if gif_tmp is not None and gif_tmp.exists():
                shutil.copyfile(gif_tmp, folder / "run.gif")

        result.folder = write_trial(config.out_dir, log, [t0 for _, t0 in logged], meta, extras)
    if gif_tmp is not None and gif_tmp.exists():
        gif = Path(config.gif_path)
        if result.folder is None or gif.resolve() != (result.folder / "run.gif").resolve():
            gif.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(gif_tmp, gif)
        shutil.rmtree(gif_tmp.parent, ignore_errors=True)
    result.wall_s = _time.perf_counter() - wall0
    return result


def _trial_meta(result: TrialResult, history: Sequence[tuple[str, float]]) -> dict:
    c, p = result.config, result.profile
    return {
        "software": "snapsense",
        "software_version": software_version(),
        "seed": c.seed,
        "deviations": {
            **c.deviation.to_json(),
            "frame": "dx, dy in world W (m); dyaw about W's z through the TCP (rad)",
            "applied_to": "approach target: blended in over the last waypoint segment, held",
        },
        "start_noise_rad": c.start_noise_rad,
        "profile": p.name,
        "profile_parameters": p.to_json(),
        "outcome": result.outcome,
        "failed_state": result.failed_state,
        "state_times_s": {n: t for n, t in result.state_times},
        "automaton_history": [{"state": n, "t_start_s": t} for n, t in history],
        "end_reason": result.end_reason,
        "abort_reason": result.abort_reason,
        "ground_truth": result.ground_truth,
        "duration_s": result.duration_s,
        "control_period_s": p.control_period_s,
        "faults": {
            "nan_sensor_at_s": c.faults.nan_sensor_at_s,
            "qp_failure_at_s": c.faults.qp_failure_at_s,
        },
    } | ({} if result.recovery is None else {"recovery": result.recovery})


def _tcp_pose(tcp: FrameSensor) -> np.ndarray:
    return np.concatenate([tcp.position(), rpy_from_rot(tcp.rotation())])


def _signals(
    t: float,
    t_state: float,
    rig: Rig,
    wrench_S: np.ndarray,
    wrench_W: np.ndarray,
    q: np.ndarray,
    finite: bool,
    drop_rate: float,
    recent_peak: float,
    t_attempt: float,
) -> Signals:
    pitch = rpy_from_rot(rig.tcp.rotation())[1]
    return Signals(
        t=t,
        t_state=t_state,
        wrench_S=wrench_S.copy(),
        wrench_W=wrench_W.copy(),
        q=np.array(q, float),
        values={
            "wrench_finite": 1.0 if finite else 0.0,
            "pitch_W": float(pitch),
            "force_drop_rate_N_per_s": drop_rate,
            "recent_peak_Fz_W": recent_peak,
            "t_attempt_s": t_attempt,
        },
    )


class FallDetector:
    """Recent history of the pressing force Fz_W (N): its fall rate over ``rate_cycles``
    (N/s, positive = falling) and its peak over ``peak_cycles`` — the snap impulse shows as a
    steep fall from a pressing peak."""

    def __init__(self, dt: float, rate_cycles: int = 4, peak_cycles: int = 20):
        self.dt = float(dt)
        self.rate_cycles = int(rate_cycles)
        self._hist: deque[float] = deque(maxlen=max(peak_cycles, rate_cycles + 1))

    def update(self, value: float) -> tuple[float, float]:
        """(fall rate N/s, recent peak N) after appending ``value``."""
        if not math.isfinite(value):
            self._hist.clear()
            return 0.0, math.nan
        self._hist.append(value)
        peak = max(self._hist)
        if len(self._hist) <= self.rate_cycles:
            return 0.0, peak
        past = self._hist[-1 - self.rate_cycles]
        return (past - value) / (self.rate_cycles * self.dt), peak


__all__ = ["ApproachTargets", "Faults", "RobotSetup", "TrialConfig", "TrialResult", "run_trial"]
