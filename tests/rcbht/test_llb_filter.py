"""Bayes filter over LLBs (rcbht.llb_filter): hand-computed cases, normalisation, safety."""

from __future__ import annotations

import numpy as np
from filterpy import discrete_bayes
from hypothesis import given, settings
from hypothesis import strategies as st

from rcbht import llb_filter as F

# Two LLBs, T[i, j] = P(LLB i at t | LLB j at t-1).
T2 = np.array([[0.9, 0.2], [0.1, 0.8]])


def test_two_llb_predict_update_by_hand():
    bel0 = np.array([0.5, 0.5])
    pred = F.predict(bel0, T2)
    np.testing.assert_allclose(pred, [0.55, 0.45])  # 0.9*.5+0.2*.5, 0.1*.5+0.8*.5
    post, valid = F.update(pred, np.array([0.2, 0.6]))
    # 0.55*0.2 = 0.11, 0.45*0.6 = 0.27, sum 0.38
    np.testing.assert_allclose(post, [0.11 / 0.38, 0.27 / 0.38])
    assert valid


def test_two_llb_gaussian_step_by_hand():
    # z = 1 s; hypothesis 0: mu 1, var 1 -> N = 1/sqrt(2 pi); hypothesis 1: mu 2, var 1 ->
    # N = exp(-0.5)/sqrt(2 pi). Prior after prediction [0.55, 0.45].
    ll = F.gaussian_log_density(np.array(1.0), np.array([1.0, 2.0]), np.array([1.0, 1.0]), 1e-9)
    root2pi = np.sqrt(2 * np.pi)
    np.testing.assert_allclose(np.exp(ll), [1 / root2pi, np.exp(-0.5) / root2pi])
    post, valid = F.step_paper(np.array([0.5, 0.5]), T2, ll)
    a, b = 0.55, 0.45 * np.exp(-0.5)
    np.testing.assert_allclose(post, [a / (a + b), b / (a + b)])
    # run_paper over two samples, one axis, gives the same first step
    beliefs, ok = F.run_paper(T2[None], np.array([[0.5, 0.5]]), np.array([[1.0, 2.0]]),
                              np.array([[1.0, 1.0]]), np.array([[1.0], [1.0]]),
                              np.array([[True], [False]]), 1e-9)
    np.testing.assert_allclose(beliefs[0, 0], [a / (a + b), b / (a + b)])
    np.testing.assert_allclose(beliefs[1, 0], F.predict(beliefs[0, 0], T2))  # pure prediction
    assert ok.all()


def test_update_equals_filterpy_discrete_bayes():
    prior = np.array([0.1, 0.2, 0.3, 0.15, 0.05, 0.2])
    lik = np.array([0.3, 0.01, 0.5, 0.2, 0.9, 0.05])
    ours, _ = F.update(prior, lik)
    np.testing.assert_allclose(ours, discrete_bayes.update(lik, prior.copy()))


def test_code_tail_likelihood_by_hand():
    # x = 0 -> 0; x = mu -> Phi = 0.5 -> 0.5; sigma = 0 -> 0.001; x = mu + 2 sigma -> 1 - Phi(2)
    x = np.array([0.0, 1.0, 2.0, 3.0])
    mu = np.array([1.0, 1.0, 1.0, 1.0])
    var = np.array([1.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(F.tail_likelihood(x, mu, var),
                               [0.0, 0.5, 0.001, 0.022750131948179195], rtol=1e-9)
    # Phi exactly 1 -> 0.999 -> 1 - 0.999 = 0.001
    assert F.tail_likelihood(np.array([100.0]), np.array([0.0]), np.array([1.0]))[0] \
        == np.float64(1.0) - 0.999


def test_zero_evidence_falls_back_to_prediction_and_is_flagged():
    prior = np.array([[0.25, 0.75], [0.5, 0.5]])
    post, valid = F.update(prior, np.array([[0.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(post[0], [0.25, 0.75])
    np.testing.assert_allclose(post[1], [1.0, 0.0])
    assert valid.tolist() == [False, True]


def test_far_measurement_does_not_underflow_to_nan():
    # Every density underflows in linear space (z 1000 sigma away); log space keeps a belief.
    ll = F.gaussian_log_density(np.array(50.0), np.array([0.0, 1.0]), np.array([1e-6, 1e-6]),
                                2.5e-5)
    assert np.all(np.exp(ll) == 0.0)
    post, valid = F.update_log(np.array([0.5, 0.5]), ll)
    assert valid and np.all(np.isfinite(post)) and post[1] == 1.0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans())
def test_beliefs_sum_to_one_never_nan(seed, zero_var):
    rng = np.random.default_rng(seed)
    n_axes, k = 6, 40
    counts = rng.integers(0, 5, (n_axes, 6, 6)) + 7 * np.eye(6)
    trans = counts / counts.sum(axis=(1, 2), keepdims=True)
    prior = rng.random((n_axes, 6)) * (rng.random((n_axes, 6)) > 0.3)
    mean = rng.random((n_axes, 6)) * 3
    var = np.zeros((n_axes, 6)) if zero_var else rng.random((n_axes, 6)) * 0.2
    z = rng.random((k, n_axes)) * 20
    observed = rng.random((k, n_axes)) > 0.2
    for bel, valid in (F.run_paper(trans, prior, mean, var, z, observed, 2.5e-5),
                       F.run_code(trans, prior, mean, var, rng.random((k, n_axes, 6)) * 5
                                  * (rng.random((k, n_axes, 6)) > 0.5))):
        assert bel.shape == (k, n_axes, 6)
        assert np.all(np.isfinite(bel))
        np.testing.assert_allclose(bel.sum(axis=-1), 1.0)
        assert valid.dtype == bool


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 400))
def test_vectorised_paper_filter_equals_the_per_step_functions(seed, k):
    """run_paper (chunked, all axes at once) = a loop of step_paper + the belief floor."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 4, (6, 6, 6)) + 7 * np.eye(6)
    trans = counts / counts.sum(axis=(1, 2), keepdims=True)
    prior = rng.random((6, 6)) * (rng.random((6, 6)) > 0.3) + 1e-3
    mean, var = rng.random((6, 6)) * 2, rng.random((6, 6)) * 0.1
    z = np.cumsum(rng.random((k, 6)) * 0.01, axis=0)
    observed = rng.random((k, 6)) > 0.1
    fast, valid = F.run_paper(trans, prior, mean, var, z, observed, 2.5e-5)
    bel = F.normalize(prior)[0]
    for i in range(k):
        ll = F.gaussian_log_density(z[i], mean, var, 2.5e-5)
        ll = np.where(observed[i][:, None], ll, 0.0)
        bel, _ = F.step_paper(bel, trans, ll)
        bel = np.maximum(bel, F.BELIEF_FLOOR)
        np.testing.assert_allclose(fast[i], bel, atol=1e-9)
    assert valid.all()
