"""The PyBullet world: sensor sign, straight-insertion signature, jam, determinism, stability."""

from __future__ import annotations

import hashlib
import os
import stat

import numpy as np
import pybullet as p
import pytest

from robots.kinematics import HiroKinematics
from robots.parts import CoverTrayParams
from robots.snaps import HookProfile
from robots.trials import StraightInsertion, insertion_signature, run_straight_insertion
from robots.world import SnapWorld, WorldConfig


@pytest.fixture(scope="module")
def world():
    w = SnapWorld()
    yield w
    w.close()


@pytest.fixture(scope="module")
def kin():
    return HiroKinematics()


@pytest.fixture(scope="module")
def nominal(world, kin):
    world.reset(0)
    return run_straight_insertion(world, StraightInsertion(), kin)


def test_free_hanging_tool_reads_its_weight(world):
    """pivot.md 4.3: a freely hanging tool reads its weight pointing down (before the tare),
    with the moment of that weight about the sensor point."""
    world.reset(0)
    R = world.sensor_pose_world().R
    f_w = R @ world.sensor.offset[:3]
    m_w = R @ world.sensor.offset[3:]
    cid, hand = world.cid, world.hand
    mass, moment = 0.0, np.zeros(3)
    for j in range(world.sensor_joint, p.getNumJoints(hand, physicsClientId=cid)):
        mj = p.getDynamicsInfo(hand, j, physicsClientId=cid)[0]
        com = np.asarray(p.getLinkState(hand, j, physicsClientId=cid)[0])
        mass += mj
        moment += np.cross(com - world.sensor_pose_world().p, [0.0, 0.0, -9.81 * mj])
    weight = 9.81 * mass
    assert np.allclose(f_w, [0.0, 0.0, -weight], atol=0.01 * weight)      # hooks still swing
    assert np.allclose(m_w, moment, atol=0.01 * np.abs(moment).max())
    assert np.abs(world.wrench_sensor()).max() < 0.05   # tared


def test_nominal_insertion_signature_and_engagement(nominal):
    s = insertion_signature(nominal)
    assert s["rise_from_N"] < 1.0 and s["peak_N"] > 20.0         # a rise from free air
    assert s["crest_drop_N_per_s"] > 1000.0                       # the crest drop (200 Hz)
    assert s["click_N"] > 5.0                                     # seat impact at 1 kHz
    assert s["seated_N"] > 20.0 and s["seated_std_N"] < 0.5       # steady seated level
    assert s["engaged_final"] and s["released"]
    assert abs(s["seat_gap_final_m"]) < CoverTrayParams().seat_gap_tolerance_m()


def test_nominal_insertion_does_not_penetrate(nominal):
    """Loaded contacts never stay deeper than 10 % of the undercut (73 um). Impacts overlap for
    about one physics step of travel (snap-sim.md 4): during the 10 ms lurch of the snap the
    sliding heads and then the heads springing out under their ledges read 0.24 / 0.26 mm in
    two samples, resolved by the next ones. Penetration that persists over three control
    samples (15 ms) is what would spoil a signature."""
    undercut = CoverTrayParams().hook.undercut_mm * 1e-3
    pen = nominal["penetration"]
    persistent = np.minimum(np.minimum(pen[2:], pen[1:-1]), pen[:-2])
    assert persistent.max() < 0.1 * undercut
    assert np.sum(pen > 0.1 * undercut) <= 3               # isolated impact samples only
    # the cover never ends below its seat either
    assert np.min(nominal["seat_gap"]) > -0.1 * undercut


def test_seated_wrench_is_determinate(nominal, kin):
    """The cover seats on one frictionless support point (robots/parts.py), so the hand alone
    holds the non-axial DoF: the seated lateral force of the symmetric straight push is ~0 and
    the seated wrench does not depend on how long the solver iterates (with the former flat
    frictional seat it was an arbitrary split, -1.3..+6.9 N, that moved with the count)."""
    n = 40                                                   # the last 0.2 s
    w50 = nominal["wrench_world"][-n:].mean(axis=0)
    assert np.abs(w50[:2]).max() < 0.5                       # N
    w = SnapWorld(config=WorldConfig(solver_iterations=100))
    log = run_straight_insertion(w, StraightInsertion(), kin)
    w.close()
    w100 = log["wrench_world"][-n:].mean(axis=0)
    assert np.allclose(w50[:3], w100[:3], atol=0.05) and np.allclose(w50[3:], w100[3:], atol=0.01)


def test_lateral_offset_jams(world, kin, nominal):
    world.reset(0)
    log = run_straight_insertion(world, StraightInsertion(offset_m=(-0.003, 0.0)), kin)
    s, s0 = insertion_signature(log), insertion_signature(nominal)
    assert not s["engaged_final"] and not s["released"]
    assert s["seat_gap_final_m"] > 0.5e-3                  # stopped above the seat
    assert s["crest_drop_N_per_s"] < 1000.0                # no snap
    assert s["peak_N"] > 2.0 * s0["peak_N"]                # force climbs with the command
    assert abs(s["seated_N"] - s["peak_N"]) < 5.0          # ... and stays there


def _sensor_log(seed: int, noise: float) -> bytes:
    w = SnapWorld(config=WorldConfig(ft_noise_force_N=noise, ft_noise_moment_Nm=noise / 10,
                                     ft_filter="pivot"))
    w.reset(seed)
    log = run_straight_insertion(w, StraightInsertion(start_height_m=0.004, hold_s=0.05))
    w.close()
    return np.ascontiguousarray(np.hstack([log["wrench_sensor"], log["wrench_world"]])).tobytes()


