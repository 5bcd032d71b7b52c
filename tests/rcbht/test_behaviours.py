"""Low-level behaviours (spec §5): the worked example of §10.4/§10.5 and the rule tests of §10.6."""

from __future__ import annotations

import numpy as np
import pytest

from rcbht import behaviours as B
from rcbht.profiles import get_profile
from rcbht.writers import format_llbehaviors

P16 = get_profile("rcbht-2016").behaviours
P12 = get_profile("paper-2012").behaviours

A_, I_, D_, K_, PC, NC, C_ = 1, 2, 3, 4, 5, 6, 7
SPOS, SNEG, CONS, PIMP, NIMP = 3, 6, 7, 8, 9

# §10.3: Example A's final motComps (cls, avg, rms, amp, g1, g2, T1S, T1E, T2S, T2E, TAVG).
EXAMPLE_A_MC = np.array([
    [K_, 0.999955556, 1.00013333, 0.67669281, CONS, CONS, 0, 0, 0.1, 0.1, 0.05],
    [A_, 1.31198394, 1.76177489, 0.872289598, SPOS, SNEG, 0.1, 0.2, 0.2, 0.275, 0.1875],
    [PC, 3.38654545, 5.54572727, 6.818, PIMP, CONS, 0.275, 0.3, 0.3, 0.325, 0.3],
    [NC, 3.61356818, 8.727, 7.729, NIMP, CONS, 0.325, 0.35, 0.35, 0.395, 0.36],
])

# §10.4 tables (LLB, av1, av2, AVG_MAG, rms1, rms2, AVG_RMS, amp1, amp2, AVG_AMP, mc1, mc2,
# T1S, T1E, T2S, T2E, TAVG).
EXAMPLE_A_PASS0 = np.array([
    [1, 0.999955556, 0.999955556, 0.999955556, 1.00013333, 1.00013333, 1.00013333,
     0.67669281, 0.67669281, 0.67669281, 4, 10, 0, 0, 0.1, 0.1, 0.05],
    [5, 1.31198394, 1.31198394, 1.31198394, 1.76177489, 1.76177489, 1.76177489,
     0.872289598, 0.872289598, 0.872289598, 1, 10, 0.1, 0.2, 0.2, 0.275, 0.1875],
    [2, 3.38654545, 3.61356818, 3.50005682, 5.54572727, 8.727, 8.727,
     6.818, 7.729, 7.729, 5, 6, 0.275, 0.325, 0.325, 0.395, 0.33],
])
EXAMPLE_A_FINAL = np.array([
    [1, 0.999955556, 1.31198394, 1.15596975, 1.00013333, 1.00013333, 1.76177489,
     0.67669281, 0.872289598, 0.872289598, 1, 1, 0, 0.1, 0.1, 0.275, 0.1375],
    EXAMPLE_A_PASS0[2],
])

EXAMPLE_A_FILE = """\
Iteration     : 1
CompLabel     : FX
averageVal1   : 0.99996
averageVal2   : 1.31198
AVG_MAG_VAL   : 1.15597
rmsVal1       : 1.00013
rmsVal2       : 1.00013
AVG_RMS_Val   : 1.76177
amplitudeVal1 : 0.67669
amplitudeVal2 : 0.87229
AVG_AMP_VAL   : 0.87229
Label 1       : a
Label 2       : a
t1Start       : 0.00000
t1End         : 0.10000
t2Start       : 0.10000
t2End         : 0.27500
tAvgIndex     : 0.13750

Iteration     : 2
CompLabel     : CT
averageVal1   : 3.38655
averageVal2   : 3.61357
AVG_MAG_VAL   : 3.50006
rmsVal1       : 5.54573
rmsVal2       : 8.72700
AVG_RMS_Val   : 8.72700
amplitudeVal1 : 6.81800
amplitudeVal2 : 7.72900
AVG_AMP_VAL   : 7.72900
Label 1       : pc
Label 2       : nc
t1Start       : 0.27500
t1End         : 0.32500
t2Start       : 0.32500
t2End         : 0.39500
tAvgIndex     : 0.33000

"""


