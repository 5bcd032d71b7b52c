"""Slow: 20 nominal seeds succeed; a deviation sweep where every deviation type fails clearly
past some offset (pytest -m slow)."""

from __future__ import annotations

import pytest

from pivot.trial import TrialConfig, run_trial
from pivot.world import HiroSnapWorld

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def world():
    w = HiroSnapWorld()
    yield w
    w.close()


def test_twenty_nominal_seeds_succeed(world):
    outcomes = {s: run_trial(TrialConfig(seed=s), world=world) for s in range(20)}
    failed = {s: (r.failed_state, r.end_reason) for s, r in outcomes.items() if not r.success}
    assert not failed, f"nominal failures: {failed}"
    for r in outcomes.values():
        assert [n for n, _ in r.state_times] == ["Approach", "Rotation", "Snap", "Mating"]


# (dx m, dy m, dyaw rad): a small and a large offset per deviation type
SWEEP = {
    "dx": [(0.001, 0.0, 0.0), (0.006, 0.0, 0.0)],
    "dy": [(0.0, 0.001, 0.0), (0.0, 0.006, 0.0)],
    "dyaw": [(0.0, 0.0, 0.03), (0.0, 0.0, 0.30)],
}


def test_deviation_sweep_fails_clearly_per_type(world, capsys):
    rows = []
    for kind, devs in SWEEP.items():
        for dx, dy, dyaw in devs:
            r = run_trial(TrialConfig(seed=0, dx=dx, dy=dy, dyaw=dyaw), world=world)
            rows.append((kind, dx, dy, dyaw, r.outcome, r.failed_state, r.end_reason,
                         r.ground_truth["hooks_engaged"]))
    with capsys.disabled():
        print("\nkind  dx_m    dy_m    dyaw_rad outcome  failed_state end_reason  hooks")
        for row in rows:
            print("{:5s} {:<7g} {:<7g} {:<8g} {:8s} {!s:12s} {:11s} {}".format(*row))
    for kind in SWEEP:
        large = [row for row in rows if row[0] == kind][-1]
        assert large[4] == "failure" and large[5] is not None, large
        assert large[7] < 4  # the ground truth: not every hook under its catch
