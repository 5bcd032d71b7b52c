"""Online pRCBHT (issue 8): equal to the batch ``predict`` at the end of a log, incremental,
and strict about bad samples."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rcbht.online import (
    OnlineVerifier,
    SampleError,
    SampleGapError,
    _Segmenter,
    replay,
)
from rcbht.prcbht import load_bundled
from rcbht.primitives import segment_raw
from rcbht.profiles import get_profile
from rcbht.state_llbs import STATES
from rcbht.trial import find_trials, read_trial

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "authors"
TOL = 1e-6


@pytest.fixture(scope="module")
def model():
    return load_bundled()


def assert_equal_to_batch(trial, model, **verifier_kw) -> None:
    batch_trace = model.trace(trial)
    batch = model.judge(batch_trace)
    result = replay(trial, model, **verifier_kw)
    online = result.final
    assert online["verdict"] == batch["verdict"], trial.name
    assert online["failed_state"] == batch["failed_state"], trial.name
    for s in STATES:
        assert online["beliefs"][s]["status"] == batch["beliefs"][s]["status"]
        assert abs(online["beliefs"][s]["belief"] - batch["beliefs"][s]["belief"]) <= TOL
    trace = result.verifier.trace()
    for s in STATES:
        b_bel, b_valid = batch_trace.llb_beliefs[s]
        o_bel, o_valid = trace.llb_beliefs[s]
        assert o_bel.shape == b_bel.shape, (trial.name, s)
        np.testing.assert_array_equal(o_valid, b_valid)
        if len(b_bel):
            assert np.abs(o_bel - b_bel).max() <= TOL, (trial.name, s)
            assert np.abs(trace.hlb[s].values - batch_trace.hlb[s].values).max() <= TOL
    # the running verdict after finalize is the batch one
    assert result.verifier.verdict.status == batch["verdict"]
    assert result.timeline[-1].status == batch["verdict"]


@pytest.mark.parametrize("name", sorted(p.name for p in FIXTURES.iterdir() if p.is_dir()))
def test_fixture_trials_equal_batch(name, model):
    assert_equal_to_batch(read_trial(FIXTURES / name), model)


def _shared_trials(shared_data: Path) -> list[Path]:
    return find_trials([shared_data / "hiro_sim", shared_data / "real_hiro"])


def test_a_few_shared_trials_equal_batch(shared_data, model):
    dirs = _shared_trials(shared_data)
    for d in dirs[::60]:  # 4 trials spread over both splits
        trial = read_trial(d)
        try:
            model.predict(trial)
        except Exception:  # noqa: BLE001 - input defects the batch rejects too
            continue
        assert_equal_to_batch(trial, model)


@pytest.mark.slow
def test_all_shared_trials_equal_batch(shared_data, model):
    checked = 0
    for d in _shared_trials(shared_data):
        try:
            trial = read_trial(d)
            model.predict(trial)
        except Exception:  # noqa: BLE001 - unreadable or rejected by the batch: not comparable
            continue
        # fewer live re-derivations than the default (24) keep this under the CI budget; the
        # end result does not depend on it (the default is checked on the trials above)
        assert_equal_to_batch(trial, model, derive_every=96)
        checked += 1
    assert checked >= 200


def test_incremental_segmentation_equals_batch_raw_segments():
    """The streamed window loop closes the same segments, with the same statistics, as the
    batch segmentation of the whole log (all but the open last one, which finalize adds)."""
    trial = read_trial(FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S")
    prof = get_profile("rcbht-2016")
    seg = _Segmenter(prof)
    t, y = trial.time_s, trial.wrench
    for i in range(trial.n_samples):
        seg.push(i, t, y)
    batch = segment_raw(t, y, prof)
    for j in range(6):
        online = seg.raw_table(j, t, y, trial.n_samples)
        assert online.shape == batch[j].shape
        np.testing.assert_array_equal(online, batch[j])


def test_prefix_segments_never_change():
    """A closed segment's row is final: the rows known after k samples are a prefix of the
    rows known at the end."""
    trial = read_trial(FIXTURES / "REALS__20121127-HIROSA-S-18")
    seg = _Segmenter(get_profile("rcbht-2016"))
    snapshots = []
    for i in range(trial.n_samples):
        seg.push(i, trial.time_s, trial.wrench)
        if i % 500 == 0:
            snapshots.append([list(map(tuple, c)) for c in seg.closed])
    final = [list(map(tuple, c)) for c in seg.closed]
    for snap in snapshots:
        for j in range(6):
            assert final[j][:len(snap[j])] == snap[j]


def test_live_beliefs_available_while_streaming(model):
    trial = read_trial(FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S")
    seen_hlb = []

    def watch(v):
        seen_hlb.append(v)

    res = replay(trial, model, on_change=watch)
    ov = res.verifier
    assert ov.llb_beliefs is not None
    for ax, b in ov.llb_beliefs.items():
        assert math.isclose(sum(b.values()), 1.0, rel_tol=1e-9), ax
    assert set(ov.hlb_belief) == set(STATES)
    assert all(v is not None and 0.0 <= v <= 1.0 for v in ov.hlb_belief.values())
    states = [v.state for v in seen_hlb if v.status == "success_so_far"]
    assert states[:2] == ["Approach", "Rotation"]


# ---------------------------------------------------------------------------------------------
# Bad samples


def _fresh(model, **kw) -> OnlineVerifier:
    ov = OnlineVerifier(model, **kw)
    for i in range(1, 21):
        ov.update(0.005 * i, [0.1 * i, 0, 1, 0, 0, 0])
    return ov


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_wrench_rejected_and_nothing_changes(model, bad):
    ov = _fresh(model)
    n, t = ov.n, ov.t_s
    with pytest.raises(SampleError, match="Fz is not finite"):
        ov.update(0.105, [0, 0, bad, 0, 0, 0])
    assert (ov.n, ov.t_s) == (n, t)
    ov.update(0.105, [0, 0, 1, 0, 0, 0])  # the stream goes on
    assert ov.n == n + 1


def test_non_finite_time_rejected(model):
    ov = _fresh(model)
    with pytest.raises(SampleError, match="time is nan"):
        ov.update(math.nan, [0] * 6)


@pytest.mark.parametrize("t", [0.1, 0.05])
def test_time_not_increasing_rejected(model, t):
    ov = _fresh(model)
    with pytest.raises(SampleError, match="does not increase"):
        ov.update(t, [0] * 6)
    assert ov.n == 20


def test_wrong_wrench_shape_rejected(model):
    ov = _fresh(model)
    with pytest.raises(SampleError, match="6 components"):
        ov.update(0.105, [0] * 5)


def test_gap_raises_by_default(model):
    ov = _fresh(model)
    with pytest.raises(SampleGapError, match="gap of 0.1 s"):
        ov.update(0.2, [0] * 6)
    assert ov.n == 20 and not ov.gaps


def test_gap_flagged_and_grid_samples_inside_invalid(model):
    trial = read_trial(FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S")
    keep = np.ones(trial.n_samples, dtype=bool)
    keep[800:840] = False  # 0.2 s missing inside Rotation (2.655 .. 5.23 s)
    ov = OnlineVerifier(model, period_s=trial.period_s, on_gap="flag")
    pending = list(zip(("Rotation", "Snap", "Mating"), trial.state_times_s[1:4], strict=True))
    for t, w in zip(trial.time_s[keep].tolist(), trial.wrench[keep], strict=True):
        while pending and pending[0][1] <= t:
            ov.enter_state(*pending.pop(0))
        ov.update(t, w)
    assert len(ov.gaps) == 1
    gap0, gap1 = ov.gaps[0]
    tr = ov.trace()
    t_rot = tr.observations["Rotation"]  # state lists; the grid is in the belief arrays
    assert len(t_rot) == 6
    rot_valid = tr.llb_beliefs["Rotation"][1]
    grid = ov._traces["Rotation"].t[:ov._traces["Rotation"].n]
    inside = (grid > gap0 + 0.0025) & (grid < gap1 - 0.0025)
    assert inside.sum() >= 35
    assert not rot_valid[inside].any()
    assert not tr.key_products["Rotation"].valid[inside].any()


def test_update_after_finalize_refused(model):
    trial = read_trial(FIXTURES / "SIME__XX+x0.0008-y0.006+r0.1443")
    res = replay(trial, model)
    with pytest.raises(SampleError, match="after finalize"):
        res.verifier.update(trial.t_end_s + 0.005, [0] * 6)


def test_state_cannot_go_back(model):
    ov = _fresh(model)
    ov.enter_state("Rotation", 0.1)
    with pytest.raises(SampleError, match="cannot go back"):
        ov.update(0.105, [0] * 6, state="Approach")


# ---------------------------------------------------------------------------------------------
# rcbht replay


def test_replay_cli_prints_timeline_and_final_verdict(capsys, model):
    from rcbht.cli import main

    d = FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S"
    assert main(["replay", str(d)]) == 0
    out = capsys.readouterr().out
    batch = model.predict(read_trial(d))
    assert f"final: {batch['verdict']}" in out
    for state in ("Approach", "Rotation", "Snap", "Mating"):
        assert f"success_so_far  {state}" in out


def test_replay_cli_json_and_bad_input(capsys, tmp_path):
    import json

    from rcbht.cli import main

    d = FIXTURES / "SIME__XX+x0.0008-y0.006+r0.1443"
    assert main(["replay", str(d), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["final"]["verdict"] == "failure"
    assert doc["timeline"][-1]["status"] == "failure"
    assert main(["replay", str(tmp_path / "missing")]) == 2
    assert main(["replay", str(d), "--speed", "-1"]) == 2
    bad = tmp_path / "bad"
    bad.mkdir()
    lines = (d / "R_Torques.dat").read_text().splitlines()
    lines[300], lines[301] = lines[301], lines[300]  # time goes backwards
    (bad / "R_Torques.dat").write_text("\n".join(lines) + "\n")
    (bad / "R_State.dat").write_text((d / "R_State.dat").read_text())
    capsys.readouterr()
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rcbht replay: error:" in err
