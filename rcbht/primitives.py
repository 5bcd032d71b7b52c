"""Primitive layer (spec §2.4, §3): regression segmentation, segment statistics, gradient
classes and primitive clean-up, per axis.

Matrices keep the original's ``statData`` layout (m × 7 float): ``dAvg, dMax, dMin, dStart,
dFinish, dGradient, dLabel`` (times in s, gradients in units/s of the axis).

Segmentation decisions (R² against the threshold) are made for all windows of all axes at once
from block statistics merged with Chan's pairwise update; a window whose R², SSresid or SStotal
lies within a relative ``1e-8`` of its threshold is re-decided with the oracle's numerics
(spec §3.2 note 7: pivoted Householder QR, fused back substitution, left-to-right sums). The
emitted segments' fits use those numerics too when ``numerics="octave"`` (the default), so the
values are bit-identical with the Octave oracle; they are computed for all segments of all axes
at once (NumPy's stacked QR and products give the same bits as one LAPACK call per window, a
property the tests check). ``numerics="fast"`` takes the closed-form fit (values within a few
ulp, so some ``%.5f`` ties print differently; decisions unchanged).

Everything is a pure function of arrays (no state between calls), so a streaming verifier can
re-run any layer on a growing prefix.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from rcbht.labels import BNEG, BPOS, CONS, MNEG, MPOS, NIMP, PIMP, SNEG, SPOS
from rcbht.matlab_floats import ieee_div
from rcbht.profiles import AXES, GradientThresholds, PrimitiveParams, Profile

STAT_COLUMNS = ("dAvg", "dMax", "dMin", "dStart", "dFinish", "dGradient", "dLabel")
_AVG, _MAX, _MIN, _START, _FINISH, _GRAD, _LABEL = range(7)
_AMBIGUITY = 1e-8  # relative band around a threshold inside which a decision is recomputed
_MAX_BLOCKS = 20  # windows up to this many blocks are decided in the vectorised pass


class PrimitiveError(ValueError):
    """The original cannot label a segment (e.g. a slope exactly equal to nimp, E-9)."""


@dataclass(frozen=True)
class PrimitiveResult:
    """Primitives of one axis at each stage (``statData`` layout, m × 7).

    ``raw``: segments as emitted by the regression (what ``Segement_<Axis>.txt`` shows);
    ``merged``: after clean-up pass P1 (repeated labels); ``clean``: after P2 (duration
    context), the input of the composition layer. ``domain`` and ``thresholds`` are the axis
    domain (§2.4) and the gradient bounds used (§3.4).
    """

    axis_index: int
    domain: float
    thresholds: GradientThresholds
    raw: np.ndarray
    merged: np.ndarray
    clean: np.ndarray

    @property
    def axis(self) -> str:
        return AXES[self.axis_index]


# --------------------------------------------------------------------------------------------
# Axis domain and thresholds


def axis_domain(values: np.ndarray, params: PrimitiveParams) -> float:
    """The original's plot domain of one axis (spec §2.4): |TL| + |BL| from the k-th largest
    and k-th smallest samples with a relative margin."""
    v = np.asarray(values, dtype=np.float64).ravel()
    k = params.domain_rank
    if v.size < k:
        raise ValueError(f"axis domain needs at least {k} samples, got {v.size}")
    part = np.partition(v, (k - 1, v.size - k))  # the k-th smallest and k-th largest samples
    lo, hi = float(part[k - 1]), float(part[v.size - k])
    top = hi + params.domain_margin * hi
    bottom = lo - params.domain_margin * lo
    return abs(top) + abs(bottom)


def axis_domains(wrench: np.ndarray, params: PrimitiveParams) -> np.ndarray:
    """:func:`axis_domain` of each column of an (n, 6) wrench."""
    return np.array([axis_domain(wrench[:, j], params) for j in range(wrench.shape[1])])


def axis_thresholds(axis_index: int, domain: float, params: PrimitiveParams) -> GradientThresholds:
    """Gradient bounds for one axis (spec §3.4): calibrated file values when present, else the
    profile's, divided on moment axes whose domain is small."""
    if params.calibrated_thresholds is not None:
        calib = dict(params.calibrated_thresholds)
        file = calib.get(AXES[axis_index])
        if file is not None:
            if domain < params.calibrated_small_domain:
                return GradientThresholds.spectrum(file.pimp / params.calibrated_divisor,
                                                   file.spos)
            return file
    th = params.thresholds
    if (axis_index >= 3 and params.moment_scale_below_domain is not None
            and domain < params.moment_scale_below_domain):
        th = th.scaled(params.moment_scale_divisor)
    return th


