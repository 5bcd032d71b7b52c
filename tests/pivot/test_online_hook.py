"""The online pRCBHT in the loop (issue 8): R_Verdict.dat, the 'verifier says <state> failed'
predicate, and an injected deviation flagged before the trial ends."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pivot.online_hook import VERDICT_FILE, OnlineHook, VerifierSaysFailed, plot_verdict
from pivot.predicates import Signals
from rcbht.prcbht import load_bundled
from rcbht.trial import read_trial

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "authors"


@pytest.fixture(scope="module")
def model():
    return load_bundled()


def _signals(t: float, w: np.ndarray) -> Signals:
    return Signals(t=t, t_state=0.0, wrench_S=w, wrench_W=w, q=np.zeros(6))


def _feed(hook: OnlineHook, trial, until: float | None = None) -> None:
    names = ("Approach", "Rotation", "Snap", "Mating")
    times = list(trial.state_times_s[:4])
    for t, w in zip(trial.time_s.tolist(), trial.wrench, strict=True):
        if until is not None and t > until:
            break
        state = names[max(i for i, t0 in enumerate(times) if t0 <= t)]
        hook(_signals(t, w), state)


def test_hook_logs_every_sample_and_writes_r_verdict(tmp_path, model):
    trial = read_trial(FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S")
    hook = OnlineHook(model)
    _feed(hook, trial)
    final = hook.finish()
    assert final == {**model.predict(trial), "trial": "online"}
    path = hook.write(tmp_path)
    assert path.name == VERDICT_FILE
    rows = np.loadtxt(path, comments="#")
    assert rows.shape == (trial.n_samples, 7)
    np.testing.assert_allclose(rows[:, 0], trial.time_s, atol=5e-7)
    assert set(np.unique(rows[:, 1])) <= {0.0, 1.0}
    assert rows[-1, 1] == (1.0 if final["verdict"] == "success" else 0.0)
    assert [c.state for c in hook.changes][:4] == ["Approach", "Rotation", "Snap", "Mating"]


def test_bad_sample_is_recorded_as_rejected_not_absorbed(model):
    trial = read_trial(FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S")
    hook = OnlineHook(model)
    _feed(hook, trial, until=1.0)
    n = hook.verifier.n
    hook(_signals(1.005, np.full(6, np.nan)), "Approach")
    assert hook.verifier.n == n
    assert hook.rows[-1][1] == -1.0 and len(hook.rejected) == 1
    assert "not finite" in hook.rejected[0]


def test_predicate_follows_the_running_verdict(model):
    trial = read_trial(FIXTURES / "SIME__XX+x0.0008-y0.006+r0.1443")
    hook = OnlineHook(model)
    says_rot = VerifierSaysFailed(hook, "Rotation")
    says_any = VerifierSaysFailed(hook, None)
    sig = _signals(0.0, np.zeros(6))
    _feed(hook, trial)
    assert not says_rot(sig) and not says_any(sig)  # streaming: Rotation never completed
    hook.finish()  # the log ends in Rotation: the verdict is failure in Rotation
    assert says_rot(sig) and says_any(sig)
    assert not VerifierSaysFailed(hook, "Snap")(sig)
    assert says_rot.describe() == "verifier says Rotation failed"


@pytest.mark.slow
def test_injected_deviation_flagged_before_the_trial_ends(tmp_path, model):
    """dx = +4 mm: the snap never engages (ground truth), the run ends on the snap timeout;
    the online verifier says Rotation failed seconds before that, and its final verdict
    equals the batch verdict of the written folder."""
    from pivot.trial import TrialConfig, run_trial

    hook = OnlineHook(model)
    result = run_trial(TrialConfig(out_dir=tmp_path / "trial", dx=0.004), observers=[hook])
    assert result.outcome == "failure"
    final = hook.finish()
    first = hook.first_failing()
    assert first is not None and first.status == "failing"
    lead = result.duration_s - first.t_s
    assert lead >= 1.0, lead
    assert final["verdict"] == "failure"
    assert final == {**model.predict(result.folder), "trial": final["trial"]}
    hook.write(result.folder)
    png = plot_verdict(result.folder, tmp_path / "lead.png")
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_verifier_guard_aborts_the_trial_early(model):
    from pivot.automaton import Guard
    from pivot.trial import TrialConfig, run_trial

    hook = OnlineHook(model)
    guard = Guard(VerifierSaysFailed(hook, "Rotation"), "online verifier: Rotation failed")
    result = run_trial(TrialConfig(dx=0.004), observers=[hook], guards=[guard])
    assert result.abort_reason == "online verifier: Rotation failed"
    first = hook.first_failing()
    assert first is not None
    assert math.isclose(result.duration_s, first.t_s + 0.005, abs_tol=0.011)