def close(a, b) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.allclose(a, b, rtol=5e-9, atol=5e-9)


def test_example_a_composition_table():
    assert close(B.compose(EXAMPLE_A_MC, P16), EXAMPLE_A_PASS0)


def test_example_a_refinement_merges_fx_and_al_in_cycle_one_only():
    stages = B.low_level_behaviours(EXAMPLE_A_MC, P16)
    assert len(stages.passes) == 5
    for k in range(5):
        assert close(stages.passes[k], EXAMPLE_A_FINAL), f"pass{k + 1}"
    assert close(stages.final, EXAMPLE_A_FINAL)
    assert close(stages.stage("pass0"), EXAMPLE_A_PASS0)


def test_example_a_llbehaviors_file_byte_for_byte():
    final = B.low_level_behaviours(EXAMPLE_A_MC, P16).final
    assert format_llbehaviors(final) == EXAMPLE_A_FILE


def test_time_check_flag_is_ge_not_gt():
    # Row 1 lasts exactly 0.1 s: with '>' it would be N instead of FX.
    assert B.compose(EXAMPLE_A_MC, P16)[0, 0] == B.FX
    shorter = EXAMPLE_A_MC.copy()
    shorter[0, 9] = shorter[0, 8] = 0.0999
    assert B.compose(shorter, P16)[0, 0] == B.N


def test_example_b_llbs():
    # §10.5: a[spos,sneg], c[pimp,nimp], then the k of the C7 merge (values from the spec).
    mc = np.array([
        [A_, 1.5, 2.0, 0.910295038, SPOS, SNEG, 0, 0.15, 0.15, 0.225, 0.1125],
        [C_, 2.7, 11.0, 10.7269091, PIMP, NIMP, 0.225, 0.275, 0.275, 0.3, 0.2625],
        [K_, 1.20465909, 1.63681818, 0.638818182, SNEG, CONS, 0.3, 0.395, 0.325, 0.395,
         0.3475],
    ])
    stages = B.low_level_behaviours(mc, P16)
    labels = [B.llb_label(v) for v in stages.pass0[:, 0]]
    assert labels == ["AL", "CT", "FX"]
    assert stages.pass0[0, 11] == B.MC_NONE and stages.pass0[1, 11] == B.MC_NONE
    fx = stages.pass0[2]
    assert (fx[10], fx[11]) == (4, 4)
    assert close(fx[12:16], [0.3, 0.395, 0.3, 0.395])
    assert close(stages.final, stages.pass0)  # refinement: no change


# ---------------------------------------------------------------------------- §10.6 rules


def mc_rows(*specs):
    """MC rows from (cls, amp, dur[, avg]) tuples laid end to end from t = 0."""
    rows, t = [], 0.0
    for spec in specs:
        cls, amp, dur = spec[:3]
        avg = spec[3] if len(spec) > 3 else 1.0
        rows.append([cls, avg, avg + amp, amp, CONS, CONS, t, t + dur / 2, t + dur / 2,
                     t + dur, t + dur / 2])
        t += dur
    return np.array(rows, dtype=float)


def labels_of(llbs):
    return [B.llb_label(v) for v in llbs[:, 0]]


def kinds(llbs):
    """(label, 'pair'|'single') per row."""
    return [(B.llb_label(r[0]), "single" if r[11] == B.MC_NONE else "pair") for r in llbs]


