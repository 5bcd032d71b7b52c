"""Lab-format writers, atomic trial folders, the waypoint format, deviations, profiles."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pivot.deviations import Deviation, apply_deviation, start_pose_noise
from pivot.logs import (
    LOCAL_WRENCH_FILE,
    STATE_FILE,
    WRENCH_FILE,
    TrialLog,
    format_row,
    read_meta,
    write_trial,
)
from pivot.profiles import PAPER, get_profile
from pivot.waypoints import (
    ApproachTrajectory,
    WaypointFormatError,
    read_waypoints,
    rot_from_rpy,
    rpy_from_rot,
    write_waypoints,
)


def _log(n=40):
    log = TrialLog()
    for k in range(n):
        t = 0.005 * k
        w = np.array([1e-7 * k, -2.5, 10.0 + k, 0.01, 0.37, -0.05])
        log.append(t, w, -w, np.arange(6) * 0.1, np.full(6, 0.2), "Approach")
    return log


def test_row_format_matches_the_original():
    assert format_row(0.0, [2.08879, -0.104946]) == "0\t2.08879 \t-0.104946 \t\n"
    assert format_row(0.005 * 3, [1e-7]) == "0.015\t1e-07 \t\n"


def test_trial_folder_atomic_and_readable(tmp_path):
    folder = tmp_path / "trial"
    write_trial(folder, _log(), [0.0, 0.05, 0.1, 0.15], {"seed": 3, "outcome": "success"})
    names = sorted(p.name for p in folder.iterdir())
    assert names == sorted(
        ["R_Torques.dat", "R_localTorques.dat", "R_CartPos.dat", "R_Angles.dat", "R_State.dat",
         "trial.json"]
    )
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left
    line = (folder / WRENCH_FILE).read_text().splitlines(keepends=True)[1]
    assert line.startswith("0.005\t") and line.endswith(" \t\n")
    assert (folder / STATE_FILE).read_text() == "0.0\n0.05\n0.1\n0.15\n"
    meta = read_meta(folder)
    assert meta["seed"] == 3
    assert meta["files"][WRENCH_FILE].startswith("W")
    assert meta["files"][LOCAL_WRENCH_FILE].startswith("S")
    data = np.loadtxt(folder / WRENCH_FILE)
    assert data.shape == (40, 7) and np.allclose(data[:, 0], 0.005 * np.arange(40))
    with pytest.raises(FileExistsError):
        write_trial(folder, _log(), [0.0], {})


def test_interrupted_write_leaves_nothing(tmp_path):
    def boom(_tmp):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_trial(tmp_path / "t", _log(), [0.0], {}, add_files=boom)
    assert list(tmp_path.iterdir()) == []


def test_rcbht_reader_reads_our_folder(tmp_path):
    trial_mod = pytest.importorskip("rcbht.trial")
    if not hasattr(trial_mod, "read_trial"):
        pytest.skip("rcbht.trial.read_trial not landed yet")
    folder = write_trial(tmp_path / "t", _log(), [0.0, 0.05, 0.1, 0.15], {})
    tr = trial_mod.read_trial(folder)
    assert tr.n_samples == 40
    assert tr.state_times_s == (0.0, 0.05, 0.1, 0.15)
    assert np.allclose(tr.wrench[:, 2], 10.0 + np.arange(40))


def test_meta_is_plain_json(tmp_path):
    meta_in = {"x": np.float64(math.nan), "a": np.ones(2)}
    folder = write_trial(tmp_path / "t", _log(), [0.0], meta_in)
    meta = json.loads((folder / "trial.json").read_text())
    assert meta["x"] is None and meta["a"] == [1.0, 1.0]


def test_waypoint_reader(tmp_path):
    p = tmp_path / "wp.dat"
    p.write_text("2.51\t0.326\t-0.1726\t0.536\t0.000\t-1.3281\t0.000\n"
                 "4.50\t0.331\t-0.1726\t0.531\t0.000\t-1.3781\t0.000")
    wps = read_waypoints(p)
    assert wps.shape == (2, 7) and wps[1, 0] == 4.5
    write_waypoints(tmp_path / "w2.dat", wps)
    assert np.allclose(read_waypoints(tmp_path / "w2.dat"), wps)
    p.write_text("2.51 0.3 0.1 0.5 0 -1.3")
    with pytest.raises(WaypointFormatError, match="multiple of 7"):
        read_waypoints(p)
    p.write_text("2.51 0.3 0.1 0.5 0 -1.3 x")
    with pytest.raises(WaypointFormatError, match="wp.dat:1: not a number"):
        read_waypoints(p)
    p.write_text("4.5 0 0 0 0 0 0\n2.5 0 0 0 0 0 0")
    with pytest.raises(WaypointFormatError, match="increasing"):
        read_waypoints(p)
    with pytest.raises(WaypointFormatError, match="no such"):
        read_waypoints(tmp_path / "missing.dat")


def test_trajectory_cosine_and_hold():
    wps = np.array(PAPER.waypoints)
    traj = ApproachTrajectory([0.31, -0.17, 0.537, 0.18, -1.45, -0.25], wps)
    xyz, rpy, seg, s = traj.sample(0.0)
    assert np.allclose(xyz, [0.31, -0.17, 0.537]) and seg == 0 and s == 0.0
    xyz, _, seg, s = traj.sample(2.51 / 2)
    assert seg == 0 and s == pytest.approx(0.5)
    xyz, rpy, seg, _ = traj.sample(10.0)
    assert seg == 2 and np.allclose(xyz, wps[1, 1:4]) and np.allclose(rpy, wps[1, 4:])


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        assert np.allclose(rpy_from_rot(rot_from_rpy(*rpy)), rpy)


def test_deviation_application():
    d = Deviation(0.004, -0.002, 0.1)
    p, R = apply_deviation(np.zeros(3), np.eye(3), d, 1.0)
    assert np.allclose(p, [0.004, -0.002, -0.005])  # z drop when dx > 0
    assert rpy_from_rot(R)[2] == pytest.approx(0.1)
    p, R = apply_deviation(np.zeros(3), np.eye(3), d, 0.0)
    assert np.allclose(p, 0) and np.allclose(R, np.eye(3))
    p, _ = apply_deviation(np.zeros(3), np.eye(3), Deviation(0.0, 0.003), 1.0)
    assert np.allclose(p, [0, 0.003, 0])
    with pytest.raises(ValueError, match="dyaw_rad"):
        Deviation(dyaw_rad=math.nan)
    with pytest.raises(ValueError, match="blend"):
        apply_deviation(np.zeros(3), np.eye(3), d, 1.5)


def test_start_noise_is_seeded():
    a, b = start_pose_noise(7, 6, 1e-3), start_pose_noise(7, 6, 1e-3)
    assert np.array_equal(a, b) and not np.array_equal(a, start_pose_noise(8, 6, 1e-3))
    assert np.all(start_pose_noise(1, 6, 0.0) == 0)


def test_profiles_hold_the_papers_numbers():
    p = get_profile("paper")
    assert p.rotation.f_ref_S_N == (10.0, 0.0, 0.25)
    assert p.rotation.m_ref_S_Nm == (0.0, 20.0, 0.0)
    assert p.approach_fx_threshold_N == 9.0 and p.rotation_my_threshold_Nm == 0.60
    c = get_profile("code2016")
    assert c.name == "code-2016" and c.rotation_q4_threshold_rad == 0.4455
    assert c.rotation.m_ref_S_Nm[1] == 60.0
    with pytest.raises(ValueError, match="known: paper, code-2016"):
        get_profile("nope")
