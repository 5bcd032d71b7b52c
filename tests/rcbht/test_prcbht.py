"""The pRCBHT model: per-state lists, training, verdicts, persistence, the paper's thresholds."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from rcbht.prcbht import PRCBHT, ModelError
from rcbht.state_llbs import AXES, STATES, LLBTrial, read_octave_llbs, state_lists, state_windows
from rcbht.svl import PAPER_THRESHOLDS
from rcbht.training import shipped_tables, train_tables

FX, CT, PS, PL, AL, SH = 1, 2, 3, 4, 5, 6  # deterministic llbehStruc codes


def llb_matrix(rows):
    """(m, 17) llbehStruc with label, T1S (col 13), T2E (col 16) from (label, start, end)."""
    out = np.zeros((len(rows), 17))
    for i, (lab, ts, te) in enumerate(rows):
        mid = 0.5 * (ts + te)
        out[i, [0, 12, 13, 14, 15, 16]] = [lab, ts, mid, mid, te, mid]
    return out


def make_trial(name, rng=None, times=(0.0, 1.0, 2.0, 2.5), t_end=3.5, ct=True):
    """Rotation FX, a CT at the start of Snap on Fx and My, FX to the end; jitter from rng."""
    j = (lambda: 0.0) if rng is None else (lambda: float(rng.uniform(-0.05, 0.05)))
    llbs = {}
    for axis in AXES:
        if axis in ("Fx", "My") and ct and len(times) > 2:
            c0, c1 = times[2] + j(), times[2] + 0.3 + j()
            rows = [(FX, 0.0, c0), (CT, c0, c1), (FX, c1, t_end)]
        else:
            a0 = 0.4 + j()
            rows = [(AL, 0.0, a0), (FX, a0, t_end)]
        llbs[axis] = llb_matrix(rows)
    return LLBTrial(name, llbs, tuple(times), t_end, 0.005)


def test_state_lists_split_an_llb_over_states_by_hand():
    w = state_windows((0.0, 1.0, 2.0, 2.5), 3.5)
    lists = state_lists(llb_matrix([(AL, 0.0, 0.4), (FX, 0.4, 2.2), (CT, 2.2, 3.5)]), w, 3.5)
    # FX 0.4-2.2 ends in Snap: Snap [2.0, 2.2], Rotation [1.0, 2.0]; AL ends in Approach;
    # CT 2.2-3.5 ends in Mating: Mating [2.5, 3.5] and Snap [2.2, 2.5].
    np.testing.assert_allclose(lists["Rotation"], [[0, 1.0, 2.0]])
    np.testing.assert_allclose(lists["Snap"], [[0, 2.0, 2.2], [1, 2.2, 2.5]])
    np.testing.assert_allclose(lists["Mating"], [[1, 2.5, 3.5]])
    capped = state_windows((0.0, 1.0, 2.0, 2.5), 3.5, mating_cap_s=0.5)
    assert capped["Mating"].end_s == 3.0
    lists = state_lists(llb_matrix([(FX, 0.0, 3.1), (AL, 3.1, 3.5)]), capped, 3.5)
    np.testing.assert_allclose(lists["Mating"], [[0, 2.5, 3.0]])  # AL after the cap: dropped


def test_training_formulas_by_hand():
    a = make_trial("a")
    tables = train_tables([a, a])
    rot = tables["Rotation"]
    fx = AXES.index("Fz")
    assert rot.mean_s[fx, 0] == pytest.approx(1.0)        # FX fills the 1 s Rotation
    assert rot.prior[fx, 0] == pytest.approx(1.0)
    assert np.all(rot.variance_s2 == 0.0)                   # identical trials
    snap = tables["Snap"]
    i = AXES.index("Fx")
    # Snap on Fx: CT 2.0-2.3 then FX 2.3-2.5: one change CT -> FX per trial, diagonal = K = 2
    np.testing.assert_allclose(snap.mean_s[i, :2], [0.2, 0.3])
    counts = snap.transition_counts[i]
    assert counts[0, 1] == 2 and counts[0, 0] == 2 and counts.sum() == 2 + 6 * 2
    np.testing.assert_allclose(snap.transition[i].sum(), 1.0)


@pytest.mark.parametrize("profile", ["rcbht-2016", "paper-2012", "shipped-2012"])
def test_single_trial_and_zero_variance_training(profile):
    a = make_trial("a")
    for trials in ([a], [a, make_trial("a2")]):  # one trial; two identical trials (var = 0)
        model = PRCBHT(profile).fit(trials)
        assert all(np.isfinite(v) for v in model.thresholds_.values())
        out = model.predict(a)
        assert out["verdict"] == "success", out
        for s in STATES:
            b = out["beliefs"][s]["belief"]
            assert np.isfinite(b) and 0.0 <= b <= 1.0
        tr = model.trace(a)
        for s in STATES:
            bel, _ = tr.llb_beliefs[s]
            assert np.all(np.isfinite(bel))
            np.testing.assert_allclose(bel.sum(axis=-1), 1.0)


@pytest.mark.parametrize("profile", ["rcbht-2016", "paper-2012"])
def test_failed_trial_that_never_reaches_snap(profile):
    rng = np.random.default_rng(0)
    model = PRCBHT(profile).fit([make_trial(f"s{i}", rng) for i in range(5)])
    failed = make_trial("f", times=(0.0, 1.0), t_end=1.8)
    out = model.predict(failed)
    assert out["verdict"] == "failure"
    for s in ("Snap", "Mating"):
        assert out["beliefs"][s]["belief"] == 0.0
        assert out["beliefs"][s]["status"] == "unreached"
        assert not out["beliefs"][s]["passed"]
    first_fail = next(s for s in STATES if not out["beliefs"][s]["passed"])
    assert out["failed_state"] == first_fail in ("Rotation", "Snap")
    proba = model.predict_proba(failed)
    assert proba["Snap"] == 0.0 and proba["Mating"] == 0.0
    # state times beyond the data end: nothing is reached, never NaN
    out = model.predict(make_trial("g", times=(0.0, 52.6), t_end=3.4))
    assert out["failed_state"] == "Rotation"
    assert out["beliefs"]["Rotation"]["status"] == "unreached"
    json.dumps(out, allow_nan=False)


def test_missing_ct_fails_snap_with_code_filter_and_table_ii_keys():
    # The code's filter scores each hypothesis with its own duration (a missing CT has x = 0,
    # likelihood 0). With the code's keys the CT factor only counts at a new running maximum
    # (E-44) and the paper's filter scores only the observed LLB's duration, so neither of
    # those would notice the missing CT; Table II keys use bel(CT) at every sample.
    rng = np.random.default_rng(1)
    model = PRCBHT("rcbht-2016", key_table="paper", ct_running_max=False)
    model.fit([make_trial(f"s{i}", rng) for i in range(5)])
    assert model.predict(make_trial("ok", rng))["verdict"] == "success"
    out = model.predict(make_trial("noct", rng, ct=False))
    assert out["verdict"] == "failure" and out["failed_state"] == "Snap"


def test_json_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    model = PRCBHT("paper-2012", window=50).fit([make_trial(f"s{i}", rng) for i in range(4)])
    path = model.save(tmp_path / "m.json")
    raw = json.loads(path.read_text())
    assert raw["format_version"] == 1 and raw["profile"] == "paper-2012"
    assert len(raw["training"]["manifest_sha256"]) == 64
    assert raw["settings"]["window"] == 50
    loaded = PRCBHT.load(path)
    assert loaded.to_json() == model.to_json()
    probe = make_trial("probe", rng)
    assert loaded.predict(probe) == model.predict(probe)
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ModelError, match="bad.json"):
        PRCBHT.load(tmp_path / "bad.json")


def test_manifest_hash_depends_on_training_set():
    rng = np.random.default_rng(3)
    trials = [make_trial(f"s{i}", rng) for i in range(3)]
    h1 = PRCBHT().fit(trials).training_["manifest_sha256"]
    h2 = PRCBHT().fit(trials[::-1]).training_["manifest_sha256"]
    h3 = PRCBHT().fit(trials[:2]).training_["manifest_sha256"]
    assert h1 == h2 != h3


def test_cv_profile_chooses_inside_training_data():
    rng = np.random.default_rng(4)
    succ = [make_trial(f"s{i}", rng) for i in range(4)]
    fail = [make_trial(f"f{i}", rng, ct=False) for i in range(3)]
    fail += [make_trial("f_short", times=(0.0, 1.0), t_end=1.8)]
    model = PRCBHT("cv", cv_folds=2).fit(succ + fail, ["success"] * 4 + ["failure"] * 4)
    res = model.cv_results_
    assert res["n_successes"] == 4 and res["n_failures"] == 4
    assert res["best_score"] == max(r["score"] for r in res["scores"])
    assert model.settings_.filter == res["chosen"]["filter"]
    assert model.predict(make_trial("probe", rng))["verdict"] == "success"


def test_shipped_tables_match_appendix_d():
    t = shipped_tables()
    assert t["Rotation"].prior[0, 0] == 0.5892805435917641
    assert t["Mating"].prior[AXES.index("Fy"), 2] == 0.21488252586060094
    assert shipped_tables("paper-2012")["Mating"].prior[1, 2] == 0.11681957186544348
    for s in STATES:
        np.testing.assert_allclose(t[s].transition.sum(axis=(1, 2)), 1.0)
    assert t["Mating"].transition[5, 0, 0] == pytest.approx(1 / 6)


def first_sims_successes(shared_data, n=7):
    root = shared_data / "hiro_sim"
    with open(root / "manifest.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["source"] == "SIM_HIRO_ONE_SA_SUCCESS"
                and r["label"] == "success" and r["n_state_times"] == "4"]
    rows.sort(key=lambda r: r["trial_id"])
    return [root / r["trial_id"] for r in rows[:n]]


@pytest.mark.shared
def test_paper_thresholds_from_shipped_tables(shared_data):
    """Shipped tables + paper recursive Gaussian filter + code keys + max over 100 samples,
    theta from the first 7 SIMS successes with four state times: the paper's ~0.27/0.51/0.74."""
    trials = [read_octave_llbs(p) for p in first_sims_successes(shared_data)]
    model = PRCBHT("shipped-2012", filter="paper", key_table="code", statistic="max",
                   window=100).fit(trials)
    for s in STATES:
        assert abs(model.thresholds_[s] - PAPER_THRESHOLDS[s]) <= 0.05, model.thresholds_


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "authors"