@pytest.mark.parametrize("specs, expected", [
    ([(K_, 1, 0.05), (K_, 1, 0.05)], [("FX", "pair")]),
    ([(K_, 1, 0.05), (I_, 1, 0.05), (I_, 1, 0.05), (D_, 1, 0.05), (D_, 1, 0.05)],
     [("N", "single"), ("PS", "pair"), ("PL", "pair")]),
    ([(K_, 1, 0.05), (I_, 1, 0.05), (D_, 1, 0.05)],
     [("N", "single"), ("N", "single"), ("PL", "pair")]),
    ([(K_, 1, 0.1), (I_, 1, 0.05), (K_, 1, 0.05)],
     [("FX", "single"), ("PS", "single"), ("FX", "pair")]),
    ([(I_, 1, 0.05), (I_, 1, 0.05)], [("PS", "pair")]),
    ([(D_, 1, 0.05), (D_, 1, 0.05)], [("PL", "pair")]),
    ([(PC, 1, 0.05), (PC, 1, 0.05)], [("CT", "single"), ("CT", "single")]),
    ([(C_, 1, 0.05), (PC, 1, 0.05)], [("CT", "single"), ("CT", "single")]),
    ([(A_, 1, 0.05), (A_, 0.5, 0.05)], [("AL", "pair")]),
    ([(A_, 1, 0.05), (A_, 1, 0.05)], [("SH", "pair")]),
    ([(A_, 1, 0.2), (K_, 1, 0.2), (A_, 0.5, 0.2), (K_, 1, 0.2)],
     [("AL", "single"), ("FX", "single"), ("AL", "single"), ("FX", "pair")]),
    ([(A_, 1, 0.05)], [("SH", "pair")]),
    ([(I_, 1, 0.05)], [("PS", "pair")]),
])
def test_composition_rules(specs, expected):
    assert kinds(B.compose(mc_rows(*specs), P16)) == expected


@pytest.mark.parametrize("pair", [(PC, NC), (NC, PC), (PC, C_)])
def test_contact_pairs(pair):
    out = B.compose(mc_rows((pair[0], 1, 0.05), (pair[1], 1, 0.05)), P16)
    assert kinds(out) == [("CT", "pair")]
    assert (out[0, 10], out[0, 11]) == pair


def test_short_adjustment_pairs_two_ahead_and_drops_the_mc_between():
    mc = mc_rows((A_, 1, 0.05), (K_, 1, 0.05), (A_, 0.5, 0.05))
    out = B.compose(mc, P16)
    assert kinds(out) == [("AL", "pair")]
    assert out[0, 14] == mc[2, 6] and out[0, 15] == mc[2, 9]  # T2S, T2E of row 3


def test_paper_profile_swaps_push_pull_and_drops_self_pairing():
    out = B.compose(mc_rows((K_, 1, 0.2), (I_, 1, 0.05), (D_, 1, 0.05), (A_, 1, 0.05)), P12)
    assert kinds(out) == [("FX", "single"), ("PL", "single"), ("PS", "single"),
                          ("AL", "single")]


def llb_rows(*specs):
    """LLB rows from (label, amp, avg, dur[, mc2]) laid end to end (single LLBs by default)."""
    rows, t = [], 0.0
    for spec in specs:
        label, amp, avg, dur = spec[:4]
        mc2 = spec[4] if len(spec) > 4 else B.MC_NONE
        rows.append([B.LLB_CODES[label], avg, avg, avg, avg + amp, avg + amp, avg + amp,
                     amp, amp, amp, 4, mc2, t, t + dur / 2, t + dur / 2, t + dur, t + dur / 2])
        t += dur
    return np.array(rows, dtype=float)


def refine_labels(*specs, params=P16):
    return labels_of(B.refine(llb_rows(*specs), params))


