"""Mating's retention check (profile ``paper-pull-test``): an engaged cover pulls on the wrist
when the TCP lifts, a cover resting on the rim rises with the hand; the check leaves a
snapped cover seated."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from pivot.profiles import get_profile
from pivot.templates import PullTestTemplate
from pivot.trial import TrialConfig, run_trial

# the cover's near lip lands on the near rim, 1.27 mm above the seat, no hook engaged (a
# sweep trial of issue 7: its wrench in Mating is that of a seated cover)
LIP_ON_RIM = dict(dx=-0.0012532713515251651, dy=0.00036798832300060876,
                  dyaw=0.0009127658459486413, seed=2597908252)


def _mating_min_fz(result) -> float:
    t_mating = dict(result.state_times)["Mating"]
    return float(result.wrench_W[result.time_s >= t_mating, 2].min())


class _Tcp:
    def position(self):
        return np.array([0.1, 0.2, 0.3])

    def rotation(self):
        return np.eye(3)


class _Rig:
    tcp = _Tcp()


def test_lift_rises_to_its_height_at_half_time_and_returns():
    template = PullTestTemplate.__new__(PullTestTemplate)  # the profile only: no controller
    template.rig, template.lift, template.duration, template._t0 = _Rig(), 0.0025, 0.6, None
    template.enter(10.0)
    lifts = [template.lift_at(10.0 + dt) for dt in (0.0, 0.15, 0.3, 0.45, 0.6, 0.9)]
    assert lifts[0] == 0.0 and lifts[2] == pytest.approx(0.0025)
    assert lifts[1] == pytest.approx(0.00125) and lifts[3] == pytest.approx(0.00125)
    assert lifts[4] == pytest.approx(0.0, abs=1e-15) and lifts[5] == 0.0
    p, R = template._offset_target(10.3)
    assert np.allclose(p, [0.1, 0.2, 0.3025]) and np.allclose(R, np.eye(3))


@pytest.mark.parametrize("kw, message", [({"lift_m": -0.001}, "lift_m"),
                                         ({"duration_s": 0.0}, "duration_s")])
def test_bad_pull_parameters_name_themselves(kw, message):
    with pytest.raises(ValueError, match=message):
        PullTestTemplate(None, **kw)


def test_pull_longer_than_mating_is_refused():
    profile = get_profile("paper-pull-test").replace(mating_pull_test_s=1.5)
    with pytest.raises(ValueError, match="mating_pull_test_s"):
        run_trial(TrialConfig(profile=profile, max_time_s=0.1))


@pytest.fixture(scope="module")
def pulled(tmp_path_factory):
    """`snapsense run --profile paper-pull-test --json` of the nominal run and of the
    lip-on-rim trial: (printed summary, trial folder) of each."""
    from pivot.cli import main

    runs = {}
    for name, kw in (("seated", {"seed": 0}), ("on_rim", LIP_ON_RIM)):
        folder = tmp_path_factory.mktemp(name) / "trial"
        argv = ["run", "--out", str(folder), "--profile", "paper-pull-test", "--json"]
        for key, value in kw.items():
            argv += [f"--{key}", repr(value)]
        capture = io.StringIO()
        with contextlib.redirect_stdout(capture):
            assert main(argv) == 0
        runs[name] = (json.loads(capture.getvalue().strip().splitlines()[-1]), folder)
    return runs


def _logged_mating_min_fz(folder) -> float:
    wrench = np.loadtxt(folder / "R_Torques.dat")
    t_mating = float(np.loadtxt(folder / "R_State.dat", delimiter=";").ravel()[3])
    return float(wrench[wrench[:, 0] >= t_mating, 3].min())


def test_engaged_cover_pulls_on_the_wrist_and_one_on_the_rim_does_not(pulled):
    seated, seated_dir = pulled["seated"]
    assert seated["outcome"] == "success"  # the check leaves the snapped cover seated
    assert _logged_mating_min_fz(seated_dir) < -8.0
    on_rim, on_rim_dir = pulled["on_rim"]
    assert on_rim["outcome"] == "failure" and on_rim["failed_state"] == "Mating"
    assert _logged_mating_min_fz(on_rim_dir) > -3.0
    # without the check both hold the same seated push: the wrench cannot tell them apart
    plain = run_trial(TrialConfig(**LIP_ON_RIM))
    assert plain.outcome == "failure" and plain.ground_truth["seat_gap_m"] > 0.001
    assert _mating_min_fz(plain) > 20.0


def test_snapsense_run_judges_pull_test_runs_with_the_retention_check_model(pulled):
    for name, truth in (("seated", "success"), ("on_rim", "failure")):
        verifier = pulled[name][0]["verifier"]
        assert verifier["model"] == "verifier_pull_test.json"
        assert verifier["verdict"] == truth