def classify_gradients(g: np.ndarray, th: GradientThresholds, params: PrimitiveParams,
                       axis_index: int = 0) -> np.ndarray:
    """Gradient label codes of slopes ``g`` (spec §3.4, evaluated in the original's order).

    Under the original's rules a slope exactly equal to nimp, or NaN, has no label:
    :class:`PrimitiveError`. With ``params.nimp_inclusive`` slopes <= nimp are nimp.
    """
    g = np.asarray(g, dtype=np.float64)
    if not (th.nimp < th.bneg < th.mneg < th.sneg < 0 < th.spos < th.mpos < th.bpos < th.pimp):
        return _classify_in_order(g, th, params, axis_index)
    # negative side: intervals closed on the right, nimp < g <= bneg ... sneg < g < 0 (cons);
    # non-negative side: closed on the left, 0 <= g < spos (cons) ... g >= pimp
    neg = np.searchsorted(np.array([th.nimp, th.bneg, th.mneg, th.sneg]), g, side="left")
    pos = np.searchsorted(np.array([th.spos, th.mpos, th.bpos, th.pimp]), g, side="right")
    labels = np.where(g < 0, np.array([NIMP, BNEG, MNEG, SNEG, CONS])[neg],
                      np.array([CONS, SPOS, MPOS, BPOS, PIMP])[pos])
    at_nimp = g == th.nimp
    if at_nimp.any():
        labels = labels.copy()
        labels[at_nimp] = NIMP if params.nimp_inclusive else 0
    labels = np.where(np.isnan(g), 0, labels)
    return _checked(labels, g, th, axis_index)


def _checked(labels: np.ndarray, g: np.ndarray, th: GradientThresholds,
             axis_index: int) -> np.ndarray:
    if (labels == 0).any():
        bad = float(g[np.flatnonzero(labels == 0)[0]])
        raise PrimitiveError(
            f"axis {AXES[axis_index]}: gradient {bad!r} has no label in the original "
            f"(equal to nimp {th.nimp!r} or NaN; spec E-9)")
    return labels.astype(np.float64)


def _classify_in_order(g: np.ndarray, th: GradientThresholds, params: PrimitiveParams,
                       axis_index: int) -> np.ndarray:
    """The original's tests in its order (any thresholds, e.g. an odd calibration file)."""
    conds = [
        g >= th.pimp,
        (g >= th.bpos) & (g < th.pimp),
        (g >= th.mpos) & (g < th.bpos),
        (g >= th.spos) & (g < th.mpos),
        (g >= 0) & (g < th.spos),
        (g <= th.nimp) if params.nimp_inclusive else (g < th.nimp),
        (g > th.nimp) & (g <= th.bneg),
        (g > th.bneg) & (g <= th.mneg),
        (g > th.mneg) & (g <= th.sneg),
        (g > th.sneg) & (g < 0),
    ]
    labels = np.select(conds, [PIMP, BPOS, MPOS, SPOS, CONS, NIMP, BNEG, MNEG, SNEG, CONS],
                       default=0)
    return _checked(labels, g, th, axis_index)


# --------------------------------------------------------------------------------------------
# The oracle's numerics (spec §3.2 note 7)

_SPLIT = 134217729.0  # 2**27 + 1, Veltkamp splitting constant


def _fma(a: float, b: float, c: float) -> float:
    """a·b + c with a single rounding (Dekker's exact product, then an exact-rounded sum)."""
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return math.fsum((p, e, c))


def vandermonde(t: np.ndarray) -> np.ndarray:
    """[t 1] as a Fortran-ordered (n, 2) array (rows can be sliced for :func:`polyfit_octave`)."""
    v = np.empty((t.shape[0], 2), dtype=np.float64, order="F")
    v[:, 0] = t
    v[:, 1] = 1.0
    return v


_dgeqp3 = lapack.dgeqp3
_dorgqr = lapack.dorgqr


