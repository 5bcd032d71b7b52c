"""`snapsense report`: metrics by hand-computed numbers, and the end-to-end report on a sweep."""

from __future__ import annotations

import argparse
import json

import pytest

from pivot.report import (
    TrialVerdict,
    add_report_arguments,
    balanced_accuracy,
    brier_score,
    evaluate_sweep,
    failed_state_accuracy,
    report_command,
    split_train_test,
)
from pivot.sweep import SweepError, SweepPlan, run_sweep
from tests.pivot.test_sweep import PLAN, FakeTrial


def _verdict(outcome, failed, verdict, predicted, p=0.5):
    return TrialVerdict("trial_00000", 0.0, 0.0, 0.0, outcome, failed, verdict, p, predicted)


def test_metrics_by_hand():
    assert brier_score([1.0, 0.8, 0.1], ["success", "success", "failure"]) == pytest.approx(
        (0 + 0.04 + 0.01) / 3)
    # recall 2/3 on success and 1/1 on failure
    said = ["success", "success", "failure", "failure"]
    truth = ["success", "success", "success", "failure"]
    assert balanced_accuracy(said, truth) == pytest.approx((2 / 3 + 1) / 2)
    verdicts = [_verdict("failure", "Snap", "failure", "Snap"),
                _verdict("failure", "Rotation", "failure", "Snap"),
                _verdict("failure", "Snap", "success", None),  # missed failure names nothing
                _verdict("success", None, "success", None)]
    assert failed_state_accuracy(verdicts) == pytest.approx(1 / 3)
    assert failed_state_accuracy(verdicts[3:]) is None


def test_split_is_stratified_seeded_and_disjoint():
    outcomes = ["success"] * 14 + ["failure"] * 6
    train, test = split_train_test(outcomes, 0.5, seed=3)
    assert sorted([*train, *test]) == list(range(20)) and len(test) == 10
    assert sum(outcomes[i] == "failure" for i in test) == 3
    assert (train.tolist(), test.tolist()) == tuple(x.tolist() for x in
                                                    split_train_test(outcomes, 0.5, seed=3))
    with pytest.raises(SweepError, match="at least 2 successes and 2 failures"):
        split_train_test(["success"] * 9 + ["failure"], 0.5, seed=0)


@pytest.fixture(scope="module")
def fake_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 24}), out, runner=FakeTrial(crash_ids=(5,)),
              progress=False)
    return out


def test_report_on_a_sweep_writes_figures_predictions_model_and_envelope(fake_sweep, tmp_path):
    report = evaluate_sweep(fake_sweep, out_dir=tmp_path / "r", progress=False)
    assert report.n_trials == 24 and report.n_excluded == 1  # the crashed trial
    assert report.n_train + report.n_test == 23 and report.n_test_failures >= 2
    # in the fake trials the state file separates the outcomes: a verifier must be perfect
    assert report.accuracy == 1.0 and report.balanced_accuracy == 1.0
    assert report.brier <= 0.05 and report.failed_state_accuracy == 1.0
    saved = json.loads((tmp_path / "r" / "report.json").read_text())
    assert saved["accuracy"] == report.accuracy and saved["confusion"] == report.confusion
    rows = (tmp_path / "r" / "predictions.csv").read_text().splitlines()
    assert len(rows) == 1 + report.n_test and rows[0].startswith("trial_id,")
    assert (tmp_path / "r" / "envelope.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "r" / "model.json").read_text())["format"].endswith(
        "SnapVerifier")


def _report_cli(argv):
    parser = argparse.ArgumentParser(prog="snapsense report")
    add_report_arguments(parser)
    return report_command(parser.parse_args(argv))


def test_report_command_json_and_bad_input(fake_sweep, tmp_path, capsys):
    assert _report_cli([str(fake_sweep), "--out", str(tmp_path / "r"), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert {"accuracy", "balanced_accuracy", "brier", "failed_state_accuracy"} <= set(figures)
    assert _report_cli([str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "no sweep manifest" in err and err.count("\n") == 1
    assert _report_cli([str(fake_sweep), "--test-fraction", "1.5"]) == 2
    assert "--test-fraction" in capsys.readouterr().err


def test_report_feature_states_reach_the_verifier(fake_sweep, tmp_path, capsys):
    from rcbht.features import feature_state

    assert _report_cli([str(fake_sweep), "--out", str(tmp_path / "r"), "--json",
                        "--feature-states", "Snap", "Mating"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["model"].endswith("features of Snap Mating")
    saved = json.loads((tmp_path / "r" / "model.json").read_text())
    assert saved["params"]["feature_states"] == ["Snap", "Mating"]
    assert {feature_state(n) for n in saved["feature_names"]} <= {"Snap", "Mating", None}
    with pytest.raises(SystemExit) as exc:  # argparse: one line, exit 2
        _report_cli([str(fake_sweep), "--feature-states", "Seated"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and "--feature-states" in err
