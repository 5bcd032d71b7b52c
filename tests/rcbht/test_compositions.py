"""Motion-composition layer: spec §10.3 (Example A) and §10.5 (Example B), the §10.6 MC pair
and clean-up rules, the Composites writer (Appendix A.2), and fidelity against the Octave
oracle (stage by stage and end to end)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcbht.compositions import (
    CompositionError,
    _c3_relabel,
    _start_index,
    clean_up,
    compose_axis,
    pair_primitives,
)
from rcbht.fidelity import duration_agreement, read_stages, stage
from rcbht.labels import (
    BNEG,
    CONS,
    MC_A,
    MC_C,
    MC_D,
    MC_I,
    MC_K,
    MC_NC,
    MC_PC,
    MC_U,
    MNEG,
    MPOS,
    NIMP,
    PIMP,
    SNEG,
    SPOS,
)
from rcbht.primitives import PrimitiveError, axis_domain, segment_axes, segment_axis
from rcbht.profiles import AXES, get_profile
from rcbht.trial import find_trials, read_trial, trial_state_vector
from rcbht.writers import format_composites

P16 = get_profile("rcbht-2016")
PAPER = get_profile("paper-2012")
MCP = P16.compositions

# Spec §10.3 motComps of Example A (unchanged by the 4 clean-up cycles).
EXAMPLE_A_MC = np.array([
    [MC_K, 0.999955556, 1.00013333, 0.67669281, CONS, CONS, 0, 0, 0.1, 0.1, 0.05],
    [MC_A, 1.31198394, 1.76177489, 0.872289598, SPOS, SNEG, 0.1, 0.2, 0.2, 0.275, 0.1875],
    [MC_PC, 3.38654545, 5.54572727, 6.818, PIMP, CONS, 0.275, 0.3, 0.3, 0.325, 0.3],
    [MC_NC, 3.61356818, 8.727, 7.729, NIMP, CONS, 0.325, 0.35, 0.35, 0.395, 0.36],
])


def _close(a, b):
    np.testing.assert_allclose(a, b, rtol=2e-8, atol=1e-9)


def _clean_prims(t, y):
    return segment_axis(t, y, 2, axis_domain(y, P16.primitives), P16).clean


def test_example_a(t80, signal_a, example_sd):
    res = compose_axis(_clean_prims(t80, signal_a), example_sd, P16)
    assert len(res.passes) == 5
    for m in res.passes:
        _close(m, EXAMPLE_A_MC)
    text = format_composites(res.final)
    assert text.startswith(
        "Iteration     : 1\nLabel         : k\nAverage Val   : 0.99996\nRMS Val       : 1.00013\n"
        "Amplitude Val : 0.67669\nLabel 1       : cons\nLabel 2       : cons\n"
        "t1Start       : 0.00000\nt1End         : 0.00000\nt2Start       : 0.10000\n"
        "t2End         : 0.10000\ntAvgIndex     : 0.05000\n\nIteration     : 2\n")
    assert text.count("Iteration") == 4 and text.endswith("tAvgIndex     : 0.36000\n\n")
    assert "Label         : pc\n" in text and "Label 1       : nimp\n" in text


def test_example_a_pair_table(t80, signal_a, example_sd):
    """Spec §10.3: index → partner amplitudes, durations and ratios; C0 and C3 of each cycle."""
    prims = _clean_prims(t80, signal_a)
    amp = prims[:, 1] - prims[:, 2]
    dur = prims[:, 4] - prims[:, 3]
    np.testing.assert_allclose(amp[:3], [0.000355556, 0.786985, 0.749805], rtol=2e-6)
    _close(dur[:3], [0.1, 0.1, 0.075])
    assert amp[1] / amp[0] == pytest.approx(2213.4, rel=1e-4)  # cons -> spos rejected: k
    assert dur[1] / dur[0] == 1.0
    assert amp[2] / amp[1] == pytest.approx(0.952756, rel=1e-5)  # spos -> sneg accepted: a
    assert dur[2] / dur[1] == pytest.approx(0.75)
    # amplitudes: rise |1.67647059 - 0.999777778|, span 1.76177489 - 0.889485294,
    # rise |5.54572727 - (-1.27227273)|, span 8.727 - 0.998
    mc = pair_primitives(prims, MCP)
    _close(mc[:, 3], [0.67669281, 0.872289598, 6.818, 7.729])
    rows = mc.tolist()
    assert _start_index(rows, example_sd) == 1  # startIndex = 2: row 1 ends at SD(2) = 0.1
    _, max_amp = _c3_relabel([list(r) for r in rows], 1, MCP)
    assert max_amp == 0.0  # row 2's ratio 7.816 > 5 skips it, row 3 is a contact (E-20)
    assert mc[2, 3] / mc[1, 3] == pytest.approx(7.816, abs=1e-3)


def test_example_b(t80, signal_b, example_sd):
    res = compose_axis(_clean_prims(t80, signal_b), example_sd, P16)
    p0 = res.passes[0]
    assert [int(c) for c in p0[:, 0]] == [MC_A, MC_C, MC_D, MC_K]
    _close(p0[:, 3], [0.910295038, 10.7269091, 0.638818182, p0[3, 3]])
    assert [int(v) for v in p0[0, 4:6]] == [SPOS, SNEG]
    assert [int(v) for v in p0[1, 4:6]] == [PIMP, NIMP]
    assert [int(v) for v in p0[2, 4:6]] == [SNEG, SNEG]  # 1-primitive d
    _close(p0[3, 6:10], [0.325, 0.395, 0.325, 0.395])  # last primitive paired with itself
    p1 = res.passes[1]
    assert [int(c) for c in p1[:, 0]] == [MC_A, MC_C, MC_K]  # C7 merged (d, k) into k
    _close(p1[2], [MC_K, 1.20465909, 1.63681818, 0.638818182, SNEG, CONS,
                   0.3, 0.395, 0.325, 0.395, 0.3475])
    for m in res.passes[2:]:
        _close(m, p1)


# ------------------------------------------------------------------------------ §10.6 pairs


def _prim(label, amp=1.0, start=0.0, dur=0.1, base=0.0):
    return [base + amp / 2, base + amp, base, start, start + dur, 0.0, label]


def _pair(first, second, **kw2):
    a = _prim(first)
    b = _prim(second, start=0.1, **kw2)
    return pair_primitives(np.array([a, b]), MCP)


@pytest.mark.parametrize(("first", "second", "kw", "cls", "g1", "g2", "n_rows"), [
    (SPOS, SNEG, {"amp": 1.5}, MC_A, SPOS, SNEG, 1),
    (SPOS, SNEG, {"amp": 2.0}, MC_A, SPOS, SNEG, 1),  # ratio 2 accepted
    (SPOS, SNEG, {"amp": 2.01}, MC_I, SPOS, SPOS, 2),  # rejected: 1-primitive i
    (SPOS, SNEG, {"amp": 0.5}, MC_A, SPOS, SNEG, 1),
    (SPOS, SNEG, {"dur": 0.5}, MC_A, SPOS, SNEG, 1),  # duration ratio 5 accepted
    (SPOS, SNEG, {"dur": 0.51}, MC_I, SPOS, SPOS, 2),
    (SNEG, SPOS, {}, MC_A, SNEG, SPOS, 1),
    (SNEG, SPOS, {"amp": 3.0}, MC_D, SNEG, SNEG, 2),
    (MPOS, SPOS, {}, MC_I, MPOS, SPOS, 1),
    (CONS, SPOS, {}, MC_I, CONS, MPOS, 1),
    (CONS, SPOS, {"amp": 3.0}, MC_K, CONS, CONS, 2),
    (CONS, SNEG, {}, MC_D, CONS, MNEG, 1),
    (SPOS, PIMP, {"amp": 30.0}, MC_PC, SPOS, PIMP, 1),
    (BNEG, NIMP, {"amp": 30.0}, MC_NC, BNEG, NIMP, 1),
    (PIMP, PIMP, {}, MC_PC, PIMP, MPOS, 1),
    (PIMP, SNEG, {}, MC_C, PIMP, MNEG, 1),
    (PIMP, CONS, {}, MC_PC, PIMP, CONS, 1),
    (PIMP, NIMP, {}, MC_C, PIMP, NIMP, 1),
    (NIMP, SPOS, {}, MC_C, NIMP, MPOS, 1),
    (NIMP, NIMP, {}, MC_NC, NIMP, NIMP, 1),
    (NIMP, PIMP, {}, MC_C, NIMP, PIMP, 1),
    (CONS, NIMP, {}, MC_NC, CONS, NIMP, 1),
])
def test_pair_rules(first, second, kw, cls, g1, g2, n_rows):
    mc = _pair(first, second, **kw)
    assert mc.shape[0] == n_rows
    assert (int(mc[0, 0]), int(mc[0, 4]), int(mc[0, 5])) == (cls, g1, g2)
    if n_rows == 2:  # 1-primitive composition: T = (Start, Start, Finish, Finish)
        np.testing.assert_allclose(mc[0, 6:10], [0, 0, 0.1, 0.1])


def test_constant_pair_with_zero_amplitudes_is_two_primitive():
    mc = pair_primitives(np.array([_prim(CONS, amp=0.0), _prim(CONS, amp=0.0, start=0.1)]),
                         MCP)
    assert mc.shape[0] == 1 and mc[0, 0] == MC_K  # 0/0 = NaN passes the similarity test


def test_single_last_primitive_pairs_with_itself():
    mc = pair_primitives(np.array([_prim(SPOS)]), MCP)
    assert mc.shape[0] == 1
    assert (mc[0, 0], mc[0, 4], mc[0, 5]) == (MC_I, SPOS, SPOS)
    np.testing.assert_allclose(mc[0, 6:10], [0, 0.1, 0, 0.1])


def test_amplitudes_rise_and_span():
    a = [0.5, 1.0, 0.2, 0.0, 0.1, 0.0, SPOS]   # max 1.0, min 0.2
    b = [1.0, 1.5, 0.4, 0.1, 0.2, 0.0, SPOS]   # max 1.5, min 0.4
    assert pair_primitives(np.array([a, b]), MCP)[0, 3] == pytest.approx(1.3)  # rise
    b[6] = SNEG
    assert pair_primitives(np.array([a, b]), MCP)[0, 3] == pytest.approx(1.3)  # span
    b[1], b[2] = 0.9, 0.1
    assert pair_primitives(np.array([a, b]), MCP)[0, 3] == pytest.approx(0.9)  # span


def test_paper_table_i():
    p = PAPER.compositions
    cells = {(PIMP, PIMP): MC_U, (NIMP, NIMP): MC_U, (PIMP, SNEG): MC_PC, (NIMP, SPOS): MC_NC,
             (PIMP, NIMP): MC_C, (SPOS, SNEG): MC_A}
    for (f, s), cls in cells.items():
        mc = pair_primitives(np.array([_prim(f), _prim(s, start=0.1)]), p)
        assert mc[0, 0] == cls, (f, s)


def test_zero_duration_primitive_is_an_error():
    with pytest.raises(CompositionError, match="zero or infinite duration"):
        pair_primitives(np.array([_prim(SPOS, dur=0.0), _prim(SNEG, start=0.0)]), MCP)


# ------------------------------------------------------------------------------ clean-up


def _mc(cls, amp, avg, t1s, t2e, g1=SPOS, g2=SPOS):
    mid = (t1s + t2e) / 2
    return [cls, avg, avg + amp, amp, g1, g2, t1s, mid, mid, t2e, mid]


SD0 = np.array([0.0, 0.0, 5.0])  # Rotation starts at 0: every row is past startIndex


def test_c7_increase_and_constant_merge_into_constant():
    rows = np.array([_mc(MC_I, 0.64, 1.41, 0, 0.2), _mc(MC_K, 0.004, 1.0, 0.2, 0.4, CONS, CONS)])
    out = clean_up(rows, SD0, MCP)
    assert out.shape[0] == 1 and out[0, 0] == MC_K
    assert out[0, 3] == 0.64 and out[0, 9] == 0.4
    paper = clean_up(rows, SD0, PAPER.compositions)  # paper: i-k is an increase
    assert paper.shape[0] == 1 and paper[0, 0] == MC_I


def test_c6_adjustment_and_increase_merge_into_adjustment():
    rows = np.array([_mc(MC_A, 1.0, 1.0, 0, 0.2), _mc(MC_I, 0.6, 1.4, 0.2, 0.4)])
    out = clean_up(rows, SD0, MCP)
    assert out.shape[0] == 1 and out[0, 0] == MC_A and out[0, 3] == 1.0


def _c5_rows(second_amp):
    return np.array([
        _mc(MC_I, 10.0, -10.0, 0.0, 0.2), _mc(MC_D, second_amp, 1.0, 0.2, 0.4),
        _mc(MC_PC, 0.5, -10.0, 0.4, 0.5), _mc(MC_K, 0.5, -100.0, 0.5, 0.7, CONS, CONS),
    ])


def test_c5_weak_contact_demoted():
    out = clean_up(_c5_rows(10.0), SD0, MCP)
    assert [int(c) for c in out[:, 0]][:3] == [MC_I, MC_D, MC_I]  # pc -> i (0.5 < 0.1 * 10)


def test_c5_not_without_max_amplitude():
    # row 1's amplitude gate fails (ratio 10), row 2's too: maxAmplitude stays 0 (E-20)
    out = clean_up(_c5_rows(100.0), SD0, MCP)
    assert MC_PC in out[:, 0]


def test_state_gate_skips_rows_before_rotation():
    rows = np.array([_mc(MC_I, 0.64, 1.41, 0, 0.2), _mc(MC_K, 0.004, 1.0, 0.2, 0.4, CONS, CONS)])
    out = clean_up(rows, np.array([0.0, 10.0, 12.0]), MCP)  # nothing ends after SD(2)
    np.testing.assert_array_equal(out, rows)
    with pytest.raises(CompositionError, match="SD"):
        clean_up(rows, np.array([0.4]), MCP)


def test_c2_repeated_classes_merge():
    rows = np.array([_mc(MC_D, 1.0, 1.0, 0, 0.2), _mc(MC_D, 1.0, 3.0, 0.2, 0.4),
                     _mc(MC_D, 1.0, 5.0, 0.4, 0.6)])
    out = clean_up(rows, np.array([0.0, 10.0]), MCP)  # C2 runs on the whole table
    assert out.shape[0] == 1 and out[0, 1] == 3.0 and out[0, 9] == 0.6


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.floats(-30, 30, allow_nan=False), min_size=6, max_size=250),
       st.lists(st.floats(0, 2), min_size=1, max_size=4))
def test_random_signals_compose(values, states):
    t = np.arange(len(values)) * 0.005
    y = np.asarray(values)
    try:
        prims = segment_axis(t, y, 0, axis_domain(y, P16.primitives), P16).clean
    except PrimitiveError:
        return
    sd = np.array([0.0] + sorted(states) + [t[-1]])
    res = compose_axis(prims, sd, P16)
    for m in res.passes:
        assert m.shape[0] >= 1
        assert set(m[:, 0].astype(int)) <= {MC_A, MC_I, MC_D, MC_K, MC_PC, MC_NC, MC_C}
        assert m[0, 6] == prims[0, 3] and m[-1, 9] == prims[-1, 4]
        assert np.all(m[:, 9] >= m[:, 6])


# ------------------------------------------------------------------------------ oracle


def _oracle_trials(shared_data, n=None):
    out = [d for d in find_trials([shared_data / "hiro_sim", shared_data / "real_hiro"])
           if (d / "rcbht_octave" / "full_precision" / "composites.csv.gz").exists()
           and d.name != "REALS__20160930-HIRO_SA-S-52"]
    if n is not None:
        step = max(1, len(out) // n)
        out = out[::step][:n]
    return out


def _check_trial(trial_dir):
    trial = read_trial(trial_dir)
    sd = trial_state_vector(trial)
    ref = read_stages(trial_dir / "rcbht_octave" / "full_precision" / "composites.csv.gz")
    seg = read_stages(trial_dir / "rcbht_octave" / "full_precision" / "segments.csv.gz")
    prims = segment_axes(trial.time_s, trial.wrench, P16)
    for j, axis in enumerate(AXES):
        # stage by stage, each step fed with the oracle's own input
        np.testing.assert_allclose(pair_primitives(stage(seg, axis, "clean", 7), MCP),
                                   stage(ref, axis, "pass0", 11), rtol=1e-9, atol=1e-9)
        for k in range(1, 5):
            np.testing.assert_allclose(
                clean_up(stage(ref, axis, f"pass{k - 1}", 11), sd, MCP),
                stage(ref, axis, f"pass{k}", 11), rtol=1e-9, atol=1e-9)
        # end to end from the wrench file
        res = compose_axis(prims[j].clean, sd, P16)
        for k, m in enumerate(res.passes):
            np.testing.assert_allclose(m, stage(ref, axis, f"pass{k}", 11), rtol=1e-9,
                                       atol=1e-9, err_msg=f"{trial_dir.name} {axis} pass{k}")
        final = stage(ref, axis, "pass4", 11)
        agree, total = duration_agreement((res.final[:, 0], res.final[:, 6], res.final[:, 9]),
                                          (final[:, 0], final[:, 6], final[:, 9]))
        assert agree == total
        ours = format_composites(res.final)
        assert ours == (trial_dir / "rcbht_octave" / "Composites" /
                        f"Composites_{axis}.txt").read_text(), (trial_dir.name, axis)


@pytest.mark.shared
def test_oracle_handful(shared_data):
    trials = _oracle_trials(shared_data, 6)
    assert len(trials) == 6
    for trial_dir in trials:
        _check_trial(trial_dir)


@pytest.mark.shared
@pytest.mark.slow
def test_oracle_all_trials(shared_data):
    trials = _oracle_trials(shared_data)
    assert len(trials) >= 204
    for trial_dir in trials:
        _check_trial(trial_dir)


@pytest.mark.shared
def test_paper_profile_runs_on_shared_trials(shared_data):
    """paper-2012 differs from the oracle by design; on real logs it runs through both layers
    and produces only valid classes (u appears only from impulse pairs)."""
    for trial_dir in _oracle_trials(shared_data, 4):
        trial = read_trial(trial_dir)
        sd = trial_state_vector(trial)
        for pr in segment_axes(trial.time_s, trial.wrench, PAPER):
            assert set(pr.clean[:, 6].astype(int)) <= set(range(1, 10))
            res = compose_axis(pr.clean, sd, PAPER)
            assert len(res.passes) == PAPER.compositions.cleanup_cycles + 1
            assert set(res.final[:, 0].astype(int)) <= {MC_A, MC_I, MC_D, MC_K, MC_PC, MC_NC,
                                                       MC_C, MC_U}
