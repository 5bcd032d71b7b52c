"""Discrete Bayes filter over the six LLBs of one axis and one automaton state (spec §7.3).

Tiny pure functions in the style of ``filterpy.discrete_bayes``; every array may carry leading
batch dimensions (axes, samples), the LLB hypotheses are always the last dimension.

Why not ``filterpy.discrete_bayes`` itself: its ``predict`` is a convolution of the belief with
a shift kernel (translation-invariant motion on a circular grid), while the LLB model is a
general 6x6 Markov matrix; its ``update``/``normalize`` normalise over the *whole* array, so
they cannot be vectorised over the six axes, and they work in linear space (a Gaussian density
of a long cumulative duration underflows to 0 and the posterior becomes NaN). The functions here
compute the same thing (``update`` equals ``filterpy.discrete_bayes.update`` for one axis, a
test checks it) with a matrix prediction, per-axis normalisation and a safe fallback.

Two variants (spec §9 rows 16-18):

* ``code`` (profile ``rcbht-2016``): the prediction is the static training prior ``T @ pi``
  every step; each hypothesis i is scored with its own sticky cumulative duration x_i by the
  one-sided normal tail ``min(Phi, 1 - Phi)`` with the code's clamps.
* ``paper`` (profile ``paper-2012``): recursive prediction ``T @ bel`` from ``bel_0 = pi``; the
  scalar cumulative duration z of the observed LLB is scored under every hypothesis by the
  Gaussian density N(z; mu_i, sigma_i^2), in log space, with a variance floor.

An update whose evidence is zero for every hypothesis (the code's first sample of a state) does
not produce NaN: the belief falls back to the prediction and the sample is flagged invalid.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

FILTER_VARIANTS = ("code", "paper")
LOG_2PI = float(np.log(2.0 * np.pi))
TAIL_CLAMP_HIGH = 0.999
TAIL_CLAMP_LOW = 0.001
BELIEF_FLOOR = 1e-300
"""Smallest belief the recursive filter keeps (see :func:`run_paper`)."""


def normalize(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalise over the last axis. Returns (p / sum, valid) with valid = sum > 0 and finite;
    invalid rows come back uniform (never NaN)."""
    p = np.asarray(p, dtype=float)
    total = p.sum(axis=-1, keepdims=True)
    valid = np.isfinite(total) & (total > 0.0)
    safe = np.where(valid, total, 1.0)
    uniform = np.full_like(p, 1.0 / p.shape[-1])
    return np.where(valid, p / safe, uniform), valid[..., 0]


def predict(belief: np.ndarray, transition: np.ndarray) -> np.ndarray:
    """Prediction ``bel-(i) = sum_j T(i, j) bel(j)`` (row i = LLB at t, column j = at t-1),
    renormalised (the shipped T sums to 1 over all cells, not per column)."""
    pred = np.einsum("...ij,...j->...i", transition, belief)
    return normalize(pred)[0]


