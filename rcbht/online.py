"""Online pRCBHT: the verifier fed one wrench sample at a time, inside the control loop.

>>> ov = OnlineVerifier(load_bundled(), period_s=0.005)            # doctest: +SKIP
>>> for t, w, s in stream: v = ov.update(t, w, state=s)            # doctest: +SKIP
>>> ov.finalize()         # == PRCBHT.predict(trial) on the complete log   # doctest: +SKIP

How the batch layers run incrementally (and why the end result is the batch result):

* **Primitives** (spec §3.2): the regression window loop runs as samples arrive. Each axis keeps
  the running sums of its current window (relative to the window's first sample, accumulated in
  sample order exactly as the batch's long-window path); when a window's last sample arrives it
  is decided (grow or cut) with the batch rule, ambiguous windows with the oracle's numerics.
  A cut segment's statistics never change again; only the open (last) segment does. So the
  segments known at time t are those of the batch run on the log truncated at t.
* **Labels, clean-up, MCs, LLBs** (§3.4-§5): re-derived for one axis on its small table of
  primitives (closed segments + the open one) after a segment closes, with the batch functions;
  the work is split into stages, at most one stage per ``update`` and a new derivation at most
  every ``derive_every`` samples (deterministic: it depends on sample counts only), so no update
  pays for a whole derivation. Live LLBs therefore lag the data by a fraction of a second.
* **pRCBHT** (§7): per state and axis the LLB list (``DivideLLB2States``); each new sample of
  the filter grid costs one filter step per axis. When an axis's LLBs change, that axis's
  beliefs are re-derived only in the states whose lists changed, and only from the first
  sample whose observation changed (the beliefs of sample k depend on the observations up to
  k only), in chunks of at most ``recompute_chunk`` samples, one chunk per ``update`` (new
  samples included, then the key product once), so no update pays for a whole state. Until
  the chunks are through, the running verdict stays as it was; afterwards every stored belief
  is the function of the current LLBs.
* :meth:`OnlineVerifier.finalize` derives the last open segment with the full log (as the batch
  does), updates what changed, and judges with the SVL: equal to ``PRCBHT.predict``.

Running verdict: a state is judged as soon as it is complete (the next state has begun, or the
Mating cap has passed): ``failing`` names the first completed state below its threshold,
otherwise ``success_so_far``. A later re-derivation can retract it. After ``finalize`` the
verdict is the batch one (``success`` / ``failure``, unreached states fail).

Bad samples are rejected with :class:`SampleError` before anything changes: non-finite time or
wrench, a time that does not increase, a wrench of the wrong shape. A gap of more than
``max_gap_periods`` periods raises :class:`SampleGapError` (``on_gap="error"``, the default), or
with ``on_gap="flag"`` is accepted and recorded in :attr:`OnlineVerifier.gaps`; the filter grid
samples inside the gap are then invalid (they count in no statistic).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from rcbht import behaviours as beh
from rcbht import compositions as mcl
from rcbht import llb_filter
from rcbht import primitives as prim
from rcbht.hlb_belief import KEY_TABLES, Curve, hlb_curves, key_product
from rcbht.prcbht import PRCBHT, BeliefTrace, _verdict_json, sticky_durations
from rcbht.profiles import AXES, get_profile
from rcbht.state_llbs import (
    PROB_LLBS,
    STATES,
    STEP_TOLERANCE_S,
    StateObservations,
    cumulative_durations,
    current_llb,
    state_lists,
    state_windows,
)
from rcbht.svl import verdict as svl_verdict
from rcbht.svl import window_statistic
from rcbht.trial import state_vector

AUTOMATON_STATES = ("Approach", *STATES)
"""Automaton states in order; the filter runs on the last three."""
_STATE_ALIASES = {"approach": "Approach", "rotation": "Rotation", "snap": "Snap",
                  "insertion": "Snap", "mating": "Mating"}
_AX6 = np.arange(6)
_ALL_VALID = np.ones(6, dtype=bool)
_ALL_VALID.setflags(write=False)
_OBS_TOLERANCE_S = 1e-12
"""Observation changes smaller than this [s] are summation-order noise, not new LLBs."""
_FX, _AL, _CT = PROB_LLBS.index("FX"), PROB_LLBS.index("AL"), PROB_LLBS.index("CT")
_NEVER = 1 << 62
"""``_StateTrace.dirty`` of an axis whose stored beliefs are a consistent chain."""
_SCAN_FACTOR = 4
"""Samples whose observations one chunk compares, per sample of belief it may recompute."""


class SampleError(ValueError):
    """A sample the online verifier refuses (nothing was changed)."""


class SampleGapError(SampleError):
    """Consecutive samples further apart than ``max_gap_periods`` periods."""


@dataclass(frozen=True)
class OnlineVerdict:
    """The running verdict after a sample.

    ``status``: ``success_so_far`` | ``failing`` while streaming; ``success`` | ``failure``
    after :meth:`OnlineVerifier.finalize`. ``state``: the failing state when failing, else
    the automaton state at ``t_s``. ``level``: SVL level of the completed states (1/3 per
    consecutive passing state from Rotation).
    """

    t_s: float
    status: str
    state: str
    level: float

    @property
    def failing(self) -> bool:
        return self.status in ("failing", "failure")


# ---------------------------------------------------------------------------------------------
# Incremental segmentation of the six axes


class _Segmenter:
    """The window loop of spec §3.2 for all axes, one sample at a time."""

    def __init__(self, profile, naxes: int = 6) -> None:
        self.params = profile.primitives
        self.w = self.params.window_length
        self.naxes = naxes
        self.a = np.zeros(naxes, dtype=np.int64)  # current window = [w*a, w*(a+k)]
        self.k = np.ones(naxes, dtype=np.int64)
        self.t0 = np.zeros(naxes)
        self.y0 = np.zeros(naxes)
        self.cnt = np.zeros(naxes)
        self.st = np.zeros(naxes)
        self.sy = np.zeros(naxes)
        self.stt = np.zeros(naxes)
        self.sty = np.zeros(naxes)
        self.syy = np.zeros(naxes)
        self.closed: list[list[list[float]]] = [[] for _ in range(naxes)]
        self._closed_arr = [np.zeros((64, 6)) for _ in range(naxes)]  # the same, as arrays
        self.next_end = self.w  # smallest window end over the axes

    def _restart(self, j: int, t: np.ndarray, y: np.ndarray, last: int) -> None:
        """Sums of axis j's new window from its first sample to ``last`` (sample order)."""
        s0 = self.w * int(self.a[j])
        t0, y0 = float(t[s0]), float(y[s0, j])
        self.t0[j], self.y0[j] = t0, y0
        st = sy = stt = sty = syy = 0.0
        for i in range(s0, last + 1):
            tt = float(t[i]) - t0
            yy = float(y[i, j]) - y0
            st += tt
            sy += yy
            stt += tt * tt
            sty += tt * yy
            syy += yy * yy
        self.cnt[j] = last - s0 + 1
        self.st[j], self.sy[j], self.stt[j], self.sty[j], self.syy[j] = st, sy, stt, sty, syy

    def push(self, i: int, t: np.ndarray, y: np.ndarray) -> list[int]:
        """Sample i (already stored in t, y) enters every window; returns the axes whose
        segment list grew (a segment closed)."""
        if i == 0:
            self.t0[:] = t[0]
            self.y0[:] = y[0]
        tt = t[i] - self.t0
        yy = y[i] - self.y0
        self.cnt += 1.0
        self.st += tt
        self.sy += yy
        self.stt += tt * tt
        self.sty += tt * yy
        self.syy += yy * yy
        if i < self.next_end:
            return []
        closed = []
        ends = self.w * (self.a + self.k)
        for j in np.flatnonzero(ends == i).tolist():
            if self._decide(j, i, t, y):
                closed.append(j)
        self.next_end = int((self.w * (self.a + self.k)).min())
        return closed

    def _decide(self, j: int, i: int, t: np.ndarray, y: np.ndarray) -> bool:
        p = self.params
        cnt = self.cnt[j]
        st, sy = self.st[j], self.sy[j]
        stt = self.stt[j] - st * st / cnt
        sty = self.sty[j] - st * sy / cnt
        syy = self.syy[j] - sy * sy / cnt
        with np.errstate(divide="ignore", invalid="ignore"):
            b1 = sty / stt
            ss_resid = max(float(syy - b1 * sty), 0.0)
        d = _decide_window(max(float(syy), 0.0), ss_resid, p)
        s0 = self.w * int(self.a[j])
        if d == 2:
            rsq = prim.rsq_octave(t[s0:i + 1], y[s0:i + 1, j], p)
            d = 0 if rsq > p.fit_threshold else 1
        if d == 0:
            self.k[j] += 1
            return False
        # cut: the segment takes the failing window's fit and slope (spec §3.2 note 1)
        slope, icpt = prim.polyfit_octave(t[s0:i + 1], np.ascontiguousarray(y[s0:i + 1, j]))
        special = int(self.a[j]) == 0 and int(self.k[j]) == 1
        fin = i if special else i - self.w
        row = _segment_row(t, y[:, j], s0, fin, slope, icpt, None, p)
        m = len(self.closed[j])
        if m == len(self._closed_arr[j]):
            self._closed_arr[j] = np.concatenate([self._closed_arr[j],
                                                  np.zeros_like(self._closed_arr[j])])
        self._closed_arr[j][m] = row
        self.closed[j].append(row)
        if special:
            self.a[j], self.k[j] = 1, 1
        else:
            self.a[j], self.k[j] = int(self.a[j] + self.k[j] - 1), 2
        self._restart(j, t, y, i)
        return True

    def raw_table(self, j: int, t: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
        """Unlabelled raw segments of axis j (m × 6) as the batch gives for the first n
        samples: the closed segments plus the open one (raw values, final-window fit)."""
        s0 = self.w * int(self.a[j])
        last = n - 1
        ys = np.ascontiguousarray(y[s0:n, j])
        slope, icpt = prim.polyfit_octave(np.ascontiguousarray(t[s0:n]), ys)
        row = _segment_row(t, y[:n, j], s0, last, slope, icpt, ys, self.params)
        m = len(self.closed[j])
        out = np.empty((m + 1, 6))
        out[:m] = self._closed_arr[j][:m]
        out[m] = row
        return out


def _decide_window(ss_total: float, ss_resid: float, params) -> int:
    """:func:`rcbht.primitives._decide` for one window (scalar floats): 0 grow, 1 cut,
    2 too close to a threshold (recompute with the oracle's numerics)."""
    lo, hi = 1.0 - prim._AMBIGUITY, 1.0 + prim._AMBIGUITY
    ft, fr = params.ss_total_floor, params.ss_resid_floor
    ratio_max = 1.0 - params.fit_threshold
    if ss_total > 0.0:
        ratio = ss_resid / ss_total
    else:
        ratio = math.nan if ss_resid == 0.0 or math.isnan(ss_resid) else math.inf
    big = ss_total >= ft * hi
    if ss_total < ft * lo or (big and (ratio < ratio_max * lo or ss_resid < fr * lo)):
        return 0
    if big and ss_resid >= fr * hi and ratio > ratio_max * hi:
        return 1
    return 2


def _segment_row(t: np.ndarray, y: np.ndarray, s0: int, fin: int, slope: float, icpt: float,
                 raw: np.ndarray | None, params) -> list[float]:
    """One ``statData`` row (columns 1-6, spec §3.3) with the batch's arithmetic."""
    t0, t1 = np.float64(t[s0]), np.float64(t[fin])
    sl, ic = np.float64(slope), np.float64(icpt)
    if raw is None:
        f0, f1 = t0 * sl + ic, t1 * sl + ic
        mx, mn = max(f0, f1), min(f0, f1)
    else:
        mx, mn = raw.max(), raw.min()
    same = (mx >= 0 and mn >= 0) or (mx <= 0 and mn <= 0)
    avg = (mx + mn) / 2 if same else mx - (abs(mx) + abs(mn)) / 2
    finish = t1 + t1 / params.zero_length_finish_divisor if t0 == t1 else t1
    return [float(avg), float(mx), float(mn), float(t0), float(finish), float(sl)]


# ---------------------------------------------------------------------------------------------
# Per-state filter storage


class _StateTrace:
    """Grid, beliefs and key product of one automaton state, grown sample by sample."""

    def __init__(self, name: str, capacity: int = 512) -> None:
        self.name = name
        self.n = 0
        self.i0: int | None = None  # grid index of the first sample
        self.t = np.zeros(capacity)
        self.gap = np.zeros(capacity, dtype=bool)
        self.bel = np.zeros((capacity, 6, 6))
        self.cur = np.zeros((capacity, 6), dtype=np.int64)  # current LLB per axis
        self.cum = np.zeros((capacity, 6, 6))  # cumulative durations per axis and LLB
        self.valid = np.zeros((capacity, 6), dtype=bool)
        self.p = np.zeros(capacity)
        self.p_valid = np.zeros(capacity, dtype=bool)
        self.sticky = np.zeros((6, 6))  # code filter: x per axis and hypothesis
        self.last_bel: list[list[float]] | None = None  # paper filter: belief after the last
        self.runmax = np.zeros(6)  # CT running maximum per axis
        self.lists: list[np.ndarray] = [np.zeros((0, 3))] * 6
        # pending re-derivation per axis: next sample to look at (-1: none), first sample
        # whose stored belief no longer follows from the stored ones (_NEVER: none)
        self.redo = [-1] * 6
        self.dirty = [_NEVER] * 6
        self.kp_stale = False  # the key product waits for the pending axes
        self.version = 0  # bumped on every change (caches of the verdict)
        self.set_lists(self.lists)

    def grow(self) -> None:
        cap = 2 * len(self.t)
        for name in ("t", "gap", "bel", "cur", "cum", "valid", "p", "p_valid"):
            old = getattr(self, name)
            new = np.zeros((cap, *old.shape[1:]), dtype=old.dtype)
            new[:self.n] = old[:self.n]
            setattr(self, name, new)

    def set_lists(self, lists: Sequence[np.ndarray]) -> None:
        self.lists = [np.asarray(e, float).reshape(-1, 3) for e in lists]
        m = max((len(e) for e in self.lists), default=0)
        pad = np.zeros((6, m, 3))
        pad[:, :, 0] = -1.0
        onehot = np.zeros((6, m, 6))
        for a, e in enumerate(self.lists):
            pad[a, :len(e)] = e
            codes = e[:, 0].astype(int)
            ok = codes >= 0
            onehot[a, np.flatnonzero(ok), codes[ok]] = 1.0
        self.padded, self.onehot = pad, onehot
        self.p_start, self.p_end = pad[:, :, 1].copy(), pad[:, :, 2].copy()
        self.p_usable = (self.p_start != 0) & (self.p_end != 0)
        self.p_code = pad[:, :, 0].astype(np.int64)
        self.py_lists = [[(int(c), float(a), float(b)) for c, a, b in e.tolist()]
                         for e in self.lists]
        self.version += 1

    def curve(self) -> Curve:
        return Curve(self.p[:self.n], self.p_valid[:self.n])

    def busy_axes(self) -> bool:
        return max(self.redo) >= 0

    def busy(self) -> bool:
        return self.kp_stale or max(self.redo) >= 0


def _first_affected_time(old: np.ndarray, new: np.ndarray) -> float:
    """Earliest start among the rows from the first differing row of two state lists on (rows
    before it are identical, so earlier observations cannot change)."""
    m = min(len(old), len(new))
    neq = (old[:m] != new[:m]).any(axis=1)
    r = int(neq.argmax()) if neq.any() else m
    starts = np.concatenate([old[r:, 1], new[r:, 1]])
    return float(starts.min()) if starts.size else math.inf


def _lists_equal(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> list[bool]:
    return [x.shape == y.shape and bool(np.array_equal(x, y)) for x, y in zip(a, b, strict=True)]


# ---------------------------------------------------------------------------------------------
# The online verifier


class OnlineVerifier:
    """The pRCBHT of a fitted :class:`rcbht.prcbht.PRCBHT`, one sample at a time.

    ``model``: a fitted PRCBHT (e.g. :func:`rcbht.prcbht.load_bundled`). ``period_s``: the
    control period (the filter's sample grid, spec §7.3). ``t0_s``: the start time of the first
    automaton state (the state file's first entry; 0 for the lab's logs).
    ``max_gap_periods``: a time step longer than this many periods is a gap; ``on_gap``:
    ``"error"`` or ``"flag"``. ``derive_every``: samples between the starts of two LLB
    re-derivations (each spread over several updates). ``settle_s``: a completed state is
    judged once every axis's LLBs were derived from data this long past its end (LLBs around
    a transition are provisional until the primitives there close; 0 = as soon as they cover
    the end). ``recompute_chunk``: at most this many samples of beliefs are re-derived per
    update after an LLB change. ``name``: the trial name reported by :meth:`finalize`.
    """

    def __init__(self, model: PRCBHT, *, period_s: float = 0.005, t0_s: float = 0.0,
                 max_gap_periods: float = 10.0, on_gap: str = "error", derive_every: int = 24,
                 settle_s: float = 1.0, recompute_chunk: int = 128,
                 name: str = "online") -> None:
        model._check_fitted()
        if on_gap not in ("error", "flag"):
            raise ValueError(f"on_gap must be 'error' or 'flag', got {on_gap!r}")
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be a positive number, got {period_s!r}")
        self.model = model
        self.settings = model.settings_
        self.profile = get_profile(self.settings.taxonomy_profile)
        self.period_s = float(period_s)
        self._grid_p = round(self.period_s, 9)
        self.max_gap_periods = float(max_gap_periods)
        self.on_gap = on_gap
        self.derive_every = max(1, int(derive_every))
        self.recompute_chunk = max(1, int(recompute_chunk))
        if not (settle_s >= 0 and math.isfinite(settle_s)):
            raise ValueError(f"settle_s must be >= 0, got {settle_s!r}")
        self.settle_s = float(settle_s)
        self.name = name
        s = self.settings
        self._keys = KEY_TABLES[s.key_table]
        self._tables = {st: model.tables_[st] for st in STATES}
        self._pred = {st: llb_filter.static_prediction(tb.transition, tb.prior)
                      for st, tb in self._tables.items()}
        self._bel0 = {st: llb_filter.normalize(tb.prior)[0] for st, tb in self._tables.items()}
        self._gauss = {}
        for st, tb in self._tables.items():
            v = np.maximum(np.asarray(tb.variance_s2, float), s.var_floor_s2)
            # gaussian_log_density's terms, (LOG_2PI + log v) summed first as there
            self._gauss[st] = (tb.mean_s, llb_filter.LOG_2PI + np.log(v), v, tb.transition)
        self._gauss_lists = {st: tuple(np.asarray(x).tolist() for x in g)
                             for st, g in self._gauss.items()}
        self._t = np.zeros(4096)
        self._y = np.zeros((4096, 6))
        self.n = 0
        self._seg = _Segmenter(self.profile)
        rank = self.profile.primitives.domain_rank
        self._top = np.full((6, rank), -np.inf)
        self._bottom = np.full((6, rank), np.inf)
        self._top0 = [-math.inf] * 6  # self._top[:, 0] and self._bottom[:, -1] as floats
        self._bottom1 = [math.inf] * 6
        self._busy: set[str] = set()  # states with belief work pending
        self._state_times: list[float] = [float(t0_s)]
        self._llbs: list[np.ndarray] = [np.zeros((0, 17))] * 6
        self._traces = {st: _StateTrace(st) for st in STATES}
        self._signature: tuple | None = None
        self._dirty: set[int] = set()
        self._last_derived = np.full(6, -10**9)
        self._job: Iterator[None] | None = None
        self._last_job_start = -10**9
        self._errors: dict[int, str] = {}
        self.gaps: list[tuple[float, float]] = []
        self._verdict = OnlineVerdict(float("nan"), "success_so_far", "Approach", 0.0)
        self._final: dict | None = None
        self._judged: dict[str, tuple[tuple[int, ...], bool]] = {}
        self._snap_t = np.full(6, -np.inf)  # data end of each axis's installed LLBs
        self._awaiting: float | None = None  # end of a completed state not judged yet

    # -- public state ----------------------------------------------------------------------
    @property
    def state(self) -> str:
        """The automaton state now (from ``state`` arguments / :meth:`enter_state`)."""
        return AUTOMATON_STATES[len(self._state_times) - 1]

    @property
    def state_times_s(self) -> tuple[float, ...]:
        """Start times of the states entered so far (the state file's content)."""
        return tuple(self._state_times)

    @property
    def t_s(self) -> float:
        return float(self._t[self.n - 1]) if self.n else float("nan")

    @property
    def verdict(self) -> OnlineVerdict:
        return self._verdict

    @property
    def llb_beliefs(self) -> dict[str, dict[str, float]] | None:
        """Latest per-axis LLB beliefs of the current filter state ({axis: {LLB: p}}); None
        before Rotation has a sample."""
        tr = self._current_trace()
        if tr is None:
            return None
        b = tr.bel[tr.n - 1]
        return {ax: dict(zip(PROB_LLBS, map(float, b[a]), strict=True))
                for a, ax in enumerate(AXES)}

    @property
    def hlb_belief(self) -> dict[str, float | None]:
        """Latest HLB belief B(k) per state (None for a state without samples)."""
        out: dict[str, float | None] = {}
        carried = self._carried()
        for s in STATES:
            tr = self._traces[s]
            if tr.n == 0:
                out[s] = None
            else:
                out[s] = float(self._hlb_values(s, carried[s], tr.p[tr.n - 1:tr.n])[0])
        return out

    @property
    def llbs(self) -> dict[str, np.ndarray]:
        """Current (live) final LLB matrices per axis (llbehStruc, spec §5.4)."""
        return {ax: self._llbs[a] for a, ax in enumerate(AXES)}

    # -- feeding ---------------------------------------------------------------------------
    def enter_state(self, state: str, t_s: float) -> None:
        """The automaton entered ``state`` at ``t_s`` (use before the first sample at or
        after it; skipped states start at the same time)."""
        name = _STATE_ALIASES.get(str(state).lower())
        if name is None:
            return  # states outside the Pivot Approach's four (e.g. a terminal state)
        idx = AUTOMATON_STATES.index(name)
        cur = len(self._state_times) - 1
        if idx == cur:
            return
        if idx < cur:
            raise SampleError(f"state {name!r} at t={t_s!r}: the automaton cannot go back from "
                              f"{self.state!r}")
        t_s = float(t_s)
        if not math.isfinite(t_s) or t_s < self._state_times[-1]:
            raise SampleError(f"state {name!r} at t={t_s!r}: before the previous transition "
                              f"({self._state_times[-1]!r})")
        while len(self._state_times) <= idx:
            self._state_times.append(t_s)

    def update(self, t: float, wrench: Sequence[float], state: str | None = None
               ) -> OnlineVerdict:
        """Feed one sample: time ``t`` [s], ``wrench`` (Fx, Fy, Fz [N], Mx, My, Mz [Nm]) in the
        sensor frame of the log, ``state`` the automaton state at t when known (a change is a
        transition at t). Returns the running verdict."""
        if self._final is not None:
            raise SampleError("update after finalize()")
        w = np.asarray(wrench, dtype=np.float64).reshape(-1)
        t = float(t)
        if w.shape != (6,):
            raise SampleError(f"sample at t={t!r}: wrench must have 6 components, got "
                              f"{w.shape[0]}")
        if not math.isfinite(t):
            raise SampleError(f"sample {self.n}: time is {t!r}")
        if not np.isfinite(w).all():
            bad = AXES[int(np.flatnonzero(~np.isfinite(w))[0])]
            raise SampleError(f"sample at t={t!r}: {bad} is not finite ({w.tolist()})")
        gap = None
        if self.n:
            prev = float(self._t[self.n - 1])
            if not t > prev:
                raise SampleError(f"sample at t={t!r}: time does not increase (previous "
                                  f"{prev!r})")
            if t - prev > self.max_gap_periods * self.period_s:
                if self.on_gap == "error":
                    raise SampleGapError(
                        f"sample at t={t!r}: gap of {t - prev:.6g} s after {prev!r} "
                        f"(> {self.max_gap_periods:g} periods of {self.period_s:g} s)")
                gap = (prev, t)
        if state is not None:
            self.enter_state(state, t)
        if gap is not None:
            self.gaps.append(gap)
        if self.n == len(self._t):
            self._t = np.concatenate([self._t, np.zeros_like(self._t)])
            self._y = np.concatenate([self._y, np.zeros_like(self._y)])
        i = self.n
        self._t[i] = t
        self._y[i] = w
        self.n += 1
        # running k largest (ascending) and k smallest values per axis, for the axis domain
        # (plain floats: two NumPy comparisons per sample cost more than six float ones)
        wl = w.tolist()
        top0, bot1 = self._top0, self._bottom1
        for a in range(6):
            if wl[a] > top0[a]:
                self._top[a, 0] = wl[a]
                self._top[a].sort()
                top0[a] = float(self._top[a, 0])
            if wl[a] < bot1[a]:
                self._bottom[a, -1] = wl[a]
                self._bottom[a].sort()
                bot1[a] = float(self._bottom[a, -1])
        for j in self._seg.push(i, self._t, self._y):
            self._dirty.add(j)
        self._schedule()
        windows, _ = self._windows()
        self._refresh_windows(windows)
        self._advance_grid(windows, gap)
        self._verdict = self._running_verdict(windows)
        return self._verdict

    # -- LLB re-derivation -----------------------------------------------------------------
    def _schedule(self) -> None:
        if self._pending():
            # pending belief work first, one bounded chunk per update (no derivation stage
            # in the same update)
            self._work_chunk()
            return
        urgent = (self._awaiting is not None and self._job is None
                  and float(self._t[self.n - 1]) >= self._awaiting)
        if urgent:
            # a completed state waits for LLBs derived from data up to its end: catch up
            # now, without the pause between derivations
            j = int(np.argmin(self._snap_t))
            if self._snap_t[j] < self._awaiting:
                self._dirty.discard(j)
                self._last_derived[j] = self.n
                self._last_job_start = self.n
                self._job = self._derive(j)
        if self._job is None and self._dirty and self.n >= 2 and (
                self.n - self._last_job_start >= self.derive_every):
            j = min(self._dirty, key=lambda a: (self._last_derived[a], a))
            self._dirty.discard(j)
            self._last_derived[j] = self.n
            self._last_job_start = self.n
            self._job = self._derive(j)
        if self._job is not None:
            try:
                next(self._job)
            except StopIteration:
                self._job = None

    def _derive(self, j: int) -> Iterator[None]:
        """Re-derive axis j's LLBs from its primitives, one stage per ``next``."""
        n = self.n
        t_snap = float(self._t[n - 1])
        if n < self.profile.primitives.domain_rank:
            self._snap_t[j] = t_snap
            return
        raw6 = self._seg.raw_table(j, self._t, self._y, n)
        sd = state_vector(self._state_times, float(self._t[n - 1]))
        prof = self.profile
        try:
            # the batch's primitives_from_raw, compose_axis and low_level_behaviours, a stage
            # at a time (each stage is a pure function of the previous one's table)
            pp = prof.primitives
            domain = self._domain(j)  # = prim.axis_domain(self._y[:n, j], pp)
            raw, _ = prim.label_segments(raw6, j, domain, pp)
            yield "label"
            merged = prim.merge_repeated(raw, pp)
            yield "merge_repeated"
            clean = prim.merge_by_duration(merged, pp)
            yield "merge_by_duration"
            rows = mcl.pair_primitives(clean, prof.compositions)
            yield "pair"
            for _ in range(prof.compositions.cleanup_cycles):
                new = mcl.clean_up(rows, sd, prof.compositions)
                if np.array_equal(new, rows):
                    break
                rows = new
                yield "clean_up"
            llbs = beh.compose(rows, prof.behaviours)
            for _ in range(prof.behaviours.refinement_cycles):
                yield "refine"
                refined = beh.refine(llbs, prof.behaviours)
                if np.array_equal(refined, llbs):
                    break
                llbs = refined
        except (prim.PrimitiveError, mcl.CompositionError, beh.RefinementHangError) as exc:
            self._errors[j] = f"{AXES[j]}: {exc}"
            self._snap_t[j] = t_snap
            return
        self._errors.pop(j, None)
        yield "llb_done"
        self._install(j, llbs)
        self._snap_t[j] = t_snap

    def _domain(self, j: int) -> float:
        """:func:`rcbht.primitives.axis_domain` of axis j's samples so far, from the running
        k largest / k smallest values (the same numbers, so the same result)."""
        pp = self.profile.primitives
        hi, lo = float(self._top[j, 0]), float(self._bottom[j, -1])
        top = hi + pp.domain_margin * hi
        bottom = lo - pp.domain_margin * lo
        return abs(top) + abs(bottom)

    def _install(self, j: int, llbs: np.ndarray) -> None:
        """Use axis j's new LLBs: its state lists, and the beliefs of the states whose lists
        changed marked for re-derivation (:meth:`_mark`)."""
        self._llbs[j] = np.asarray(llbs, dtype=np.float64)
        sig, lists = None, None
        for s in STATES:
            if self._signature is None:
                return
            if sig != self._signature:
                # lists from the windows of now (a transition may have come between stages;
                # the data end alone changes no list, see _refresh_windows)
                windows, t_end = self._windows()
                lists = state_lists(self._llbs[j], windows, t_end)
                sig = self._signature
            tr = self._traces[s]
            if not _lists_equal([tr.lists[j]], [lists[s]])[0]:
                old = tr.lists
                new = list(old)
                new[j] = lists[s]
                tr.set_lists(new)
                self._mark(s, [j], old)

    # -- state windows and lists -----------------------------------------------------------
    def _windows(self):
        t_end = float(self._t[self.n - 1])
        return state_windows(self._state_times, t_end, self.settings.mating_cap_s), t_end

    def _refresh_windows(self, windows) -> None:
        """Recompute the LLB lists when the state structure changed (a state reached or
        completed, the Mating cap passed)."""
        t_end = float(self._t[self.n - 1])
        # the in-progress state's end is the data end: it moves every sample but changes no
        # list (every live LLB ends at or before it), so it is not part of the signature
        sig = tuple((w.reached, w.complete, w.start_s if w.reached else None,
                     w.end_s if w.reached and w.end_s < t_end else None)
                    for w in windows.values())
        if sig == self._signature:
            return
        self._signature = sig
        per_axis = [state_lists(self._llbs[a], windows, t_end) for a in range(6)]
        for s in STATES:
            tr = self._traces[s]
            lists = [pa[s] for pa in per_axis]
            changed = [a for a, eq in enumerate(_lists_equal(tr.lists, lists)) if not eq]
            if changed:
                old = tr.lists
                tr.set_lists(lists)
                self._mark(s, changed, old)

    # -- the filter ------------------------------------------------------------------------
    def _mark(self, s: str, axes: Sequence[int],
              old_lists: Sequence[np.ndarray] | None = None) -> None:
        """The lists of ``axes`` in state s changed: their observations and beliefs are
        re-derived from the earliest start among the changed list rows on (``old_lists`` =
        the lists before; all samples without it), a bounded chunk per update
        (:meth:`_work_chunk`). Earlier samples cannot change."""
        tr = self._traces[s]
        k = tr.n
        if k == 0:
            return
        for a in axes:
            i0 = 0
            if old_lists is not None:
                t_aff = _first_affected_time(old_lists[a], tr.lists[a])
                i0 = int(np.searchsorted(tr.t[:k], t_aff - 2 * STEP_TOLERANCE_S))
                if i0 >= k:
                    continue
            tr.redo[a] = i0 if tr.redo[a] < 0 else min(tr.redo[a], i0)
            self._busy.add(s)

    def _pending(self) -> bool:
        return bool(self._busy)

    def _work_chunk(self) -> None:
        """One bounded unit of belief re-derivation: the first pending (state, axis), from its
        next sample over at most ``recompute_chunk`` samples, with the batch's vectorised
        functions. A sample's observation is compared with the stored one while the stored
        beliefs are still a consistent chain (``tr.dirty``); the beliefs are recomputed from
        the first sample whose observation changed (earlier beliefs depend on earlier
        observations only) and from then on to the last sample (new samples included). When a
        state has no axis pending any more, its key product is recomputed once."""
        for s in STATES:
            if s not in self._busy:
                continue
            tr = self._traces[s]
            axes = [a for a in range(6) if tr.redo[a] >= 0]
            if axes:
                self._chunk(s, tr, axes[0])
                if tr.busy_axes():
                    return
            # no axis pending: the key product (it depends on every axis's beliefs)
            if tr.kp_stale:
                k = tr.n
                c = key_product(tr.bel[:k], tr.valid[:k], self._keys[s],
                                self.settings.ct_running_max)
                tr.p[:k] = c.values
                tr.p_valid[:k] = c.valid
                b = np.where(tr.valid[:k], tr.bel[:k, :, _CT], -np.inf)
                tr.runmax[:] = np.maximum(b.max(axis=0), 0.0) if k else 0.0
                tr.kp_stale = False
                tr.version += 1
            self._busy.discard(s)
            return

    def _flush(self) -> None:
        """All pending belief work now (finalize, trace)."""
        while self._pending():
            self._work_chunk()

    def _chunk(self, s: str, tr: _StateTrace, a: int) -> None:
        k = tr.n
        r = tr.redo[a]
        if r >= k:
            self._finish_axis(s, tr, a)
            return
        code_filter = self.settings.filter == "code"
        # the code filter's sticky durations reach back to the state's start: one chunk
        dirty = tr.dirty[a]
        c_len = self.recompute_chunk
        # comparing observations is cheap per sample: scan further than the beliefs go
        e = k if code_filter else min(r + (_SCAN_FACTOR * c_len if r < dirty else c_len), k)
        entries = tr.lists[a]
        t = tr.t[r:e]
        cur = current_llb(entries, t)
        cum = cumulative_durations(entries, t)
        i = r
        if r < dirty:
            lim = min(e, dirty) - r
            diff = (cur[:lim] != tr.cur[r:r + lim, a]) | (
                np.abs(cum[:lim] - tr.cum[r:r + lim, a]) > _OBS_TOLERANCE_S).any(axis=1)
            if diff.any():
                i = r + int(diff.argmax())
            elif r + lim < e:
                i = r + lim
            else:
                tr.redo[a] = e
                if e >= k:
                    self._finish_axis(s, tr, a)
                return
        if not code_filter:
            e = min(e, i + c_len)
        tr.cur[i:e, a] = cur[i - r:e - r]
        tr.cum[i:e, a] = cum[i - r:e - r]
        tb = self._tables[s]
        sl = slice(a, a + 1)
        if code_filter:
            t_all = tr.t[:k]
            obs = StateObservations(s, None, t_all, tr.cur[:k, a, None], tr.cum[:k, a, None, :],
                                    ())
            x = sticky_durations(obs)[i:]
            bel, valid = llb_filter.run_code(tb.transition[sl], tb.prior[sl],
                                             tb.mean_s[sl], tb.variance_s2[sl], x)
            tr.sticky[a] = x[-1, 0]
        else:
            start = tr.bel[i - 1, sl] if i > 0 else tb.prior[sl]
            c = cur[i - r:e - r]
            observed = c[:, None] >= 0
            z = cum[np.arange(i - r, e - r), np.maximum(c, 0)][:, None]
            bel, valid = llb_filter.run_paper(tb.transition[sl], start, tb.mean_s[sl],
                                              tb.variance_s2[sl], z, observed,
                                              self.settings.var_floor_s2)
        tr.bel[i:e, a] = bel[:, 0]
        tr.valid[i:e, a] = valid[:, 0] & ~tr.gap[i:e]
        tr.dirty[a] = e  # later stored beliefs follow from the old ones: recompute them all
        tr.kp_stale = True
        tr.version += 1
        tr.redo[a] = e
        if e >= k:
            self._finish_axis(s, tr, a)

    def _finish_axis(self, s: str, tr: _StateTrace, a: int) -> None:
        """Axis a of state s is up to date: the next filter step starts from its last
        stored belief."""
        if tr.dirty[a] < _NEVER and self.settings.filter != "code" and tr.n:
            if tr.last_bel is None:
                tr.last_bel = self._bel0[s].tolist()
            tr.last_bel[a] = tr.bel[tr.n - 1, a].tolist()
        tr.redo[a] = -1
        tr.dirty[a] = _NEVER

    def _advance_grid(self, windows, gap: tuple[float, float] | None) -> None:
        """Filter steps for the grid samples each reached state gained with this sample."""
        p = self._grid_p
        for si, s in enumerate(STATES):
            w = windows[s]
            if not w.reached:
                continue
            tr = self._traces[s]
            i0 = int(round(w.start_s / p)) + (1 if si == 0 else 0)
            i1 = int(round(w.end_s / p))
            if tr.i0 is None:
                tr.i0 = i0
            for gi in range(tr.i0 + tr.n, i1 + 1):
                g = round(gi * p, 9)
                in_gap = gap is not None and gap[0] + p / 2 < g < gap[1] - p / 2
                self._step(s, g, in_gap)

    def _step(self, s: str, g: float, in_gap: bool) -> None:
        """One filter sample of state s at grid time g, all axes (the batch's formulas)."""
        tr = self._traces[s]
        if tr.n == len(tr.t):
            tr.grow()
        k = tr.n
        if self.settings.filter == "code":
            cur, cum = self._observe_np(tr, g)
            rows = np.flatnonzero(cur >= 0)
            tr.sticky[rows, cur[rows]] = cum[rows, cur[rows]]
            tb = self._tables[s]
            lik = llb_filter.tail_likelihood(tr.sticky, tb.mean_s, tb.variance_s2)
            bel, valid = llb_filter.update(self._pred[s], lik)
        else:
            # Plain floats: for 6 x 6 numbers this is several times faster than NumPy calls.
            cur, cum, bel, valid = self._paper_step(tr, s, g)
        if in_gap:
            valid = np.zeros(6, dtype=bool)
        tr.t[k] = g
        tr.gap[k] = in_gap
        tr.bel[k] = bel
        tr.cur[k] = cur
        tr.cum[k] = cum
        tr.valid[k] = valid
        pk, ok = 1.0, True
        b_rows = bel if isinstance(bel, list) else bel.tolist()
        v_rows = valid if isinstance(valid, list) else valid.tolist()
        for a, key in enumerate(self._keys[s]):
            if key is None:
                continue
            row = b_rows[a]
            if key == "CT" and self.settings.ct_running_max:
                b = row[_CT] if v_rows[a] else -math.inf
                f = row[_CT] if b > tr.runmax[a] else 1.0
                tr.runmax[a] = max(tr.runmax[a], max(b, 0.0))
            elif key == "AF":
                f = row[_AL] + row[_FX]
            else:
                f = row[PROB_LLBS.index(key)]
            pk = pk * f
            ok = ok and v_rows[a]
        tr.p[k] = pk
        tr.p_valid[k] = ok
        tr.n = k + 1
        tr.version += 1

    def _observe_np(self, tr: _StateTrace, g: float) -> tuple[np.ndarray, np.ndarray]:
        """``ReturnLLB`` and ``ExtractCumDuration`` of the six axes at grid time g."""
        if not tr.padded.shape[1]:
            return np.full(6, -1), np.zeros((6, 6))
        start, end = tr.p_start, tr.p_end
        inside = (start <= g) & (g < end) & tr.p_usable
        cur = np.where(inside.any(axis=1), tr.p_code[_AX6, inside.argmax(axis=1)], -1)
        part = np.minimum(g, end) - start
        part[start - g > STEP_TOLERANCE_S] = 0.0
        return cur, np.matmul(part[:, None, :], tr.onehot)[:, 0, :]

    def _paper_step(self, tr: _StateTrace, s: str, g: float):
        """One ``paper-2012`` filter step of the six axes in plain floats (same formulas as
        :func:`rcbht.llb_filter.run_paper`; sums may differ from NumPy's in the last bit)."""
        mean_l, c_l, v_l, trans_l = self._gauss_lists[s]
        last = tr.last_bel if tr.last_bel is not None else self._bel0[s].tolist()
        curs, cums, bels, valids = [], [], [], []
        exp = math.exp
        floor = llb_filter.BELIEF_FLOOR
        for a in range(6):
            cur = -1
            cum = [0.0] * 6
            for code, start, end in tr.py_lists[a]:
                if cur < 0 and start <= g < end and start != 0 and end != 0:
                    cur = code
                if code >= 0 and not start - g > STEP_TOLERANCE_S:
                    cum[code] += (g if g < end else end) - start
            b = last[a]
            tra = trans_l[a]
            pred = [tra[i][0] * b[0] + tra[i][1] * b[1] + tra[i][2] * b[2] + tra[i][3] * b[3]
                    + tra[i][4] * b[4] + tra[i][5] * b[5] for i in range(6)]
            if cur >= 0:
                z = cum[cur]
                mean, c, v = mean_l[a], c_l[a], v_l[a]
                ll = [-0.5 * (c[i] + (z - mean[i]) * (z - mean[i]) / v[i]) for i in range(6)]
                top = max(ll)
                post = [exp(ll[i] - top) * pred[i] for i in range(6)]
            else:
                post = pred
            total = sum(post)
            if total > 0.0:
                bel = [max(x / total, floor) for x in post]
                ok = True
            else:
                tp = sum(pred)
                bel = ([max(x / tp, floor) for x in pred] if tp > 0.0 and math.isfinite(tp)
                       else [1.0 / 6.0] * 6)
                ok = False
            curs.append(cur)
            cums.append(cum)
            bels.append(bel)
            valids.append(ok)
        tr.last_bel = bels
        return curs, cums, bels, valids

    # -- HLB curves and the verdict --------------------------------------------------------
    def _carried(self) -> dict[str, float]:
        method = self.settings.hlb_method
        carried = 0.0 if method == "sum" else 1.0
        out = {}
        for s in STATES:
            out[s] = carried
            wmax = self._traces[s].curve().window_max(self.settings.window)
            carried = carried + wmax / 3.0 if method == "sum" else carried * wmax
        return out

    def _hlb_values(self, s: str, carried: float, p: np.ndarray) -> np.ndarray:
        return carried + p / 3.0 if self.settings.hlb_method == "sum" else carried * p

    def _current_trace(self) -> _StateTrace | None:
        st = self.state
        if st == "Approach" or self._traces[st].n == 0:
            return None
        return self._traces[st]

    def _running_verdict(self, windows) -> OnlineVerdict:
        if self._pending():
            # beliefs half re-derived: keep the last verdict until they are consistent again
            v = self._verdict
            state = v.state if v.status == "failing" else self.state
            return OnlineVerdict(self.t_s, v.status, state, v.level)
        self._awaiting = None
        s_ = self.settings
        level = 0.0
        versions: tuple[int, ...] = ()
        carried = None
        for s in STATES:
            w = windows[s]
            tr = self._traces[s]
            versions = (*versions, tr.version)
            if not (w.reached and w.complete and tr.n):
                break
            if s == "Mating" and not (s_.mating_cap_s is not None and tr.t[tr.n - 1]
                                      >= round(w.start_s + s_.mating_cap_s, 9) - 1e-9):
                break  # Mating is judged once its (capped) window is complete
            if self._snap_t.min() < w.end_s + self.settle_s:
                # judged once every axis's LLBs come from data settle_s past its end (the
                # primitives around the transition are still open before that)
                self._awaiting = w.end_s + self.settle_s
                break
            cached = self._judged.get(s)
            if cached is not None and cached[0] == versions:
                ok = cached[1]
            else:
                if carried is None:
                    carried = self._carried()
                c = Curve(self._hlb_values(s, carried[s], tr.p[:tr.n][-s_.window:]),
                          tr.p_valid[:tr.n][-s_.window:])
                b = window_statistic(c, s_.window, s_.statistic)
                theta = self.model.thresholds_[s]
                ok = b is not None and (b >= theta if s_.comparison == ">=" else b > theta)
                self._judged[s] = (versions, ok)
            if not ok:
                return OnlineVerdict(self.t_s, "failing", s, level)
            level += 1.0 / 3.0
        return OnlineVerdict(self.t_s, "success_so_far", self.state, level)

    # -- the end of the log ----------------------------------------------------------------
    def finalize(self) -> dict:
        """Derive every axis from the complete log and judge it: the dict of
        :meth:`rcbht.prcbht.PRCBHT.predict` for the same log. Later updates are refused."""
        if self._final is not None:
            return self._final
        if self.n < 2:
            raise SampleError("finalize: fewer than 2 samples")
        self._job = None
        for j in range(6):
            for _ in self._derive(j):
                pass
        self._flush()
        if self._errors:
            from rcbht.taxonomy import AnalysisError

            raise AnalysisError(f"{self.name}: " + "; ".join(self._errors.values()))
        trace = self.trace()
        s = self.settings
        v = svl_verdict(trace.hlb, self.model.thresholds_, s.window, s.statistic, s.comparison)
        self._final = _verdict_json(self.name, v)
        self._verdict = OnlineVerdict(self.t_s, "success" if v.success else "failure",
                                      v.failed_state or self.state, v.level)
        return self._final

    def trace(self) -> BeliefTrace:
        """The belief trace so far in the batch's layout (:class:`rcbht.prcbht.BeliefTrace`;
        observations are not kept, that field holds the state lists per axis)."""
        self._flush()
        bel = {s: (self._traces[s].bel[:self._traces[s].n].copy(),
                   self._traces[s].valid[:self._traces[s].n].copy()) for s in STATES}
        kp = {s: Curve(self._traces[s].p[:self._traces[s].n].copy(),
                       self._traces[s].p_valid[:self._traces[s].n].copy()) for s in STATES}
        hlb = hlb_curves(kp, self.settings.window, self.settings.hlb_method)
        lists = {s: tuple(self._traces[s].lists) for s in STATES}
        return BeliefTrace(self.name, lists, bel, kp, hlb)


# ---------------------------------------------------------------------------------------------
# Streaming a recorded log


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay` saw: the verdict each time it changed, the final (batch-equal)
    result, and the per-update wall time [s]."""

    timeline: list[OnlineVerdict]
    final: dict
    update_s: np.ndarray
    verifier: OnlineVerifier


def replay(trial, model: PRCBHT, *, speed: float = 0.0, on_change=None,
           **verifier_kw) -> ReplayResult:
    """Stream a recorded :class:`rcbht.trial.Trial` through an :class:`OnlineVerifier`.

    The state file's transitions are entered at their recorded times (the first four: Approach,
    Rotation, Snap, Mating), before the first sample at or after each. ``speed``: multiple of
    real time (0 = as fast as possible). ``on_change(verdict)`` is called when the running
    verdict's status or state changes.
    """
    import time

    times = [float(v) for v in trial.state_times_s[:4]]
    ov = OnlineVerifier(model, period_s=trial.period_s, t0_s=times[0] if times else 0.0,
                        name=trial.name, **verifier_kw)
    pending = list(zip(AUTOMATON_STATES[1:], times[1:], strict=False))
    timeline: list[OnlineVerdict] = []
    durations = np.zeros(trial.n_samples)
    t_wall0 = time.perf_counter()
    t_first = float(trial.time_s[0])
    last_key = None
    for i, (t, w) in enumerate(zip(trial.time_s.tolist(), trial.wrench, strict=True)):
        if speed > 0:
            lag = (t - t_first) / speed - (time.perf_counter() - t_wall0)
            if lag > 0:
                time.sleep(lag)
        t0 = time.perf_counter()
        while pending and pending[0][1] <= t:
            ov.enter_state(*pending.pop(0))
        v = ov.update(t, w)
        durations[i] = time.perf_counter() - t0
        key = (v.status, v.state)
        if key != last_key:
            timeline.append(v)
            last_key = key
            if on_change is not None:
                on_change(v)
    final = ov.finalize()
    v = ov.verdict
    if (v.status, v.state) != last_key:
        timeline.append(v)
        if on_change is not None:
            on_change(v)
    return ReplayResult(timeline, final, durations, ov)
