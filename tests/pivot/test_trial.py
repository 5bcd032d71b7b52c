"""One nominal Pivot Approach trial end to end: ground truth, lab-format logs, conventions,
determinism; and the safety paths (NaN sensor, QP failure, wrench limit) -> Abort."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from pivot.logs import LOCAL_WRENCH_FILE, STATE_FILE, WRENCH_FILE
from pivot.trial import Faults, TrialConfig, run_trial

STATES = ("Rotation", "Snap", "Mating")
AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    folder = tmp_path_factory.mktemp("nominal") / "trial"
    result = run_trial(TrialConfig(out_dir=folder, seed=0))
    return result, folder


def test_nominal_trial_succeeds_with_all_four_states(nominal):
    result, folder = nominal
    assert result.outcome == "success", result.summary()
    assert result.failed_state is None
    assert [n for n, _ in result.state_times] == ["Approach", "Rotation", "Snap", "Mating"]
    assert result.abort_reason is None
    meta = json.loads((folder / "trial.json").read_text())
    assert meta["outcome"] == "success" and meta["failed_state"] is None
    assert meta["ground_truth"]["hooks_engaged"] == 4
    assert [h["engaged"] for h in meta["ground_truth"]["hooks"]] == [True] * 4


def test_trial_json_names_the_frame_of_every_file(nominal):
    _, folder = nominal
    meta = json.loads((folder / "trial.json").read_text())
    for name in (WRENCH_FILE, LOCAL_WRENCH_FILE, "R_CartPos.dat", "R_Angles.dat", STATE_FILE):
        assert (folder / name).is_file()
        assert name in meta["files"]
    assert meta["files"][WRENCH_FILE].startswith("W")
    assert meta["files"][LOCAL_WRENCH_FILE].startswith("S")
    for key in ("seed", "deviations", "profile", "software_version", "abort_reason"):
        assert key in meta


def test_logs_parse_with_the_authors_reader(nominal):
    trial_mod = pytest.importorskip("rcbht.trial")
    result, folder = nominal
    tr = trial_mod.read_trial(folder)
    assert tr.n_samples == len(result.time_s)
    assert tr.period_s == pytest.approx(0.005)
    assert len(tr.state_times_s) == 4 and tr.state_times_s[0] == 0.0
    assert np.allclose(tr.wrench, result.wrench_W, atol=1e-3 * (1 + np.abs(result.wrench_W)))


def test_world_and_sensor_frame_logs_are_one_wrench(nominal):
    """R_Torques (W) and R_localTorques (S) hold the same wrench: equal norms per sample."""
    _, folder = nominal
    w = np.loadtxt(folder / WRENCH_FILE)[:, 1:]
    s = np.loadtxt(folder / LOCAL_WRENCH_FILE)[:, 1:]
    assert np.allclose(np.linalg.norm(w[:, :3], axis=1), np.linalg.norm(s[:, :3], axis=1),
                       atol=1e-3, rtol=1e-4)


def _state_means(t, w, states):
    """Per-state mean wrench; states = [t_approach, t_rotation, t_snap, t_mating, (end)]."""
    bounds = list(states[1:4]) + [states[4] if len(states) > 4 else t[-1] + 1e-9]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        m = (t >= a) & (t < b)
        out.append(w[m].mean(axis=0) if m.any() else np.full(6, np.nan))
    return np.array(out)


def test_per_state_mean_signs_match_the_authors_successes(nominal, shared_data):
    """Every per-state mean sign on which all of the authors' successful simulated trials
    agree (computed here from the data) holds for our nominal R_Torques.dat too."""
    root = shared_data / "hiro_sim"
    rows = [r for r in csv.DictReader(open(root / "manifest.csv"))
            if r["source"] == "SIM_HIRO_ONE_SA_SUCCESS"]
    signs = []
    for r in rows:
        st = [float(x) for x in r["state_times"].split(";")]
        if len(st) < 4:
            continue
        d = np.loadtxt(root / r["trial_id"] / r["wrench_file"])
        signs.append(np.sign(_state_means(d[:, 0], d[:, 1:], st)))
    signs = np.array(signs)
    assert len(signs) >= 30
    agreed = np.all(signs == signs[0], axis=0) & (signs[0] != 0)
    # the facts the issue states, recomputed: Fz and My positive in all three, Fx negative
    # in Rotation
    assert agreed[:, 2].all() and agreed[:, 4].all() and agreed[0, 0]
    assert (signs[0][:, 2] > 0).all() and (signs[0][:, 4] > 0).all() and signs[0][0, 0] < 0

    result, folder = nominal
    d = np.loadtxt(folder / WRENCH_FILE)
    ours = np.sign(_state_means(d[:, 0], d[:, 1:], [t for _, t in result.state_times]))
    for i, j in zip(*np.nonzero(agreed), strict=True):
        assert ours[i, j] == signs[0][i, j], (
            f"{AXES[j]} in {STATES[i]}: ours {ours[i, j]:+.0f}, authors {signs[0][i, j]:+.0f}"
        )


def test_same_config_same_bytes(tmp_path):
    """Two runs of one config (through contact and into the Rotation) give the same bytes."""
    cfg = {"seed": 3, "dx": 0.001, "max_time_s": 5.0}
    a = run_trial(TrialConfig(out_dir=tmp_path / "a", **cfg))
    b = run_trial(TrialConfig(out_dir=tmp_path / "b", **cfg))
    assert [n for n, _ in a.state_times][:2] == ["Approach", "Rotation"]
    for name in (WRENCH_FILE, LOCAL_WRENCH_FILE, "R_CartPos.dat", "R_Angles.dat", STATE_FILE,
                 "trial.json"):
        assert (a.folder / name).read_bytes() == (b.folder / name).read_bytes(), name


# ---------------------------------------------------------------- safety


def test_nan_sensor_aborts_and_holds(tmp_path):
    r = run_trial(TrialConfig(out_dir=tmp_path / "t", faults=Faults(nan_sensor_at_s=1.0)))
    assert r.abort_reason == "non-finite wrench sensor value"
    assert r.outcome == "failure" and r.failed_state == "Approach"
    assert r.duration_s == pytest.approx(1.0)
    meta = json.loads((tmp_path / "t" / "trial.json").read_text())
    assert meta["abort_reason"] == "non-finite wrench sensor value"
    assert meta["automaton_history"][-1]["state"] == "Abort"


def test_qp_failure_aborts_and_holds(tmp_path):
    r = run_trial(TrialConfig(out_dir=tmp_path / "t", faults=Faults(qp_failure_at_s=0.5)))
    assert r.abort_reason.startswith("QP failure")
    q = np.loadtxt(tmp_path / "t" / "R_Angles.dat")[:, 1:]
    k = int(round(0.5 / 0.005))
    assert np.allclose(q[k:], q[k])  # held from the failure on


def test_wrench_above_limit_aborts(tmp_path):
    r = run_trial(TrialConfig(out_dir=tmp_path / "t", wrench_limit_N=5.0))
    assert r.abort_reason == "wrench above the 5 N limit"
    assert r.failed_state == "Approach"
    assert np.linalg.norm(r.wrench_S[-1, :3]) > 5.0
    assert 3.0 < r.duration_s < 6.0  # at the first contact
