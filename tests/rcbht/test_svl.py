"""Snap Verification Layer (rcbht.svl) and HLB beliefs (rcbht.hlb_belief)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rcbht.hlb_belief import Curve, hlb_curves, key_product, running_max_factor
from rcbht.svl import fit_thresholds, mean_curves, verdict, window_statistic


def curve(values, valid=None):
    v = np.asarray(values, float)
    return Curve(v, np.ones(len(v), bool) if valid is None else np.asarray(valid, bool))


def test_window_statistic_ignores_invalid_samples_and_reports_degenerate():
    c = curve([0.9, 0.1, 0.2, 0.4], [True, True, False, True])
    assert window_statistic(c, 3, "max") == pytest.approx(0.4)      # 0.2 is invalid
    assert window_statistic(c, 3, "mean") == pytest.approx(0.25)
    assert window_statistic(curve([0.5, 0.5], [False, False]), 2, "max") is None


def test_hlb_sum_levels_by_hand():
    p = {"Rotation": curve([1.0, 1.0]), "Snap": curve([0.5, 1.0]), "Mating": curve([1.0])}
    b = hlb_curves(p, window=2)
    np.testing.assert_allclose(b["Rotation"].values, [1 / 3, 1 / 3])
    np.testing.assert_allclose(b["Snap"].values, [1 / 3 + 0.5 / 3, 2 / 3])
    np.testing.assert_allclose(b["Mating"].values, [1.0])  # max(P_rot)/3 + max(P_snp)/3 + 1/3


def test_key_product_and_running_max():
    bel = np.zeros((3, 6, 6))
    bel[:, :, 0] = 0.5          # FX 0.5 everywhere
    bel[:, :, 5] = 0.25         # AL
    bel[:, 0, 1] = [0.2, 0.1, 0.4]  # CT on Fx
    valid = np.ones((3, 6), bool)
    rot = key_product(bel, valid, (None, None, "FX", None, "FX", None), False)
    np.testing.assert_allclose(rot.values, 0.25)
    np.testing.assert_allclose(running_max_factor(bel[:, 0, 1], valid[:, 0]), [0.2, 1.0, 0.4])
    mat = key_product(bel, valid, ("AF",) * 6, False)
    np.testing.assert_allclose(mat.values, 0.75 ** 6)


def test_thresholds_per_state_end_alignment_by_hand():
    # Two trials whose Rotation lengths differ; aligned at the state's end the windows match.
    a = {"Rotation": curve([0, 0, 0.3, 0.3]), "Snap": curve([0.6, 0.6]), "Mating": curve([0.9])}
    b = {"Rotation": curve([0, 0.2, 0.2]), "Snap": curve([0.5, 0.5]), "Mating": curve([0.7])}
    th = fit_thresholds([a, b], window=2, statistic="max", align="per_state_end")
    assert th == pytest.approx({"Rotation": 0.25, "Snap": 0.55, "Mating": 0.8})
    start = mean_curves([a, b], "per_state")
    np.testing.assert_allclose(start["Rotation"].values, [0, 0.1, 0.25])  # keeps the first 3


def test_verdict_cumulative_unreached_degenerate():
    th = {"Rotation": 0.25, "Snap": 0.5, "Mating": 0.75}
    ok = {"Rotation": curve([0.3]), "Snap": curve([0.6]), "Mating": curve([0.8])}
    v = verdict(ok, th, window=1, statistic="max")
    assert v.success and v.failed_state is None and v.level == 1.0
    # Snap below threshold: failed state Snap, level 1/3 even though Mating passes
    bad = dict(ok, Snap=curve([0.4]))
    v = verdict(bad, th, window=1, statistic="max")
    assert not v.success and v.failed_state == "Snap" and v.level == pytest.approx(1 / 3)
    assert v.states["Mating"].passed
    # unreached Mating and degenerate Snap are explicit, beliefs 0, never NaN
    v = verdict({"Rotation": curve([0.3]), "Snap": curve([0.9], [False]),
                 "Mating": Curve.empty()}, th, window=1, statistic="max")
    assert v.states["Snap"].status == "degenerate" and v.states["Snap"].belief == 0.0
    assert v.states["Mating"].status == "unreached" and v.states["Mating"].belief == 0.0
    assert v.failed_state == "Snap"
    json.dumps(v.beliefs_json(), allow_nan=False)
