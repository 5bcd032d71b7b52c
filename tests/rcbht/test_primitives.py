"""Primitive layer: spec §10.2 (Example A) and §10.5 (Example B) number by number, the §10.6
rule tests, the Segments writer (Appendix A.1, E-1), a property test, and stage-by-stage
fidelity against the Octave oracle."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcbht.fidelity import read_stages, segments_identical, stage
from rcbht.labels import BNEG, BPOS, CONS, MNEG, MPOS, NIMP, PIMP, SNEG, SPOS
from rcbht.primitives import (
    PrimitiveError,
    _fma,
    _fma_many,
    _polyfit_windows,
    axis_domain,
    axis_thresholds,
    classify_gradients,
    merge_by_duration,
    merge_repeated,
    polyfit_octave,
    rsq_octave,
    segment_axes,
    segment_axis,
    window_fit_octave,
)
from rcbht.profiles import (
    AXES,
    GradientThresholds,
    for_strategy,
    get_profile,
    with_calibration,
)
from rcbht.trial import find_trials, read_trial
from rcbht.writers import format_segments, write_segments

P16 = get_profile("rcbht-2016")
PARAMS = P16.primitives

# Spec §10.2, statData before clean-up (9 significant digits).
EXAMPLE_A_RAW = np.array([
    [0.999955556, 1.00013333, 0.999777778, 0, 0.1, 0.00355555556, CONS],
    [1.02566176, 1.16183824, 0.889485294, 0.1, 0.15, 5.44705882, SPOS],
    [1.44852941, 1.67647059, 1.22058824, 0.15, 0.2, 9.11764706, SPOS],
    [1.38687229, 1.76177489, 1.0119697, 0.2, 0.275, -9.9974026, SNEG],
    [1.22759091, 3.72745455, -1.27227273, 0.275, 0.3, 199.989091, PIMP],
    [5.5455, 5.54572727, 5.54527273, 0.3, 0.325, -0.0181818182, CONS],
    [6.22713636, 8.727, 3.72727273, 0.325, 0.35, -199.989091, NIMP],
    [1, 1.002, 0.998, 0.35, 0.395, 0.0242424242, CONS],
])

# Spec §10.2 segmentation trace: window (1-based, inclusive), slope, SSr and SSt before the
# floors, R² used (None: the table gives no figure, e.g. "≈0").
EXAMPLE_A_TRACE = [
    ((1, 6), 0.0685714, "2.19e-5", "2.40e-5", 1.0),
    ((1, 11), None, "4.36e-5", "4.36e-5", 1.0),
    ((1, 16), 0.00941176, "6.32e-5", "6.40e-5", 1.0),
    ((1, 21), None, "8.38e-5", "8.38e-5", 1.0),
    ((1, 26), 0.00355556, "1.0354e-4", "1.0400e-4", 0.00444),
    ((21, 31), 0.0181818, "3.91e-5", "4.00e-5", 1.0),
    ((21, 36), 5.44705882, "0.15722", "0.40941", 0.615998),
    ((31, 41), 20, None, "1.1", 1.0),
    ((31, 46), 9.11764706, "0.63088", "1.3375", 0.528312),
    ((41, 51), -20.0181818, "2.7e-6", "1.1020", 1.0),
    ((41, 56), -14.5552941, "0.15862", "1.9594", 0.919048),
    ((41, 61), -9.9974026, "0.48556", "2.4096", 0.798485),
    ((56, 66), 199.989091, "28.183", "138.17", 0.796029),
    ((61, 71), -0.0181818, "112.75", "112.75", 0.0),
    ((66, 76), -199.989091, "28.194", "138.18", 0.795966),
    ((71, 80), 0.0242424, "3.88e-5", "4.00e-5", 1.0),
]


def _close(a, b, rel=2e-8):
    np.testing.assert_allclose(a, b, rtol=rel, atol=1e-9)


# ------------------------------------------------------------------------------ Example A


def test_example_a_domain(signal_a):
    assert axis_domain(signal_a, PARAMS) == pytest.approx(8.11804, abs=1e-12)


def _printed(text: str) -> tuple[float, float]:
    """A figure as the spec prints it: (value, half a unit of its last printed digit)."""
    mantissa, _, exp = text.partition("e")
    decimals = len(mantissa.partition(".")[2])
    return float(text), 0.5 * 10.0 ** (-decimals + (int(exp) if exp else 0))


def test_example_a_trace(t80, signal_a):
    for (s, e), slope, ssr, sst, rsq in EXAMPLE_A_TRACE:
        fit = window_fit_octave(t80[s - 1:e], signal_a[s - 1:e], PARAMS)
        if slope is None:
            assert abs(fit.slope) < 1e-9
        else:
            assert fit.slope == pytest.approx(slope, rel=1e-6, abs=1e-7), (s, e)
        for got, want in ((fit.ss_resid, ssr), (fit.ss_total, sst)):
            if want is not None:
                value, tol = _printed(want)
                assert abs(got - value) <= tol, (s, e, got, want)
        assert fit.rsq == pytest.approx(rsq, abs=1e-5), (s, e)
    # the floors: step 1 has SSr and SSt below 1e-4, so 0/0 → NaN → R² = 1
    fit = window_fit_octave(t80[:6], signal_a[:6], PARAMS)
    assert fit.ss_resid < 1e-4 and fit.ss_total < 1e-4 and fit.rsq == 1.0


@pytest.mark.parametrize("numerics", ["octave", "fast"])
def test_example_a_primitives(t80, signal_a, numerics):
    res = segment_axis(t80, signal_a, 2, axis_domain(signal_a, PARAMS), P16, numerics)
    assert res.axis == "Fz"
    assert res.thresholds == GradientThresholds.symmetric(70, 46, 23, 1)
    _close(res.raw, EXAMPLE_A_RAW)
    # P1: rows 2-3 (spos, spos) merge; P2 changes nothing: 7 primitives.
    merged_row = [1.23709559, 1.67647059, 0.889485294, 0.1, 0.2, 7.28235294, SPOS]
    expected = np.vstack([EXAMPLE_A_RAW[:1], merged_row, EXAMPLE_A_RAW[3:]])
    _close(res.merged, expected)
    _close(res.clean, expected)
    assert [int(v) for v in res.clean[:, 6]] == [CONS, SPOS, SNEG, PIMP, CONS, NIMP, CONS]


def test_example_a_segments_file(t80, signal_a):
    res = segment_axis(t80, signal_a, 2, axis_domain(signal_a, PARAMS), P16)
    fresh = format_segments(res.raw, drop_first_iteration=True)
    rerun = format_segments(res.raw, drop_first_iteration=False)
    assert fresh.startswith("Iteration : 2\n")
    block5 = ("Iteration : 5\nAverage   : 1.22759\nMax Val   : 3.72745\nMin Val   : -1.27227\n"
              "Start     : 0.27500\nFinish    : 0.30000\nGradient  : 199.98909\n"
              "Grad Label: pimp  \n\n")
    assert block5 in fresh
    block1 = ("Iteration : 1\nAverage   : 0.99996\nMax Val   : 1.00013\nMin Val   : 0.99978\n"
              "Start     : 0.00000\nFinish    : 0.10000\nGradient  : 0.00356\n"
              "Grad Label: cons  \n\n")
    assert rerun == block1 + fresh
    assert fresh.endswith("Grad Label: cons  \n\n") and fresh.count("Iteration") == 7
    # a single-segment axis keeps Iteration 1 even on a fresh run (zero column of §10.1)
    zero = segment_axis(t80, np.zeros(80), 0, 0.0, P16)
    assert format_segments(zero.raw, True).startswith("Iteration : 1\n")
    assert zero.raw.shape == (1, 7) and zero.raw[0, 6] == CONS


def test_write_segments_per_profile(tmp_path, t80, signal_a):
    res = segment_axis(t80, signal_a, 2, axis_domain(signal_a, PARAMS), P16)
    fresh = write_segments(tmp_path / "a", "Fz", res.raw, P16)
    assert fresh == tmp_path / "a" / "Segments" / "Segement_Fz.txt"
    assert fresh.read_text().startswith("Iteration : 2\n")  # E-1 under rcbht-2016
    fixed = write_segments(tmp_path / "b", "Fz", res.raw, get_profile("paper-2012"), arm="L")
    assert fixed.name == "Segement_Fz_L.txt"
    assert fixed.read_text().startswith("Iteration : 1\n")  # fixed under paper-2012
    assert sorted(p.name for p in fixed.parent.iterdir()) == ["Segement_Fz_L.txt"]  # no temp


# ------------------------------------------------------------------------------ Example B


def test_example_b_primitives(t80, signal_b):
    res = segment_axis(t80, signal_b, 2, axis_domain(signal_b, PARAMS), P16)
    expected = [  # label, start, finish, gradient
        (SPOS, 0, 0.1, 1.57333333), (SPOS, 0.1, 0.15, 11.9205882),
        (SNEG, 0.15, 0.225, -10.9116883), (PIMP, 0.225, 0.25, 145.443636),
        (PIMP, 0.25, 0.275, 90.9272727), (NIMP, 0.275, 0.3, -218.170909),
        (SNEG, 0.3, 0.325, -18.2), (CONS, 0.325, 0.395, 0.0),
    ]
    got = [(int(r[6]), r[3], r[4], r[5]) for r in res.raw]
    assert [g[0] for g in got] == [e[0] for e in expected]
    _close([g[1:] for g in got], [e[1:] for e in expected])
    assert res.raw[-1, 5] == 0.0  # exactly 0 with the oracle's numerics (prints 0.00000)
    assert "Gradient  : 0.00000\n" in format_segments(res.raw, True)
    # P1 merges spos+spos and pimp+pimp
    assert [int(v) for v in res.merged[:, 6]] == [SPOS, SNEG, PIMP, NIMP, SNEG, CONS]
    _close(res.merged[2, [0, 5]], [2.70440909, 118.185455])


# ------------------------------------------------------------------------------ §10.6 rules


@pytest.mark.parametrize(("g", "label"), [
    (70, PIMP), (69.999, BPOS), (46, BPOS), (45.999, MPOS), (23, MPOS), (22.999, SPOS),
    (1, SPOS), (0.999, CONS), (0, CONS), (-0.5, CONS), (-1, SNEG), (-22.999, SNEG),
    (-23, MNEG), (-46, BNEG), (-69.999, BNEG), (-70.001, NIMP),
])
def test_gradient_classes(g, label):
    th = axis_thresholds(0, 10.0, PARAMS)
    assert classify_gradients(np.array([g]), th, PARAMS)[0] == label


def test_gradient_equal_to_nimp_is_an_error_only_under_rcbht_2016():
    th = axis_thresholds(0, 10.0, PARAMS)
    with pytest.raises(PrimitiveError, match="E-9"):
        classify_gradients(np.array([-70.0]), th, PARAMS)
    paper = get_profile("paper-2012").primitives
    assert classify_gradients(np.array([-1000.0]), axis_thresholds(0, 1.0, paper),
                              paper)[0] == NIMP


def test_moment_axis_scaling():
    th = axis_thresholds(3, 1.8, PARAMS)
    labels = classify_gradients(np.array([7, 0.1, 0.0999]), th, PARAMS)
    assert list(labels) == [PIMP, SPOS, CONS]
    assert axis_thresholds(3, 1.9, PARAMS).pimp == 70  # domain 1.9: unscaled
    assert axis_thresholds(0, 1.0, PARAMS).pimp == 70  # force axes never scaled
    paper = get_profile("paper-2012").primitives
    assert axis_thresholds(4, 0.5, paper).pimp == 1000  # no scaling in paper-2012


def test_failure_strategy_scales_moments_below_domain_4():
    params = for_strategy(P16, "SIM_HIRO_ONE_SA_FAILURE").primitives
    assert axis_thresholds(4, 3.0, params).pimp == 7.0
    assert axis_thresholds(4, 4.0, params).pimp == 70.0
    assert axis_thresholds(4, 3.0, PARAMS).pimp == 70.0  # HIRO side approach: only below 1.9


def test_calibrated_thresholds(tmp_path):
    values = [27.31592, 18.32932, 9.34272, 0.35612, -0.35612, -9.34272, -18.32932, -27.31592]
    (tmp_path / "Fx.dat").write_text("".join(f"{v:.5f}\n" for v in values))
    params = with_calibration(P16, tmp_path).primitives
    assert axis_thresholds(0, 5.0, params).as_tuple() == tuple(values)
    small = axis_thresholds(0, 1.0, params)  # domain < 1.9: pimp/10 and the spectrum
    assert small.pimp == pytest.approx(2.731592)
    assert small.spos == pytest.approx(0.35612)
    assert small.nimp == pytest.approx(-2.731592)
    assert axis_thresholds(1, 1.0, params).pimp == 70  # no file for Fy: defaults


def test_alternating_signal_first_window_special_case():
    t = np.array([float(f"{k * 0.005:.3f}") for k in range(26)])
    y = np.array([0.0, 5.0] * 13)
    res = segment_axis(t, y, 2, axis_domain(y, PARAMS), P16)
    first, second = res.raw[0], res.raw[1]
    assert (first[3], first[4]) == (0.0, 0.025)
    assert first[5] == pytest.approx(85.714, abs=1e-3) and first[6] == PIMP
    assert (second[3], second[4]) == (0.025, 0.025 + 0.025 / 20)  # one sample: Finish += /20
    assert second[5] == pytest.approx(-85.714, abs=1e-3) and second[6] == NIMP


def test_bad_arrays_are_rejected():
    t = np.arange(10) * 0.005
    with pytest.raises(ValueError, match="finite"):
        segment_axis(t, np.r_[np.ones(9), np.nan], 0, 1.0, P16)
    with pytest.raises(ValueError, match="strictly increasing"):
        segment_axis(np.r_[t[:5], t[:5]], np.ones(10), 0, 1.0, P16)
    with pytest.raises(ValueError, match="numerics"):
        segment_axis(t, np.ones(10), 0, 1.0, P16, numerics="matlab")


def test_small_noise_windows_always_pass():
    t = np.arange(24) * 0.005
    y = 3.0 + np.array([-0.002, 0.002] * 12)
    res = segment_axis(t, y, 0, 10.0, P16)
    assert res.raw.shape[0] == 1 and res.raw[0, 6] == CONS


def test_final_window_never_cut():
    t = np.arange(13) * 0.005
    y = np.array([1.0] * 6 + [5, 1, 5, 1, 5, 1, 5])
    assert rsq_octave(t[5:], y[5:], PARAMS) == pytest.approx(0.048, abs=1e-3)
    res = segment_axis(t, y, 2, 10.0, P16)
    last = res.raw[-1]
    assert last[3] == t[5] and last[4] == t[-1]
    assert (last[1], last[2]) == (5.0, 1.0)  # raw samples 6..13
    assert res.raw.shape[0] == 2


def _prims(*rows):
    return np.array([[(mx + mn) / 2, mx, mn, s, f, 0.0, lbl] for lbl, mx, mn, s, f in rows])


def test_cleanup_long_first_absorbs_short_second():
    out = merge_by_duration(_prims((SPOS, 1.0, 0.0, 0, 1), (SNEG, 0.8, 0.0, 1, 1.1)), PARAMS)
    assert out.shape[0] == 1 and out[0, 6] == SPOS and (out[0, 3], out[0, 4]) == (0, 1.1)


def test_cleanup_short_first_takes_second_label():
    out = merge_by_duration(_prims((SPOS, 1.0, 0.0, 0, 0.1), (SNEG, 0.8, 0.0, 0.1, 1.1)),
                            PARAMS)
    assert out.shape[0] == 1 and out[0, 6] == SNEG and (out[0, 3], out[0, 4]) == (0, 1.1)


def test_cleanup_run_divides_by_k():
    rows = np.array([[a, 1, 0, s, s + 1, g, SPOS] for a, g, s in ((1, 5, 0), (2, 6, 1),
                                                                    (3, 7, 2))], dtype=float)
    out = merge_repeated(rows, PARAMS)
    assert out.shape[0] == 1 and out[0, 0] == 3.0 and out[0, 5] == 9.0  # E-11
    fixed = merge_repeated(rows, get_profile("paper-2012").primitives)
    assert fixed[0, 0] == 2.0 and fixed[0, 5] == 6.0


def test_cleanup_impulse_first_is_never_merged():
    out = merge_by_duration(_prims((PIMP, 1.0, 0.0, 0, 0.1), (CONS, 1.0, 0.0, 0.1, 2.0)),
                            PARAMS)
    assert out.shape[0] == 2


def test_cleanup_short_impulse_absorbed_into_constant():
    out = merge_by_duration(_prims((CONS, 1.0, 0.0, 0, 1.0), (PIMP, 1.5, 0.0, 1.0, 1.05)),
                            PARAMS)
    assert out.shape[0] == 1 and out[0, 6] == CONS and out[0, 4] == 1.05


# ------------------------------------------------------------------------------ properties


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(-50, 50, allow_nan=False), min_size=6, max_size=300),
       st.sampled_from([0.001, 0.005, 0.01]), st.integers(0, 5))
def test_random_signals_tile_the_time_axis(values, period, axis):
    t = np.arange(len(values)) * period
    y = np.asarray(values)
    try:
        res = segment_axis(t, y, axis, axis_domain(y, PARAMS), P16)
    except PrimitiveError:
        return  # a slope exactly equal to nimp: the original's own error (E-9)
    for m in (res.raw, res.merged, res.clean):
        assert m.shape[0] >= 1
        # a one-sample segment's Finish is pushed to s + s/20 (spec §3.2 note 4, E-7); map
        # it back to its sample s before checking the tiling
        pushed = {tk + tk / 20: tk for tk in t.tolist()}
        finish = np.array([f if f in set(t.tolist()) else pushed[f] for f in m[:, 4].tolist()])
        assert m[0, 3] == t[0] and finish[-1] == t[-1]
        assert set(m[:, 6].astype(int)) <= set(range(1, 10))
        assert np.isin(m[:, 3], t).all() and np.isin(finish, t).all()
        # consecutive segments share their boundary sample: no gap, no overlap
        assert np.array_equal(m[1:, 3], finish[:-1])
        assert np.all(finish >= m[:, 3])


# ------------------------------------------------------------------------------ numerics


def test_batched_fits_equal_per_window_lapack_bit_for_bit():
    """The batched fits (stacked QR, products, vectorised fused back substitution) give the
    same bits as one LAPACK dgeqp3/dorgqr call per window, pivoted windows included."""
    rng = np.random.default_rng(7)
    n = 3000
    t = np.round(np.arange(n) * 0.005, 3)
    y2 = np.cumsum(rng.normal(0, 0.05, (6, n)), axis=1).round(6)
    lengths = rng.integers(2, 60, 600)
    starts = np.concatenate([rng.integers(0, 150, 100), rng.integers(0, n - 61, 500)])
    axes = rng.integers(0, 6, 600)
    slopes, icpts = _polyfit_windows(t, y2, axes, starts, starts + lengths - 1)
    for i in range(600):
        s0, e0 = int(starts[i]), int(starts[i] + lengths[i])
        assert (slopes[i], icpts[i]) == polyfit_octave(t[s0:e0], y2[axes[i], s0:e0])


def test_fused_multiply_add_is_correctly_rounded():
    from fractions import Fraction

    rng = np.random.default_rng(11)
    n = 3000
    a = rng.normal(size=n) * 10.0 ** rng.integers(-5, 5, n)
    b = rng.normal(size=n) * 10.0 ** rng.integers(-5, 5, n)
    c = -(a * b) * (1 + rng.normal(size=n) * 10.0 ** rng.integers(-17, -1, n))  # cancellation
    c[::3] = rng.normal(size=c[::3].shape)
    got = _fma_many(a, b, c)
    for i in range(n):
        exact = float(Fraction(float(a[i])) * Fraction(float(b[i])) + Fraction(float(c[i])))
        assert got[i] == exact and _fma(float(a[i]), float(b[i]), float(c[i])) == exact


@pytest.mark.parametrize("numerics", ["octave", "fast"])
def test_numerics_agree_on_decisions(numerics):
    rng = np.random.default_rng(3)
    t = np.round(np.arange(1500) * 0.005, 3)
    w = np.cumsum(rng.normal(0, 0.2, (1500, 6)), axis=0).round(6)
    ref = segment_axes(t, w, P16, numerics="octave")
    got = segment_axes(t, w, P16, numerics=numerics)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_array_equal(a.raw[:, [3, 4, 6]], b.raw[:, [3, 4, 6]])
        np.testing.assert_allclose(a.raw, b.raw, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------------------ oracle

HANDFUL = 6


def _oracle_trials(shared_data, n=None):
    out = []
    for trial_dir in find_trials([shared_data / "hiro_sim", shared_data / "real_hiro"]):
        if (trial_dir / "rcbht_octave" / "full_precision" / "segments.csv.gz").exists():
            out.append(trial_dir)
    if n is not None:  # spread over both splits and both kinds of trial
        step = max(1, len(out) // n)
        out = out[::step][:n]
    return out


def _check_trial(trial_dir):
    trial = read_trial(trial_dir)
    ref = read_stages(trial_dir / "rcbht_octave" / "full_precision" / "segments.csv.gz")
    results = segment_axes(trial.time_s, trial.wrench, P16)
    for j, axis in enumerate(AXES):
        res = results[j]
        for name, ours in (("raw", res.raw), ("merged", res.merged), ("clean", res.clean)):
            theirs = stage(ref, axis, name, 7)
            assert segments_identical(ours, theirs) is None, (trial_dir.name, axis, name)
            np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)
        # stage by stage from the oracle's own input
        np.testing.assert_allclose(merge_repeated(stage(ref, axis, "raw", 7), P16.primitives),
                                   stage(ref, axis, "merged", 7), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            merge_by_duration(stage(ref, axis, "merged", 7), P16.primitives),
            stage(ref, axis, "clean", 7), rtol=1e-9, atol=1e-9)
        with gzip.open(trial_dir / "rcbht_octave" / "Segments" / f"Segement_{axis}.txt.gz",
                       "rt") as fh:
            assert format_segments(res.raw, True) == fh.read(), (trial_dir.name, axis)


@pytest.mark.shared
def test_oracle_handful(shared_data):
    trials = _oracle_trials(shared_data, HANDFUL)
    assert len(trials) == HANDFUL
    for trial_dir in trials:
        _check_trial(trial_dir)


@pytest.mark.shared
@pytest.mark.slow
def test_oracle_all_trials(shared_data):
    trials = _oracle_trials(shared_data)
    assert len(trials) >= 204
    for trial_dir in trials:
        if trial_dir.name == "REALS__20160930-HIRO_SA-S-52":
            continue  # corrupted wrench file: our reader rejects it, as the original does
        _check_trial(trial_dir)