def test_verify_with_the_bundled_prcbht_model(capsys):
    """``rcbht verify --model <bundled pRCBHT>`` on the shipped fixture trials, LLBs from our
    taxonomy."""
    from rcbht.cli import main
    from rcbht.prcbht_cli import bundled_model_path

    assert bundled_model_path().is_file()
    bundled = PRCBHT.load(bundled_model_path())
    assert bundled.settings_.tables == "shipped" and bundled.training_["n_successes"] == 7
    # (the default of `rcbht verify` is now the bundled SnapVerifier, issue 13)
    assert main(["verify", str(FIXTURES), "--json", "--model", str(bundled_model_path())]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {v["trial"] for v in out} == {p.name for p in FIXTURES.iterdir() if p.is_dir()}
    by_name = {v["trial"]: v for v in out}
    # the SIME failure stops before Snap: explicit unreached states, failure
    sime = by_name["SIME__XX+x0.0008-y0.006+r0.1443"]
    assert sime["verdict"] == "failure"
    assert sime["beliefs"]["Mating"]["status"] == "unreached"
    for v in out:
        assert v["verdict"] in ("success", "failure")
        assert v["failed_state"] in (None, "Rotation", "Snap", "Mating")
        assert (v["verdict"] == "success") == (v["failed_state"] is None)


@pytest.mark.slow
@pytest.mark.shared
def test_paper_thresholds_through_our_taxonomy(shared_data):
    """The same thresholds with the LLBs of rcbht.taxonomy.analyze instead of the oracle's."""
    paths = first_sims_successes(shared_data)
    ours = PRCBHT("shipped-2012").fit([str(p) for p in paths])
    oracle = PRCBHT("shipped-2012", llb_source="octave").fit(paths)
    for s in STATES:
        assert ours.thresholds_[s] == pytest.approx(oracle.thresholds_[s], abs=1e-9)
        assert abs(ours.thresholds_[s] - PAPER_THRESHOLDS[s]) <= 0.05


def test_belief_plots_are_written(tmp_path):
    from rcbht.plot_beliefs import plot_hlb_beliefs, plot_llb_beliefs

    rng = np.random.default_rng(5)
    model = PRCBHT("paper-2012").fit([make_trial(f"s{i}", rng) for i in range(3)])
    for trial in (make_trial("ok", rng), make_trial("f", times=(0.0, 1.0), t_end=1.8)):
        tr = model.trace(trial)
        a = plot_llb_beliefs(tr, tmp_path / f"{trial.name}_llb.png")
        b = plot_hlb_beliefs(tr, model.thresholds_, model.settings_.window,
                             tmp_path / f"{trial.name}_hlb.png", model.judge(tr))
        assert a.stat().st_size > 5000 and b.stat().st_size > 5000
    assert not list(tmp_path.glob("*.tmp.png"))
