"""Verifier features: capped windows, no dependence on the recording length, documented table,
incremental (per-state) computation, agreement with the oracle's matrices."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rcbht.features import (
    AXES,
    DEFAULT_CAPS_S,
    FeatureExtractor,
    TaxonomyMatrices,
    clean_state_times,
    feature_group,
    feature_names,
    feature_table_markdown,
    state_windows,
)

REPO = Path(__file__).resolve().parents[2]


def _llb(label: int, t0: float, t1: float, amp: float = 1.0) -> list[float]:
    row = [0.0] * 17
    row[0] = label
    row[3], row[9] = 2.0, amp
    row[12], row[13], row[14], row[15], row[16] = t0, t0, t1, t1, 0.5 * (t0 + t1)
    return row


def _mc(cls: int, t0: float, t1: float, amp: float) -> list[float]:
    return [cls, 1.0, 2.0, amp, 7, 7, t0, t0, t1, t1, 0.5 * (t0 + t1)]


def _prim(t0: float, t1: float, lo: float, hi: float, grad: float, label: int) -> list[float]:
    return [0.5 * (lo + hi), hi, lo, t0, t1, grad, label]


def _matrices(t_end: float, states=(0.0, 2.0, 4.0, 5.0), tail_llb: int = 1) -> TaxonomyMatrices:
    """LLBs: FX 0-2, CT 2-4.5 (amp 5), then `tail_llb` from 4.5 to the end."""
    llbs = np.array([_llb(1, 0, 2), _llb(2, 2, 4.5, 5.0), _llb(tail_llb, 4.5, t_end)])
    mcs = np.array([_mc(4, 0, 2, 0.1), _mc(5, 2, 4.5, 6.0), _mc(4, 4.5, t_end, 0.2)])
    prims = np.array([_prim(0, 2, 0, 0.1, 0.0, 7), _prim(2, 4.5, 0, 8, 80.0, 8),
                      _prim(4.5, t_end, 7, 8, 0.5, 7)])
    return TaxonomyMatrices({a: prims for a in AXES}, {a: mcs for a in AXES},
                            {a: llbs for a in AXES}, np.asarray(states), t_end, "synthetic")


def test_windows_are_capped_and_unreached_states_flagged():
    w = state_windows([0.0, 2.0, 4.0, 5.0], t_end_s=60.0)
    assert [x.reached for x in w] == [True] * 4
    assert w[3].start_s == 5.0 and w[3].end_s == 5.0 + DEFAULT_CAPS_S["Mating"]
    assert w[1].end_s == 4.0 and w[1].complete
    w = state_windows([0.0, 52.61], t_end_s=3.41)  # nominal time beyond the data (hiro_sim)
    assert [x.reached for x in w] == [True, False, False, False]
    assert w[0].end_s == 3.41
    assert list(clean_state_times([0.17, 0.05], 10.0)) == [0.17]


def test_recording_length_is_not_a_feature():
    fe = FeatureExtractor()
    short = fe.transform_one(_matrices(t_end=7.5))
    long = fe.transform_one(_matrices(t_end=120.0))
    np.testing.assert_array_equal(short, long)


def test_features_see_the_mating_window_and_llb_shares():
    names = feature_names()
    fe = FeatureExtractor()
    ok = dict(zip(names, fe.transform_one(_matrices(30.0, tail_llb=1)), strict=True))
    bad = dict(zip(names, fe.transform_one(_matrices(30.0, tail_llb=5)), strict=True))
    assert ok["Snap.Fx.llb_share_CT"] == pytest.approx(0.5)
    assert ok["Rotation.Fz.llb_share_CT"] == pytest.approx(1.0)
    assert ok["Rotation.Fz.ct_amp_max"] == pytest.approx(5.0)
    assert ok["Mating.My.llb_share_FX"] == pytest.approx(1.0)
    assert bad["Mating.My.llb_share_AL"] == pytest.approx(1.0)
    assert ok["Rotation.Fx.pimp_count"] == 1 and ok["Rotation.Fx.imp_mag_max"] == 8
    assert ok["Mating.window_s"] == pytest.approx(DEFAULT_CAPS_S["Mating"])
    assert ok["states_reached"] == 4


def test_incremental_prefix_equals_full_on_known_states():
    fe = FeatureExtractor()
    m = _matrices(30.0)
    full = fe.transform_one(m)
    names = feature_names()
    for n in (1, 2, 3):
        part = fe.transform_states(m, n)
        for i, name in enumerate(names):
            state = name.split(".")[0]
            if state in ("Approach", "Rotation", "Snap", "Mating")[:n]:
                assert part[i] == full[i], name
            elif state in ("Approach", "Rotation", "Snap", "Mating"):
                assert part[i] == 0.0, name
    # A recording that stops at the end of Rotation gives the same Approach/Rotation features.
    stopped = replace(m, t_end_s=4.0, state_times_s=np.array([0.0, 2.0]))
    part = fe.transform_states(stopped, 4)
    for i, name in enumerate(names):
        if name.startswith(("Approach.", "Rotation.")) and not name.endswith("complete"):
            assert part[i] == full[i], name


def test_feature_groups_and_documentation_table():
    names = feature_names()
    assert len(names) == len(set(names))
    groups = {feature_group(n) for n in names}
    assert groups == {"state_file", "taxonomy"}
    assert feature_group("Mating.window_s") == "state_file"
    assert feature_group("Snap.Fx.llb_share_CT") == "taxonomy"
    doc = REPO / "docs" / "features.md"
    assert doc.read_text() == feature_table_markdown(), (
        "docs/features.md is stale: python -m rcbht.features --markdown > docs/features.md")


@pytest.mark.shared
def test_features_from_oracle_matrices(shared_data):
    from rcbht.oracle_matrices import load_oracle_matrices

    trial = shared_data / "hiro_sim" / "SIMS__20160911-2039-SideApproach-S"
    m = load_oracle_matrices(trial, t_end_s=10.855)
    x = dict(zip(feature_names(), FeatureExtractor().transform_one(m), strict=True))
    assert x["states_reached"] == 4
    assert x["Approach.window_s"] == pytest.approx(3.77)
    shares = [x[f"Approach.Fx.llb_share_{n}"] for n in ("FX", "CT", "PS", "PL", "AL", "SH")]
    assert sum(shares) == pytest.approx(1.0, abs=1e-9)