def update(prior: np.ndarray, likelihood: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Correction ``bel = eta * L * bel-`` (linear likelihoods).

    Returns (posterior, valid). Where the evidence is zero everywhere the posterior is the
    prior (normalised) and valid is False.
    """
    post, valid = normalize(np.asarray(likelihood, float) * prior)
    fallback = normalize(prior)[0]
    return np.where(valid[..., None], post, fallback), valid


def update_log(prior: np.ndarray, log_likelihood: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Correction with log-likelihoods (shifted by their maximum, so nothing underflows to an
    all-zero posterior). Returns (posterior, valid)."""
    ll = np.asarray(log_likelihood, float)
    top = np.max(ll, axis=-1, keepdims=True)
    finite = np.isfinite(top)
    scaled = np.exp(ll - np.where(finite, top, 0.0))
    return update(prior, np.where(finite, scaled, 0.0))


def gaussian_log_density(z: np.ndarray, mean: np.ndarray, var: np.ndarray,
                         var_floor: float) -> np.ndarray:
    """log N(z; mean, max(var, var_floor)) [z, mean in s, var in s^2], broadcasting z over the
    last (hypothesis) axis of mean/var."""
    v = np.maximum(np.asarray(var, float), var_floor)
    d = np.asarray(z, float)[..., None] - mean
    return -0.5 * (LOG_2PI + np.log(v) + d * d / v)


def tail_likelihood(x: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """The code's likelihood (spec §7.3): ``min(Phi, 1 - Phi)`` of each hypothesis' own
    cumulative duration x_i, with Phi exactly 1 -> 0.999, exactly 0 -> 0.001, x_i = 0 -> 0.
    sigma = 0 (LLB never or identically seen in training) gives 0.001 for every x > 0, as in
    MATLAB and Octave."""
    x = np.asarray(x, float)
    var = np.asarray(var, float)
    pos = var > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = ndtr((x - mean) / np.sqrt(np.where(pos, var, 1.0)))
    # NaN (0/0) and the 0/1 of a zero sigma end as 0.001: treat them as Phi = 0.
    phi = np.where(pos & ~np.isnan(phi), phi, 0.0)
    # Phi == 1 -> 0.999 -> 1 - 0.999; Phi == 0 -> 0.001; else min(Phi, 1 - Phi).
    z = np.minimum(phi, 1.0 - phi)
    z[phi == 1.0] = 1.0 - TAIL_CLAMP_HIGH
    z[phi == 0.0] = TAIL_CLAMP_LOW
    z[x == 0.0] = 0.0
    return z


def static_prediction(transition: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """The code's prediction, the same every step: ``T @ pi`` (normalised)."""
    return predict(prior, transition)


def run_code(transition: np.ndarray, prior: np.ndarray, mean: np.ndarray, var: np.ndarray,
             sticky_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rcbht-2016`` filter over a whole state, vectorised over samples and axes.

    transition (A, 6, 6), prior/mean/var (A, 6), sticky_x (K, A, 6) seconds.
    Returns beliefs (K, A, 6) and valid (K, A).
    """
    pred = static_prediction(transition, prior)
    return update(pred[None], tail_likelihood(sticky_x, mean[None], var[None]))


def step_paper(belief: np.ndarray, transition: np.ndarray, log_likelihood: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """One ``paper-2012`` step: recursive prediction then log-space correction."""
    return update_log(predict(belief, transition), log_likelihood)


def run_paper(transition: np.ndarray, prior: np.ndarray, mean: np.ndarray, var: np.ndarray,
              z: np.ndarray, observed: np.ndarray, var_floor: float,
              belief_floor: float = BELIEF_FLOOR) -> tuple[np.ndarray, np.ndarray]:
    """``paper-2012`` filter over a whole state.

    z (K, A) cumulative duration of the observed LLB [s]; observed (K, A) False where no
    usable LLB is current (then the step is a pure prediction). Starts from ``bel_0 = pi``.
    ``belief_floor``: after each step every belief is at least this (then renormalised), so a
    hypothesis whose belief would underflow to exactly 0 (never-seen LLBs are absorbing states
    of the transition model) can still recover when the evidence favours it; it stands in for
    log-space beliefs at a fraction of the cost.
    Returns beliefs (K, A, 6) and valid (K, A).
    """
    k_steps, n_axes = z.shape
    n = prior.shape[-1]
    ll = gaussian_log_density(z, mean[None], var[None], var_floor)
    ll = np.where(observed[..., None], ll, 0.0)
    # Shift once for all samples (same result as update_log, outside the sequential loop).
    lik = np.exp(ll - ll.max(axis=-1, keepdims=True)).reshape(k_steps, n_axes * n)
    bel0 = normalize(prior)[0]
    fast = _run_paper_fast(transition, lik.reshape(k_steps, n_axes, n), bel0, belief_floor)
    if fast is not None:
        return fast, np.ones((k_steps, n_axes), dtype=bool)
    # All axes in one block-diagonal matrix: one mat-vec per step instead of one per axis.
    block = np.zeros((n_axes * n, n_axes * n))
    for a in range(n_axes):
        block[a * n:(a + 1) * n, a * n:(a + 1) * n] = transition[a]
    out = np.empty((k_steps, n_axes, n))
    valid = np.ones((k_steps, n_axes), dtype=bool)
    bel = bel0.reshape(-1)
    for k in range(k_steps):
        # Careful path (some evidence is zero everywhere on an axis): fall back per axis.
        post = (block @ bel) * lik[k]
        post2 = post.reshape(n_axes, n)
        total = post2.sum(axis=1, keepdims=True)
        if total.min() > 0.0:
            cur = post2 / total
        else:
            ok = total[:, 0] > 0.0
            pred = normalize((block @ bel).reshape(n_axes, n))[0]
            cur = np.where(ok[:, None], post2 / np.where(total > 0, total, 1.0), pred)
            valid[k] = ok
        if belief_floor > 0.0:
            np.maximum(cur, belief_floor, out=cur)
        out[k] = cur
        bel = cur.reshape(-1)
    return out, valid


def _run_paper_fast(transition: np.ndarray, lik: np.ndarray, bel0: np.ndarray,
                    belief_floor: float) -> np.ndarray | None:
    """The recursion ``bel_k = eta * lik_k * (T @ bel_{k-1})`` in about 3 sqrt(K) vectorised
    steps instead of K: the samples are cut into chunks of c ~ sqrt(K); (1) the step matrices
    ``diag(lik_k) T`` of every chunk are multiplied together, all chunks at once (rescaled, the
    scale cancels in the normalisation); (2) the chunk products carry the belief from chunk
    start to chunk start; (3) inside the chunks the steps run again, all chunks at once, with
    the per-step normalisation and floor. Agrees with the per-step loop to ~1e-15 on the
    authors' trials. Returns None if some total evidence was ever 0 (careful loop instead).

    lik (K, A, n) per-sample likelihoods (max 1 per axis), transition (A, n, n), bel0 (A, n).
    """
    k_steps, n_axes, n = lik.shape
    chunk = max(1, int(np.sqrt(k_steps)))
    m = -(-k_steps // chunk)
    pad = m * chunk - k_steps
    lk = np.concatenate([lik, np.ones((pad, n_axes, n))]) if pad else lik
    steps = (lk[..., :, None] * transition[None]).reshape(m, chunk, n_axes, n, n)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        prod = steps[:, 0].copy()
        for i in range(1, chunk):
            prod = steps[:, i] @ prod
            prod /= prod.max(axis=(-2, -1), keepdims=True)
        starts = np.empty((m, n_axes, n, 1))
        b = bel0[..., None]
        for j in range(m):
            starts[j] = b
            b = prod[j] @ b
            b /= b.sum(axis=-2, keepdims=True)
            np.maximum(b, belief_floor, out=b)
        out = np.empty((m, chunk, n_axes, n, 1))
        b = starts
        for i in range(chunk):
            b = steps[:, i] @ b
            b /= b.sum(axis=-2, keepdims=True)
            np.maximum(b, belief_floor, out=b)
            out[:, i] = b
    out = out.reshape(m * chunk, n_axes, n)[:k_steps]
    return out if np.isfinite(out).all() else None