def test_same_seed_same_bytes():
    a, b = _sensor_log(3, 0.05), _sensor_log(3, 0.05)
    assert hashlib.sha256(a).hexdigest() == hashlib.sha256(b).hexdigest()
    assert _sensor_log(4, 0.05) != a


def test_commands_and_limits(world):
    world.reset(0)
    q0 = world.joint_positions()
    world.step(q0[3:9] + 1.0)                 # a 1 rad jump is clipped by the velocity limits
    dq = world.joint_positions() - q0
    from robots.hiro import joint_limits
    vmax = joint_limits()[2]
    assert np.all(np.abs(dq) <= vmax * world.control_period_s + 1e-12)
    world.step(qd_target_rad_s=np.zeros(6))
    with pytest.raises(ValueError, match="q_target_rad"):
        world.step([0.0] * 5)
    with pytest.raises(ValueError, match="q_target_rad"):
        world.step([np.nan] * 6)
    assert world.time_s == pytest.approx(2 * world.control_period_s)


def test_bad_world_parameters():
    with pytest.raises(ValueError, match="control_hz"):
        SnapWorld(config=WorldConfig(control_hz=300.0))
    with pytest.raises(ValueError, match="robot: unknown robot name"):
        SnapWorld(robot="ur5")
    with pytest.raises(ValueError, match="damping_ratio"):
        SnapWorld(CoverTrayParams(hook=HookProfile(damping_ratio=2.0)))
    q = np.array(WorldConfig().q_init)
    q[5] = 1.0                                              # RARM_JOINT2 upper limit is 0
    with pytest.raises(ValueError, match="q_init: RARM_JOINT2"):
        SnapWorld(config=WorldConfig(q_init=q))


def test_pictures(world, tmp_path):
    import imageio.v2 as imageio
    world.reset(0)
    png = world.snapshot(tmp_path / "scene.png", size=(160, 120))
    img = imageio.imread(png)
    assert img.shape == (120, 160, 3) and img.std() > 5.0       # not a blank frame
    world.start_recording(tmp_path / "run.gif", fps=40, size=(96, 72))
    q = world.right_arm_positions()
    for k in range(20):
        world.step(q + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.02 * (k + 1)]))   # roll the wrist
    gif = world.stop_recording()
    frames = imageio.mimread(gif)
    assert len(frames) >= 4                                    # 0.1 s at 40 fps
    mask = os.umask(0)
    os.umask(mask)
    for f in (png, gif):                                       # the usual mode, not 0600
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask


def test_signature_plot(nominal, tmp_path):
    from robots.demo import plot_signatures
    out = plot_signatures(tmp_path / "sig.png", {"nominal": nominal})
    assert out.stat().st_size > 1000


@pytest.mark.slow
def test_100_randomized_insertions_stay_finite(kin):
    """Random offsets (half within the 0.1 mm capture range of a rigid hand, half up to
    4 mm), heights and speeds: no NaN, no explosion, nothing flies away."""
    rng = np.random.default_rng(11)
    w = SnapWorld()
    engaged = 0
    for k in range(100):
        w.reset(k)
        off = tuple(rng.uniform(-1.0, 1.0, 2) * (0.0001 if k % 2 == 0 else 0.004))
        motion = StraightInsertion(offset_m=off, start_height_m=rng.uniform(0.006, 0.01),
                                   speed_m_s=rng.uniform(0.005, 0.03), hold_s=0.1,
                                   approach_s=0.3)
        log = run_straight_insertion(w, motion, kin)
        ws = log["wrench_world_1khz"]
        assert np.all(np.isfinite(ws)) and np.abs(ws).max() < 2000.0, k
        assert np.all(np.abs(log["seat_gap"]) < 0.05), k      # nothing flew away
        engaged += bool(log["engaged"][-1])
    w.close()
    assert 25 <= engaged < 100


def test_pivot_filter_and_seeded_noise():
    """pivot.md 4.5: the filter as coded (first order, state from zero) reproduces the first
    logged samples 0.0373, 0.1849, 0.3216 for a constant input (to 1 %); noise is bounded
    and seeded."""
    from robots.sensor import WrenchPipeline
    from robots.world import _PIVOT_IIR
    f = WrenchPipeline(iir=_PIVOT_IIR)
    c = 0.0373 / _PIVOT_IIR[0]
    out = []
    for _ in range(3):
        f.update(np.full(6, c), np.eye(3))
        out.append(f.wrench_sensor[0])
    assert np.allclose(out, [0.0373, 0.1849, 0.3216], rtol=0.01)   # log input ~constant
    a = WrenchPipeline(noise_force_N=5e-4, noise_moment_Nm=5e-5, seed=1)
    b = WrenchPipeline(noise_force_N=5e-4, noise_moment_Nm=5e-5, seed=1)
    for _ in range(20):
        a.update(np.zeros(6), np.eye(3))
        b.update(np.zeros(6), np.eye(3))
        assert np.array_equal(a.wrench_sensor, b.wrench_sensor)
        assert np.all(np.abs(a.wrench_sensor[:3]) <= 5e-4)
        assert np.all(np.abs(a.wrench_sensor[3:]) <= 5e-5)