@pytest.mark.parametrize("specs, expected", [
    ([("PS", 0.1, 1, 0.1), ("PL", 7.0, 1, 0.1)], ["AL"]),  # R2: any amplitudes
    ([("PL", 0.0, 1, 0.1), ("PS", 3.0, 1, 0.1)], ["AL"]),
    ([("AL", 2, 1, 0.1), ("SH", 1, 1, 0.1)], ["AL"]),  # R3
    ([("SH", 1, 1, 0.1), ("AL", 2, 1, 0.1)], ["SH", "AL"]),
    ([("AL", 1, 1, 0.1), ("PS", 0.6, 1.5, 0.1)], ["AL"]),  # R5
    ([("PS", 0.6, 1.5, 0.1), ("AL", 1, 1, 0.1)], ["PS", "AL"]),  # R5 reverse is dead code
    ([("FX", 1, 1, 0.1), ("PS", 0.5, 1.5, 0.1)], ["FX"]),  # R6
    ([("FX", 1, 1, 0.1), ("FX", 5, 9, 0.1)], ["FX"]),  # R4
    ([("CT", 1, 1, 0.1), ("CT", 1, 1, 0.1), ("CT", 1, 1, 0.1)], ["CT"]),
])
def test_refinement_rules(specs, expected):
    assert refine_labels(*specs) == expected


def test_r1_absorbs_short_pair_into_long_fixed():
    rows = llb_rows(("FX", 1, 1, 1.0, 4), ("PL", 1.2, 3, 0.1, 3), ("CT", 5, 1, 0.1))
    out = B.refine(rows, P16)
    assert labels_of(out) == ["FX", "CT"]
    assert out[0, 12] == 0.0 and out[0, 15] == pytest.approx(1.1)
    # mc1 = mc2 = LLB code after a merge (E-27)
    assert (out[0, 10], out[0, 11]) == (B.FX, B.FX)


def test_r1_swapped_case_keeps_the_long_label_and_start():
    rows = llb_rows(("PL", 1.2, 3, 0.1, 3), ("FX", 1, 1, 1.0, 4), ("CT", 5, 1, 0.1))
    out = B.refine(rows, P16)
    assert labels_of(out) == ["FX", "CT"]
    assert out[0, 12] == 0.0 and out[0, 15] == pytest.approx(1.1)


def test_r1_zero_amplitude_raises_instead_of_hanging():
    rows = llb_rows(("FX", 0.0, 1, 1.0, 4), ("PL", 1.2, 3, 0.1, 3), ("CT", 5, 1, 0.1))
    with pytest.raises(B.RefinementHangError, match="E-26"):
        B.refine(rows, P16)
    # the paper profile skips the pair instead
    assert labels_of(B.refine(rows, P12)) == ["FX", "PL", "CT"]


def test_paper_profile_r5_both_orders_and_no_r6():
    assert refine_labels(("PS", 0.6, 1.5, 0.1), ("AL", 1, 1, 0.1), params=P12) == ["AL"]
    assert refine_labels(("FX", 1, 1, 0.1), ("PS", 0.5, 1.5, 0.1), params=P12) == ["FX", "PS"]
    assert P12.refinement_cycles == 3 and P16.refinement_cycles == 5


def test_single_row_and_empty_input():
    one = B.compose(mc_rows((K_, 1, 0.4)), P16)
    assert kinds(one) == [("FX", "pair")]
    assert B.refine(one, P16).shape == (1, 17)
    assert B.compose(np.zeros((0, 11)), P16).shape == (0, 17)


def test_paper_profile_r2_tests_the_magnitude():
    # avg -10 vs 1: |10 - 1| > |max(-10, 1)| = 1; the code tests the amplitude twice (E-28)
    specs = (("PS", 1, -10, 0.1), ("PL", 1, 1, 0.1))
    assert refine_labels(*specs) == ["AL"]
    assert refine_labels(*specs, params=P12) == ["PS", "PL"]


def test_paper_profile_merge_keeps_mc_labels():
    rows = llb_rows(("FX", 1, 1, 0.1, 10), ("FX", 2, 1, 0.1, 4))
    rows[1, 5] = 7.5  # rmsVal2 of the second row
    code, paper = B.refine(rows, P16), B.refine(rows, P12)
    assert (code[0, 10], code[0, 11]) == (B.FX, B.FX)  # LLB code as MC label (E-27)
    assert (paper[0, 10], paper[0, 11]) == (4, 4)  # mc1 of the first, mc2 of the second
    assert code[0, 5] == rows[0, 5] and paper[0, 5] == 7.5  # rmsVal2 (E-30)
