"""In-loop recovery (issue 11): the declared Recover state, options, a recovered failing case,
safety (wrench limit during a retry, low-confidence diagnosis aborts with the reason)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from pivot.automaton import ABORT, Automaton, Guard, State, Transition
from pivot.cli import main
from pivot.deviations import Deviation
from pivot.logs import TrialLog
from pivot.predicates import Signals, time_in_attempt, time_in_state, value
from pivot.profiles import get_profile
from pivot.recovery import InLoopRecovery, RecoveryPolicy, attempt_trial, bundled_diagnoser_path
from pivot.trial import ApproachTargets, TrialConfig, run_trial
from tests.pivot.test_sweep import PLAN, FakeTrial


def _sig(t, t_state=0.0, **values):
    z = np.zeros(6)
    return Signals(t=t, t_state=t_state, wrench_S=z, wrench_W=z, q=np.zeros(6), values=values)


def test_policy_rejects_bad_values():
    with pytest.raises(ValueError, match="max_retries"):
        RecoveryPolicy(max_retries=-1)
    with pytest.raises(ValueError, match="min_confidence"):
        RecoveryPolicy(min_confidence=1.5)
    with pytest.raises(ValueError, match="backoff_m"):
        RecoveryPolicy(backoff_m=-0.01)


def test_cli_bad_recover_options_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--recover", "--max-retries", "-1", "--out", str(out)]) == 2
    assert "max_retries" in capsys.readouterr().err
    bad = tmp_path / "m.json"
    bad.write_text("{}")
    assert main(["run", "--recover", "--diagnoser", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "m.json" in err and len(err.splitlines()) == 1
    assert main(["run", "--recover", "--recover-verifier", str(tmp_path / "none.json"),
                 "--out", str(out)]) == 2
    assert "none.json" in capsys.readouterr().err
    assert main(["run", "--recover", "--min-confidence", "1.5", "--out", str(out)]) == 2
    assert "min_confidence" in capsys.readouterr().err
    assert main(["run", "--online", "--online-abort", "Snap", "--online-max-belief", "2",
                 "--out", str(out)]) == 2
    assert "--online-max-belief" in capsys.readouterr().err
    assert main(["run", "--online-max-belief", "0.3", "--out", str(out)]) == 2
    assert "needs --online-abort" in capsys.readouterr().err
    assert not out.exists()
    sweep = tmp_path / "sweep"
    assert main(["sweep", "--out", str(sweep), "--n", "1", "--recover", "--diagnoser",
                 str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("snapsense sweep: error: --recover:") and "m.json" in err
    assert not (sweep / "trial_00000").exists()


def test_guard_to_a_recover_state_and_attempt_time():
    """A guard may target a state other than Abort (never firing in it); a transition into
    Abort records its label as the abort reason; re-entering the initial state starts an
    attempt whose clock the runner exposes as t_attempt_s."""
    states = [
        State("Approach", transitions=[Transition(time_in_attempt() > 1.0, "Done", "done")]),
        State("Recover", transitions=[Transition(time_in_state() > 0.5, "Approach", "retry"),
                                      Transition(value("give_up") > 0.5, ABORT, "gave up")]),
        State("Done", terminal=True),
    ]
    a = Automaton(states, "Approach",
                  guards=[Guard(value("fail") > 0.5, "sensed failure", target="Recover")])
    a.start(_sig(0.0))
    assert a.evaluate(_sig(0.5, 0.5, fail=1.0)).name == "Recover"
    assert a.evaluate(_sig(0.6, 0.1, fail=1.0)) is None  # not re-fired inside Recover
    assert a.evaluate(_sig(1.2, 0.7)).name == "Approach"
    assert a.attempt_start_s == 1.2 and a.n_attempts == 2
    assert a.time_in_attempt(2.0) == pytest.approx(0.8)
    # the attempt clock (not the trial clock) gates the initial state's transition
    assert a.evaluate(_sig(1.5, 0.3, t_attempt_s=a.time_in_attempt(1.5))) is None
    assert a.evaluate(_sig(2.3, 1.1, t_attempt_s=a.time_in_attempt(2.3))).name == "Done"
    b = Automaton(states, "Approach",
                  guards=[Guard(value("fail") > 0.5, "sensed failure", target="Recover")])
    b.start(_sig(0.0))
    b.evaluate(_sig(0.1, fail=1.0))
    b.evaluate(_sig(0.2, give_up=1.0))
    assert b.aborted and b.abort_reason == "gave up"
    with pytest.raises(ValueError, match="unknown target state 'Nowhere'"):
        Automaton(states, "Approach", guards=[Guard(value("x") > 0, "x", target="Nowhere")])


def test_retarget_with_an_exact_estimate_restores_the_nominal_target():
    p = get_profile("paper")
    wps = np.asarray(p.waypoints, float)
    start = np.array([0.30, -0.17, 0.10, 0.0, -1.2, 0.0])
    nominal = ApproachTargets(p, start, Deviation(), wps)
    for dev in (Deviation(0.006, 0.0, 0.0), Deviation(0.0, -0.004, 0.0),
                Deviation(0.0, 0.0, 0.2)):
        tg = ApproachTargets(p, start, dev, wps)
        t_end = wps[-1, 0] + 1.0
        assert not np.allclose(tg.approach(t_end)[0], nominal.approach(t_end)[0]) or \
            not np.allclose(tg.approach(t_end)[1], nominal.approach(t_end)[1])
        tg.retarget(20.0, start, dev)
        nominal.retarget(20.0, start, Deviation())
        for t in (20.0, 22.0, 23.5, 30.0):
            pa, Ra = tg.approach(t)
            pb, Rb = nominal.approach(t)
            assert np.allclose(pa, pb, atol=1e-12) and np.allclose(Ra, Rb, atol=1e-12)
        assert np.allclose(tg.insertion(30.0)[0], nominal.insertion(30.0)[0], atol=1e-12)
        assert np.allclose(tg.insertion(30.0)[1], nominal.insertion(30.0)[1], atol=1e-12)


def test_attempt_trial_is_relative_to_the_attempt_start():
    log = TrialLog()
    for k in range(40):
        t = round(k * 0.005, 9)
        log.append(t, np.full(6, 0.1234567 * k), np.zeros(6), np.zeros(6), np.zeros(6), "x")
    tr = attempt_trial(log, 20, 0.1, [("Approach", 0.1), ("Rotation", 0.15)],
                       (0.2, np.ones(6)))
    assert tr.time_s[0] == 0.0 and tr.time_s[-1] == pytest.approx(0.1)
    assert tr.state_times_s == (0.0, 0.05)
    assert tr.wrench[0, 0] == float(f"{0.1234567 * 20:g}")
    assert tr.wrench.shape == (21, 6)


def _diagnosis(kind: str, value: float, p: float, estimate=(0.0, 0.0, 0.0),
               sigma=(0.0, 0.0, 0.0)):
    from rcbht.diagnosis import Diagnosis

    probs = {k: (p if k == kind else (1 - p) / 2) for k in ("x", "y", "yaw")}
    return Diagnosis("t", kind, probs, 1 if value >= 0 else -1, 1.0, abs(value), 0.001,
                     "rad" if kind == "yaw" else "m", [], estimate=estimate,
                     estimate_sigma=sigma)


class _FixedDiagnoser:
    """A stand-in diagnoser returning one fixed diagnosis (type, signed value, confidence)."""

    use_beliefs = False

    def __init__(self, kind: str, value: float, p: float):
        self.kind, self.value, self.p = kind, value, p

    def diagnose(self, item):
        return _diagnosis(self.kind, self.value, self.p)


def test_correction_uses_the_significant_components_of_the_joint_estimate():
    sigma = (0.0004, 0.0004, 0.002)
    d = _diagnosis("yaw", -0.29, 0.9, estimate=(-0.0052, -0.0003, -0.29), sigma=sigma)
    joint = InLoopRecovery(_FixedDiagnoser("x", 0, 1), RecoveryPolicy())
    assert joint._correction_step(d) == (-0.0052, 0.0, -0.29)  # dy within 3 sigma: kept 0
    dominant = InLoopRecovery(_FixedDiagnoser("x", 0, 1), RecoveryPolicy(correct="dominant"))
    assert dominant._correction_step(d) == (0.0, 0.0, -0.29)
    small = _diagnosis("yaw", 0.15, 0.9, estimate=(-0.001, -0.001, 0.15), sigma=sigma)
    assert joint._correction_step(small) == (0.0, 0.0, 0.15)  # 1 mm: below min_correction
    no_joint = _diagnosis("x", 0.006, 0.9)  # a model without a joint estimate
    assert joint._correction_step(no_joint) == (0.006, 0.0, 0.0)
    with pytest.raises(ValueError, match="correct"):
        RecoveryPolicy(correct="all")


@pytest.mark.slow
def test_a_failing_case_is_recovered_in_one_run(tmp_path):
    """dyaw = 0.3 rad fails nominally (snap timeout); in one continuous run the automaton
    enters Recover, diagnoses yaw, backs off and succeeds on the retry; R_State.dat holds the
    last attempt's four states and still parses with rcbht's reader; no sample of the retry
    or the back-off above the wrench limit."""
    from rcbht.diagnosis import DeviationDiagnoser
    from rcbht.trial import read_trial

    nominal = run_trial(TrialConfig(dyaw=0.3, seed=4))
    assert nominal.outcome == "failure"
    rec = InLoopRecovery(DeviationDiagnoser.load(bundled_diagnoser_path()),
                         RecoveryPolicy(max_retries=2))
    res = run_trial(TrialConfig(out_dir=tmp_path / "rec", dyaw=0.3, seed=4), recovery=rec)
    assert res.outcome == "success"
    log = json.loads((tmp_path / "rec" / "trial.json").read_text())["recovery"]
    assert 2 <= log["n_attempts"] <= 3
    first = log["attempts"][0]
    assert first["failure_sensed"] == "snap timeout" and first["decision"] == "retry"
    assert first["diagnosis"]["type"] == "yaw" and first["decision_time_s"] > 0
    assert log["attempts"][-1]["failure_sensed"] is None
    limit = res.profile.wrench_limit_N
    for a in log["attempts"][1:]:
        assert a["peak_force_N"] <= limit
    assert first["backoff_peak_force_N"] <= limit
    trial = read_trial(tmp_path / "rec")
    last_start = log["attempts"][-1]["t_start_s"]
    assert len(trial.state_times_s) == 4 and trial.state_times_s[0] == last_start
    assert trial.t_end_s == pytest.approx(res.duration_s)
    assert [n for n, _ in res.state_times] == ["Approach", "Rotation", "Snap", "Mating"]


@pytest.mark.slow
def test_low_confidence_aborts_and_a_wrong_retry_stops_at_the_wrench_limit(tmp_path):
    """A diagnosis below the confidence bar, or beyond the deviation limits, aborts at once
    with the reason (one attempt, no back-off); a confident but wrong diagnosis (x -10 mm for
    a yaw failure) sends the retry into the tray, and the wrench-limit guard aborts it at the
    first sample above 60 N."""
    low = InLoopRecovery(_FixedDiagnoser("yaw", 0.3, 0.4), RecoveryPolicy(min_confidence=0.5))
    res = run_trial(TrialConfig(dyaw=0.3, seed=4), recovery=low)
    assert res.outcome == "failure" and res.abort_reason.startswith(
        "recovery: low-confidence diagnosis (yaw +1, confidence 0.40 < 0.5)")
    assert res.recovery["n_attempts"] == 1
    assert res.recovery["attempts"][0]["decision"] == "abort"

    absurd = InLoopRecovery(_FixedDiagnoser("y", 0.5, 0.99), RecoveryPolicy())
    res = run_trial(TrialConfig(dyaw=0.3, seed=4), recovery=absurd)
    assert res.abort_reason.startswith("recovery: implausible diagnosis (dx +0, dy +0.5")
    assert res.recovery["n_attempts"] == 1

    wrong = InLoopRecovery(_FixedDiagnoser("x", -0.01, 0.99), RecoveryPolicy(max_retries=1))
    res = run_trial(TrialConfig(dyaw=0.3, seed=4), recovery=wrong)
    limit = res.profile.wrench_limit_N
    assert res.recovery["n_attempts"] == 2
    assert res.abort_reason == f"wrench above the {limit:g} N limit"
    assert res.recovery["stop_reason"].startswith("aborted by a guard")
    start = int(round(res.recovery["attempts"][1]["t_start_s"] / 0.005))
    f = np.linalg.norm(res.wrench_S[start:, :3], axis=1)
    assert (f[:-1] <= limit).all() and f[-1] > limit  # aborted on the first sample above


@dataclass(frozen=True)
class Recovering(FakeTrial):
    """FakeTrial plus a recovery record: |dx| > 5 mm retries once, and succeeds if dx > 0."""

    def __call__(self, spec, trial_dir):
        super().__call__(spec, trial_dir)
        path = trial_dir / "trial.json"
        j = json.loads(path.read_text())
        retried = abs(spec.dx_m) > 0.005
        if retried and spec.dx_m > 0:
            j.update(outcome="success", failed_state=None)
        j["recovery"] = {"n_attempts": 2 if retried else 1,
                         "t_last_attempt_s": 12.5 if retried else 0.0}
        path.write_text(json.dumps(j))


def test_sweep_manifest_and_report_compare_with_recovery(tmp_path, capsys):
    """A sweep with a recovery strategy gains the attempts / recovered / extra_s columns (a
    nominal one does not); `snapsense report A --compare B` gives the success rate in the
    common box for each, the trial-by-trial changes and the extra time per recovered trial."""
    from dataclasses import replace

    from pivot.report import compare_envelopes
    from pivot.sweep import read_manifest, run_sweep

    nominal, recover = tmp_path / "nominal", tmp_path / "recover"
    run_sweep(PLAN, nominal, runner=FakeTrial(), progress=False)
    run_sweep(replace(PLAN, strategy={"recover": True, "max_retries": 2}), recover,
              runner=Recovering(), progress=False)
    assert "attempts" not in read_manifest(nominal)[0]
    rows = read_manifest(recover)
    assert {"attempts", "recovered", "extra_s"} <= set(rows[0])
    a_rows = read_manifest(nominal)
    n_fail_pos = sum(float(r["dx_m"]) > 0.005 for r in a_rows)
    n_ok = sum(r["outcome"] == "success" for r in a_rows)
    assert n_fail_pos > 0
    cmp = compare_envelopes(nominal, recover)
    assert cmp.paired and cmp.n_success_to_failure == 0
    assert cmp.n_failure_to_success == n_fail_pos
    assert cmp.nominal.success_rate_in_box == pytest.approx(n_ok / PLAN.n, abs=1e-4)
    assert cmp.recover.success_rate_in_box == pytest.approx((n_ok + n_fail_pos) / PLAN.n,
                                                            abs=1e-4)
    assert cmp.recover.n_recovered == n_fail_pos and cmp.recover.extra_s_per_recovery == 12.5
    assert (recover / "compare" / "envelope_compare.png").stat().st_size > 1000
    assert main(["report", str(nominal), "--compare", str(recover), "--json",
                 "--box", "0", "0.01", "-0.005", "0.005", "-0.3", "0.3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["box"]["dx"] == [0.0, 0.01]
    assert out["recover"]["n_in_box"] == sum(float(r["dx_m"]) >= 0 for r in a_rows)
    assert main(["report", str(nominal), "--box", "0", "1", "0", "1", "0", "1"]) == 2
    assert "--box needs --compare" in capsys.readouterr().err


def test_online_hook_restarts_its_verifier_on_a_retry():
    """With --online and --recover: no verdict rows while in Recover, a fresh verifier at the
    retry's Approach (no sample rejected for 'going back'), times on the run's clock."""
    from pivot.online_hook import OnlineHook

    hook = OnlineHook()
    rng = np.random.default_rng(0)
    plan = [("Approach", 0.0, 1.0), ("Rotation", 1.0, 2.0), ("Recover", 2.0, 2.5),
            ("Approach", 2.5, 3.5)]
    for state, t0, t1 in plan:
        for k in range(int(round((t1 - t0) / 0.005))):
            t = round(t0 + k * 0.005, 9)
            w = rng.normal(size=6)
            hook(Signals(t=t, t_state=t - t0, wrench_S=w, wrench_W=w, q=np.zeros(6)), state)
    assert hook.rejected == [] and hook.attempt == 1
    times = [r[0] for r in hook.rows]
    assert not any(2.0 <= t < 2.5 for t in times) and times[-1] == pytest.approx(3.495)
    assert hook.verifier.state_times_s[0] == 2.5


def test_retry_start_attitude_is_the_rpy_nearest_the_first_waypoint():
    """A part tilted just past flat reads roll, yaw near pi from rpy_from_rot; the retry's
    Approach must start from the equivalent triple nearest the waypoint (no half-turn swing)."""
    from pivot.waypoints import rot_from_rpy, rpy_near

    R = rot_from_rpy(2.989, -1.449, 3.075)
    near = rpy_near(R, [0.0, -1.3281, 0.0])
    assert np.allclose(rot_from_rpy(*near), R, atol=1e-12)
    assert np.all(np.abs(near - [0.0, -1.3281, 0.0]) < 0.4)
    plain = np.array([0.1, -1.2, -0.2])
    assert np.allclose(rpy_near(rot_from_rpy(*plain), [0.0, -1.3281, 0.0]), plain)


class _SaysFailureOnce:
    """A stand-in Mating-end verifier: failure (P = 0) on its first call, then success."""

    threshold_ = 0.5

    def __init__(self):
        self.calls = 0

    def predict_proba(self, trials):
        self.calls += 1
        p = 0.0 if self.calls == 1 else 1.0
        return np.array([[1 - p, p]])


@pytest.mark.slow
def test_a_wrong_failure_verdict_backs_off_into_the_held_part_and_stops():
    """A failure verdict at the end of Mating enters Recover. On the nominal run (a success the
    stand-in verifier calls a failure) the diagnosis reads a small x offset confidently and
    decides a retry, but the back-off pulls on the snapped part: past 25 N against its
    direction it returns to its start pose and the run ends, no retry — the success stays."""
    from rcbht.diagnosis import DeviationDiagnoser

    verifier = _SaysFailureOnce()
    rec = InLoopRecovery(DeviationDiagnoser.load(bundled_diagnoser_path()), RecoveryPolicy(),
                         verifier=verifier)
    res = run_trial(TrialConfig(seed=4), recovery=rec)
    first = res.recovery["attempts"][0]
    assert verifier.calls == 1 and first["verdict_at_mating_end"]["failed"]
    assert first["failure_sensed"] == "verifier: failure at the end of Mating"
    assert first["backoff_resisted"] and first["decision"] == "stop"
    assert res.end_reason == "recovery: back-off resisted, returned"
    assert res.outcome == "success" and res.recovery["n_attempts"] == 1
    assert first["backoff_peak_force_N"] < res.profile.wrench_limit_N
