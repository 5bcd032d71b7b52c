"""Diagnose-and-retry recovery (issue 11): options, a recovered failing case, safety."""

from __future__ import annotations

import json

import pytest

from pivot.cli import main
from pivot.recovery import RecoveryPolicy, bundled_diagnoser_path, run_with_recovery
from pivot.trial import TrialConfig


def test_policy_rejects_bad_values():
    with pytest.raises(ValueError, match="max_retries"):
        RecoveryPolicy(max_retries=-1)
    with pytest.raises(ValueError, match="min_confidence"):
        RecoveryPolicy(min_confidence=1.5)


def test_cli_bad_recover_options_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--recover", "--max-retries", "-1", "--out", str(out)]) == 2
    assert "max_retries" in capsys.readouterr().err
    bad = tmp_path / "m.json"
    bad.write_text("{}")
    assert main(["run", "--recover", "--diagnoser", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "m.json" in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_a_failing_case_is_recovered_safely(tmp_path):
    """dyaw = 0.3 rad fails nominally (snap timeout); the retry with the diagnosed yaw
    corrected succeeds, within N retries, no retry above the wrench limit; with an
    unreachable confidence bar the same failure aborts with the reason instead."""
    from rcbht.diagnosis import DeviationDiagnoser

    diagnoser = DeviationDiagnoser.load(bundled_diagnoser_path())
    cfg = TrialConfig(out_dir=tmp_path / "rec", dyaw=0.3, seed=4)
    res = run_with_recovery(cfg, diagnoser, RecoveryPolicy(max_retries=2))
    assert res.attempts[0].result.outcome == "failure"
    assert res.outcome == "success"
    assert 2 <= res.n_attempts <= 3
    for a in res.attempts[1:]:
        assert a.result.abort_reason is None or "wrench" not in a.result.abort_reason
        peak = a.result.peak_forces()
        assert (peak["Fx"] ** 2 + peak["Fy"] ** 2 + peak["Fz"] ** 2) ** 0.5 \
            <= a.result.profile.wrench_limit_N
    log = json.loads((tmp_path / "rec" / "recovery.json").read_text())
    assert [a["decision"] for a in log["attempts"]][-1] == "stop"
    assert log["attempts"][0]["diagnosis"]["type"] == "yaw"
    assert (tmp_path / "rec" / "attempt_1" / "R_State.dat").is_file()
    assert log["extra_time_s"] > 0

    careful = run_with_recovery(TrialConfig(out_dir=tmp_path / "careful", dyaw=0.3, seed=4),
                                diagnoser, RecoveryPolicy(min_confidence=1.0))
    assert careful.n_attempts == 1 and careful.outcome == "failure"
    assert careful.attempts[0].decision == "abort"
    assert careful.stop_reason.startswith("low-confidence diagnosis")