def polyfit_octave(t: np.ndarray, y: np.ndarray, v: np.ndarray | None = None
                   ) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line as GNU Octave's ``polyfit(t, y, 1)``:
    column-pivoted Householder QR of [t 1], b = Qᵀy, fused back substitution.
    ``v`` may pass the rows of :func:`vandermonde` for ``t`` (saves building it)."""
    if t.shape[0] == 1:
        # One sample (a final window after the first-window special case in a trial of 6-10
        # samples): the minimum-norm solution, as Octave's "\" gives for an underdetermined
        # system. Not covered by the oracle's data.
        tt, yy = float(t[0]), float(y[0])
        d = tt * tt + 1.0
        return tt * yy / d, yy / d
    qr, jpvt, tau, _, _ = _dgeqp3(vandermonde(t) if v is None else v)
    q, _, _ = _dorgqr(qr, tau)
    b = q.T @ y
    x2 = float(b[1]) / float(qr[1, 1])
    x1 = _fma(-float(qr[0, 1]), x2, float(b[0])) / float(qr[0, 0])
    if jpvt[0] == 1:
        return x1, x2
    return x2, x1


def _seq_sum(x: np.ndarray) -> float:
    """Left-to-right sum (Octave's ``sum``), not NumPy's pairwise one."""
    return float(np.add.accumulate(x)[-1])


@dataclass(frozen=True)
class WindowFit:
    """One regression window as the original evaluates it (spec §3.2): the line, SSresid and
    SStotal before the floors, and the R² it decides with (floors applied, NaN/Inf → 1)."""

    slope: float
    intercept: float
    ss_resid: float
    ss_total: float
    rsq: float


def window_fit_octave(t: np.ndarray, y: np.ndarray, params: PrimitiveParams,
                      v: np.ndarray | None = None) -> WindowFit:
    """Fit one window with the Octave oracle's numerics (``polyfit``, ``polyval``, ``var``)."""
    slope, icpt = polyfit_octave(t, y, v)
    f = t * slope + icpt
    ss_resid = _seq_sum((y - f) ** 2)
    n = y.shape[0]
    mean = _seq_sum(y) / n
    var = _seq_sum((y - mean) ** 2) / (n - 1)
    ss_total = (n - 1) * var
    ssr = 0.0 if ss_resid < params.ss_resid_floor else ss_resid
    sst = 0.0 if ss_total < params.ss_total_floor else ss_total
    with np.errstate(divide="ignore", invalid="ignore"):
        rsq = 1.0 - np.float64(ssr) / np.float64(sst)
    return WindowFit(slope, icpt, ss_resid, ss_total,
                     1.0 if not math.isfinite(rsq) else float(rsq))


def rsq_octave(t: np.ndarray, y: np.ndarray, params: PrimitiveParams,
               v: np.ndarray | None = None) -> float:
    """R² of one window exactly as the original computes it in Octave (floors, NaN → 1)."""
    return window_fit_octave(t, y, params, v).rsq


# --------------------------------------------------------------------------------------------
# Vectorised window decisions


def _decide(ss_total, ss_resid, params: PrimitiveParams):
    """0 = grow, 1 = cut, 2 = too close to a threshold to tell: recompute exactly.

    The original grows iff SStotal < floor, or SSresid < floor, or SSresid/SStotal < 1 - thr;
    a floor only matters when the ratio is near its threshold, so tiny ratios (whose relative
    error can be large) decide "grow" whatever their floors."""
    lo, hi = 1.0 - _AMBIGUITY, 1.0 + _AMBIGUITY
    ft, fr = params.ss_total_floor, params.ss_resid_floor
    ratio_max = 1.0 - params.fit_threshold  # grow iff SSr/SSt < this
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = ss_resid / ss_total
    dec = np.full(np.shape(ss_total), 2, dtype=np.int8)
    big = ss_total >= ft * hi
    grow = (ss_total < ft * lo) | (big & ((ratio < ratio_max * lo) | (ss_resid < fr * lo)))
    cut = big & (ss_resid >= fr * hi) & (ratio > ratio_max * hi)
    dec[grow] = 0
    dec[cut] = 1
    return dec


@dataclass
class _Windows:
    """Decisions and closed-form fits of windows [5a, 5(a+k)] for k = 1..K, all axes."""

    decision: np.ndarray  # (naxes, nb, K) int8
    slope: np.ndarray  # (naxes, nb, K)
    icpt: np.ndarray | None  # None: only the decisions were kept


def _block_stats(t: np.ndarray, y: np.ndarray, w: int, nb: int):
    tb = t[1:w * nb + 1].reshape(nb, w)
    yb = y[:, 1:w * nb + 1].reshape(y.shape[0], nb, w)
    mt = tb.mean(axis=1)
    my = yb.mean(axis=2)
    dt = tb - mt[:, None]
    dy = yb - my[:, :, None]
    return (float(w), mt, my, (dt * dt).sum(axis=1), (dt[None] * dy).sum(axis=2),
            (dy * dy).sum(axis=2))


def _window_table(t: np.ndarray, y: np.ndarray, params: PrimitiveParams,
                  with_fits: bool = True) -> _Windows:
    """Windows [w·a, w·(a+k)] for every start block a and k = 1..K blocks, all axes: block
    statistics merged step by step (Chan et al.'s pairwise update, stable), then decided.
    ``with_fits`` also keeps their closed-form lines (``numerics="fast"`` uses them)."""
    w = params.window_length
    n = t.shape[0]
    naxes = y.shape[0]
    nb = (n - 1) // w
    kmax = max(1, min(_MAX_BLOCKS, nb))
    shape = (naxes, nb, kmax)
    if nb == 0:
        return _Windows(np.full(shape, 2, dtype=np.int8), np.full(shape, np.nan),
                        np.full(shape, np.nan))
    _, bmt, bmy, bmtt, bmty, bmyy = _block_stats(t, y, w, nb)
    nB = float(w)
    # running statistics per start, columns = number of blocks merged
    mtt = np.full((nb, kmax), np.nan)
    mty = np.full(shape, np.nan)
    myy = np.full(shape, np.nan)
    if with_fits:
        mt = np.full((nb, kmax), np.nan)
        my = np.full(shape, np.nan)
    starts = np.arange(nb) * w
    cmt = t[starts]
    cmy = y[:, starts]
    cmtt = np.zeros(nb)
    cmty = np.zeros((naxes, nb))
    cmyy = np.zeros((naxes, nb))
    na = 1.0
    for k in range(1, kmax + 1):
        m = nb - k + 1  # starts a = 0..m-1 have block a+k-1
        ntot = na + nB
        f = na * nB / ntot
        g = nB / ntot
        d_t = bmt[k - 1:k - 1 + m] - cmt[:m]
        d_y = bmy[:, k - 1:k - 1 + m] - cmy[:, :m]
        cmt = cmt[:m] + d_t * g
        cmy = cmy[:, :m] + d_y * g
        cmtt = cmtt[:m] + bmtt[k - 1:k - 1 + m] + d_t * d_t * f
        d_tf = d_t * f
        cmty = cmty[:, :m] + bmty[:, k - 1:k - 1 + m] + d_y * d_tf
        cmyy = cmyy[:, :m] + bmyy[:, k - 1:k - 1 + m] + d_y * d_y * f
        na = ntot
        mtt[:m, k - 1] = cmtt
        mty[:, :m, k - 1] = cmty
        myy[:, :m, k - 1] = cmyy
        if with_fits:
            mt[:m, k - 1] = cmt
            my[:, :m, k - 1] = cmy
    with np.errstate(invalid="ignore"):
        b1 = mty / mtt
        ss_resid = np.maximum(myy - b1 * mty, 0.0)
        decision = _decide(myy, ss_resid, params)
        icpt = my - b1 * mt if with_fits else None
    return _Windows(decision, b1, icpt)


# --------------------------------------------------------------------------------------------
# Segmentation of one axis


def _scan_axis(t, y, axis, table: _Windows, params: PrimitiveParams, vdm: np.ndarray):
    """Run the original's window loop (spec §3.2) over one axis.

    Returns the segments as (first sample, last sample of the fitted window, last sample of
    the segment, closed-form slope, closed-form intercept); the last segment's fitted window
    is the final window and its values are the raw samples."""
    w = params.window_length
    n = t.shape[0]
    last = n - 1
    dec_tab = table.decision[axis]
    kmax = dec_tab.shape[1] if dec_tab.shape[0] else 0
    slope_tab = table.slope[axis]
    icpt_tab = None if table.icpt is None else table.icpt[axis]
    ext: dict[int, tuple] = {}  # start block -> (first k, decisions, slopes, intercepts)

    def extended(a: int, k: int) -> tuple[int, float, float]:
        """Decision and closed-form fit of a window longer than the vectorised table: the
        windows of start block ``a`` are evaluated a chunk at a time from sums of the samples
        relative to the window's first sample (bounded cancellation, see _decide)."""
        chunk = ext.get(a)
        if chunk is None or k >= chunk[0] + len(chunk[1]):
            k0 = kmax + 1 if chunk is None else chunk[0] + len(chunk[1])
            k1 = max(k0 + 2 * kmax, 2 * k)
            s0 = a * w
            e_max = min(w * (a + k1), last)
            tt = t[s0:e_max + 1] - t[s0]
            yy = y[s0:e_max + 1] - y[s0]
            ks = np.arange(k0, (e_max - s0) // w + 1)
            if ks.size == 0:
                ks = np.array([k])
            idx = w * ks
            cnt = idx + 1.0
            st = np.cumsum(tt)[idx]
            sy = np.cumsum(yy)[idx]
            stt = np.cumsum(tt * tt)[idx] - st * st / cnt
            sty = np.cumsum(tt * yy)[idx] - st * sy / cnt
            syy = np.cumsum(yy * yy)[idx] - sy * sy / cnt
            b1 = sty / stt
            ss_resid = np.maximum(syy - b1 * sty, 0.0)
            dec = _decide(np.maximum(syy, 0.0), ss_resid, params)
            b0 = (sy / cnt + float(y[s0])) - b1 * (st / cnt + float(t[s0]))
            chunk = (int(ks[0]), dec.tolist(), b1.tolist(), b0.tolist(),
                     ks[dec != 0].tolist())
            ext[a] = chunk
        i = k - chunk[0]
        return chunk[1][i], chunk[2][i], chunk[3][i]

    def next_stop(a: int, k: int) -> int:
        """Smallest k' >= k (k > kmax) whose window is not a plain "grow" (or the k of the
        final window): the windows in between all grow, so the loop can skip them."""
        k_final = nb - a + 1
        while k < k_final:
            extended(a, k)
            chunk = ext[a]
            stops = chunk[4]
            pos = bisect.bisect_left(stops, k)
            if pos < len(stops):
                return min(stops[pos], k_final)
            k = chunk[0] + len(chunk[1])
        return k_final

    nb = last // w  # windows ending at block nb + 1 or later are final
    segs = []
    a, k = 0, 1  # current window: samples [w*a, w*(a+k)]
    while True:
        if k > kmax and a + k <= nb:
            k = next_stop(a, k)
        end = w * (a + k)
        if end > last:  # final window: never cut; the last segment uses the raw data
            segs.append((w * a, last, last, math.nan, math.nan))
            break
        if k <= kmax:
            d = int(dec_tab[a, k - 1])
        else:
            d = extended(a, k)[0]
        if d == 2:
            s0 = w * a
            rsq = rsq_octave(t[s0:end + 1], y[s0:end + 1], params, vdm[s0:end + 1])
            d = 0 if rsq > params.fit_threshold else 1
        if d == 0:
            k += 1
            continue
        # cut: the segment takes the failing window's fit and slope (E-3)
        if k <= kmax:
            b1 = float(slope_tab[a, k - 1])
            b0 = math.nan if icpt_tab is None else float(icpt_tab[a, k - 1])
        else:
            _, b1, b0 = extended(a, k)
        special = k == 1 and a == 0  # the first window 1..6 failed: keep all of it
        segs.append((w * a, end, end if special else end - w, b1, b0))
        if special:
            a, k = 1, 1
        else:
            a, k = a + k - 1, 2
    return segs


def _fma_many(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Element-wise a·b + c with one rounding: Dekker's exact product and an error-free sum;
    the rare results next to a rounding midpoint are redone with :func:`_fma`."""
    p = a * b
    ta = _SPLIT * a
    ah = ta - (ta - a)
    al = a - ah
    tb = _SPLIT * b
    bh = tb - (tb - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    s = c + p
    z = s - c
    t = (c - (s - z)) + (p - z)  # c + p = s + t exactly
    u = t + e  # rounding error of u is at most half an ulp of u
    r = s + u
    z = r - s
    err = (s - (r - z)) + (u - z)  # s + u = r + err exactly
    half = np.spacing(np.abs(r)) / 2
    slack = 2 * np.spacing(np.abs(u))
    risky = ((np.abs(np.abs(err) - half) <= slack)
             | (np.abs(np.abs(err) - half / 2) <= slack)) & (u != 0)
    for i in np.flatnonzero(risky):
        r[i] = _fma(float(a[i]), float(b[i]), float(c[i]))
    return r


try:  # NumPy's QR gufuncs without the Python wrapper (same LAPACK calls, same bits)
    from numpy.linalg import _umath_linalg as _np_linalg_ufuncs

    _QR_RAW = _np_linalg_ufuncs.qr_r_raw
    _QR_Q = _np_linalg_ufuncs.qr_reduced
except (ImportError, AttributeError):  # pragma: no cover - other NumPy versions
    _QR_RAW = _QR_Q = None


def _stacked_qr(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduced QR of a (B, m, 2) stack; the returned R holds R in its upper triangle (``v`` is
    overwritten when the gufuncs are used directly)."""
    if _QR_RAW is not None:
        try:
            tau = _QR_RAW(v, signature="d->d")
            return _QR_Q(v, tau, signature="dd->d"), v
        except (TypeError, ValueError):  # pragma: no cover - changed private API
            pass
    return np.linalg.qr(v)


def _polyfit_windows(t: np.ndarray, y2: np.ndarray, axes: np.ndarray, starts: np.ndarray,
                     ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`polyfit_octave` of many windows ``[starts, ends]`` of rows ``axes`` of ``y2``,
    batched per window length: NumPy's stacked Householder QR and matrix products give the same
    bits as the per-window LAPACK calls (checked on the shared data), the column pivoting of
    ``dgeqp3`` is reproduced by ordering the columns by their norms (near-ties per window)."""
    count = starts.shape[0]
    lengths = ends - starts + 1
    qty = np.zeros((count, 2))  # Qᵀy
    r_all = np.ones((count, 2, 2))
    swap = np.zeros(count, dtype=bool)
    scalar: list[int] = []  # windows fitted one by one (one sample; pivot near-ties)
    order = np.argsort(lengths, kind="stable")
    bounds = np.flatnonzero(np.diff(lengths[order])) + 1
    for sel in np.split(order, bounds):
        m = int(lengths[sel[0]])
        if m < 2:
            scalar.extend(sel.tolist())
            continue
        idx = starts[sel][:, None] + np.arange(m)
        tw = t[idx]
        norm_t = np.sqrt(np.einsum("ij,ij->i", tw, tw))
        root_m = math.sqrt(m)
        sw = norm_t < root_m  # dgeqp3 puts the column with the larger norm first
        v = np.empty((sel.shape[0], m, 2))
        v[:, :, 0] = tw
        v[:, :, 1] = 1.0
        if sw.any():
            v[sw] = v[sw][:, :, ::-1]
            swap[sel[sw]] = True
        q, r = _stacked_qr(v)
        yw = y2[axes[sel][:, None], idx]
        qty[sel] = np.matmul(np.ascontiguousarray(np.swapaxes(q, 1, 2)), yw[:, :, None])[:, :, 0]
        r_all[sel] = r[:, :2, :]
        near = np.abs(norm_t - root_m) <= 1e-12 * root_m
        if near.any():
            scalar.extend(sel[near].tolist())
    x2 = qty[:, 1] / r_all[:, 1, 1]
    x1 = _fma_many(-r_all[:, 0, 1], x2, qty[:, 0]) / r_all[:, 0, 0]
    slopes = np.where(swap, x2, x1)
    icpts = np.where(swap, x1, x2)
    for i in scalar:
        s0, e0 = int(starts[i]), int(ends[i])
        slopes[i], icpts[i] = polyfit_octave(t[s0:e0 + 1], y2[axes[i], s0:e0 + 1])
    return slopes, icpts


def _closed_form_fit(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    tm, ym = t.mean(), y.mean()
    b1 = float(((t - tm) * (y - ym)).sum() / ((t - tm) ** 2).sum())
    return b1, float(ym - b1 * tm)


def _segment_rows(t: np.ndarray, y: np.ndarray, segs: np.ndarray, slopes: np.ndarray,
                  icpts: np.ndarray, params: PrimitiveParams) -> np.ndarray:
    """statData columns 1-6 of one axis from its segments and fits (spec §3.3)."""
    s0 = segs[:, 0].astype(np.intp)
    fin = segs[:, 2].astype(np.intp)
    t0, t1 = t[s0], t[fin]
    f0 = t0 * slopes + icpts  # polyval: two roundings
    f1 = t1 * slopes + icpts
    mx = np.maximum(f0, f1)  # the fit is monotone in t: extremes at the ends
    mn = np.minimum(f0, f1)
    seg_last = y[int(s0[-1]):]
    mx[-1], mn[-1] = seg_last.max(), seg_last.min()  # last segment: raw samples (E-4)
    same = ((mx >= 0) & (mn >= 0)) | ((mx <= 0) & (mn <= 0))
    avg = np.where(same, (mx + mn) / 2, mx - (np.abs(mx) + np.abs(mn)) / 2)
    finish = np.where(t0 == t1, t1 + t1 / params.zero_length_finish_divisor, t1)
    return np.column_stack([avg, mx, mn, t0, finish, slopes])


def segment_raw(time_s: np.ndarray, values: np.ndarray, profile: Profile,
                numerics: str = "octave") -> list[np.ndarray]:
    """Unlabelled raw segments (m × 6: avg, max, min, start, finish, slope) of each column of
    ``values`` ((n,) or (n, naxes)), all axes decided and fitted together."""
    params = profile.primitives
    t = np.ascontiguousarray(time_s, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    y2 = np.ascontiguousarray((y[:, None] if y.ndim == 1 else y).T)
    if t.ndim != 1 or y2.shape[1] != t.shape[0]:
        raise ValueError("time_s must be (n,) and values (n,) or (n, naxes)")
    if t.shape[0] < 2:
        raise ValueError(f"segmentation needs at least 2 samples, got {t.shape[0]}")
    if numerics not in ("octave", "fast"):
        raise ValueError(f"numerics must be 'octave' or 'fast', not {numerics!r}")
    if not (np.isfinite(t).all() and np.isfinite(y2).all()):
        raise ValueError("time_s and values must be finite")
    if not (np.diff(t) > 0).all():
        raise ValueError("time_s must be strictly increasing")
    table = _window_table(t, y2, params, with_fits=numerics == "fast")
    vdm = vandermonde(t)
    per_axis = [np.array(_scan_axis(t, y2[j], j, table, params, vdm), dtype=np.float64)
                for j in range(y2.shape[0])]
    counts = [p.shape[0] for p in per_axis]
    segs = np.concatenate(per_axis)
    axes = np.repeat(np.arange(y2.shape[0]), counts)
    starts = segs[:, 0].astype(np.intp)
    ends = segs[:, 1].astype(np.intp)
    if numerics == "octave":
        slopes, icpts = _polyfit_windows(t, y2, axes, starts, ends)
    else:
        slopes, icpts = segs[:, 3].copy(), segs[:, 4].copy()
        for i in np.flatnonzero(np.isnan(slopes)).tolist():  # final windows
            s0, e0 = int(starts[i]), int(ends[i])
            if e0 == s0:
                slopes[i], icpts[i] = polyfit_octave(t[s0:e0 + 1], y2[axes[i], s0:e0 + 1])
            else:
                slopes[i], icpts[i] = _closed_form_fit(t[s0:e0 + 1], y2[axes[i], s0:e0 + 1])
    out = []
    pos = 0
    for j, c in enumerate(counts):
        sl = slice(pos, pos + c)
        out.append(_segment_rows(t, y2[j], segs[sl], slopes[sl], icpts[sl], params))
        pos += c
    return out


# --------------------------------------------------------------------------------------------
# Clean-up (spec §3.5)


def _delete_empty(rows: list[list[float]]) -> list[list[float]]:
    if len(rows) <= 1:
        return rows
    # a row is kept unless all its values are 0 (any(): a float is truthy iff != 0, NaN too);
    # the label, never 0 in a real row, short-circuits the test
    return [r for r in rows if r[_LABEL] or any(r)]


def _merge_primitives(rows: list[list[float]], i: int, k: int, params: PrimitiveParams) -> None:
    """The original's ``MergePrimitives(i, k)`` (0-based i)."""
    zero = [0.0] * 7
    if k <= 1:
        a, b = rows[i], rows[i + 1]
        a[_LABEL] = rows[i + k][_LABEL]
        a[_AVG] = (a[_AVG] + b[_AVG]) / 2
        a[_MAX] = max(a[_MAX], b[_MAX])
        a[_MIN] = min(a[_MIN], b[_MIN])
        a[_FINISH] = b[_FINISH]
        a[_GRAD] = (a[_GRAD] + b[_GRAD]) / 2
        rows[i + 1] = list(zero)
        return
    run = rows[i:i + k + 1]
    denom = float(k + 1) if params.merge_divides_by_run_length else float(k)
    avg_sum = 0.0
    grad_sum = 0.0
    for r in run:
        avg_sum += r[_AVG]
        grad_sum += r[_GRAD]
    first = rows[i]
    first[_AVG] = avg_sum / denom
    first[_GRAD] = grad_sum / denom
    first[_MAX] = max(r[_MAX] for r in run)
    first[_MIN] = min(r[_MIN] for r in run)
    first[_FINISH] = run[-1][_FINISH]
    for j in range(i + 1, i + k + 1):
        rows[j] = list(zero)


def merge_repeated(raw: np.ndarray, params: PrimitiveParams) -> np.ndarray:
    """Clean-up pass P1: runs of equal labels merged. The original repeats the sweep until it
    finds none; a merged run keeps its label and runs are maximal, so one sweep suffices."""
    rows = _delete_empty(np.asarray(raw, dtype=np.float64).tolist())
    r = len(rows)
    i = 0
    merged = False
    while i <= r - 2:
        lbl = rows[i][_LABEL]
        j = i + 1
        while j <= r - 1 and rows[j][_LABEL] == lbl:
            j += 1
        k = j - i - 1
        if k == 0:
            i += 1
        else:
            _merge_primitives(rows, i, k, params)
            merged = True
            i = i + 1 + k
    if merged:
        rows = _delete_empty(rows)
    return np.array(rows, dtype=np.float64).reshape(-1, 7)


def merge_by_duration(merged: np.ndarray, params: PrimitiveParams) -> np.ndarray:
    """Clean-up pass P2: a much shorter neighbour of similar amplitude is absorbed (one
    sweep; only the first primitive of a pair is tested for impulses, E-12)."""
    rows = np.asarray(merged, dtype=np.float64).tolist()
    r = len(rows)
    amp_hi = params.cleanup_amplitude_ratio
    amp_lo = 1.0 / params.cleanup_amplitude_ratio
    len_hi = params.cleanup_length_ratio
    len_lo = 1.0 / params.cleanup_length_ratio
    for i in range(r - 1):
        x, nxt = rows[i], rows[i + 1]
        if x[_LABEL] in (PIMP, NIMP):
            continue
        amp1 = abs(x[_MAX] - x[_MIN])
        amp2 = abs(nxt[_MAX] - nxt[_MIN])
        a = ieee_div(amp2, amp1)
        if a == 0.0 or a == math.inf:
            continue
        if a > amp_hi or a < amp_lo:
            continue
        d = ieee_div(x[_FINISH] - x[_START], nxt[_FINISH] - nxt[_START])
        if d == 0.0 or d == math.inf:
            continue
        if d > len_hi:
            _merge_primitives(rows, i, 0, params)
        elif d < len_lo:
            _merge_primitives(rows, i, 1, params)
    rows = _delete_empty(rows)
    return np.array(rows, dtype=np.float64).reshape(-1, 7)


# --------------------------------------------------------------------------------------------
# Public entry points


def label_segments(raw6: np.ndarray, axis_index: int, domain: float,
                   params: PrimitiveParams) -> tuple[np.ndarray, GradientThresholds]:
    """Append the gradient label column to unlabelled raw segments."""
    th = axis_thresholds(axis_index, domain, params)
    labels = classify_gradients(raw6[:, 5], th, params, axis_index)
    return np.column_stack([raw6, labels]), th


def primitives_from_raw(raw6: np.ndarray, axis_index: int, domain: float,
                        profile: Profile) -> PrimitiveResult:
    """Label and clean up raw segments of one axis."""
    params = profile.primitives
    raw, th = label_segments(raw6, axis_index, domain, params)
    merged = merge_repeated(raw, params)
    clean = merge_by_duration(merged, params)
    return PrimitiveResult(axis_index, float(domain), th, raw, merged, clean)


def segment_axis(time_s: np.ndarray, values: np.ndarray, axis_index: int, domain: float,
                 profile: Profile, numerics: str = "octave") -> PrimitiveResult:
    """Primitives of one axis: segmentation, statistics, labels, clean-up (spec §3).

    ``time_s`` (n,) in s, ``values`` (n,) in N or Nm, ``axis_index`` 0..5 (Fx..Mz; 3..5 are
    moments for the threshold scaling), ``domain`` from :func:`axis_domain`.
    """
    raw6 = segment_raw(time_s, values, profile, numerics)[0]
    return primitives_from_raw(raw6, axis_index, domain, profile)


def segment_axes(time_s: np.ndarray, wrench: np.ndarray, profile: Profile,
                 numerics: str = "octave",
                 domains: np.ndarray | None = None) -> list[PrimitiveResult]:
    """Primitives of all columns of an (n, 6) wrench (Fx..Mz), decided together (faster than
    six :func:`segment_axis` calls). ``domains`` default to :func:`axis_domains`."""
    params = profile.primitives
    if domains is None:
        domains = axis_domains(wrench, params)
    raws = segment_raw(time_s, wrench, profile, numerics)
    return [primitives_from_raw(r, j, float(domains[j]), profile) for j, r in enumerate(raws)]
