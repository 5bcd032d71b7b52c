"""The input of the probabilistic layer: LLBs per automaton state (spec §7.1).

The pRCBHT does not care where the low-level behaviours come from (our taxonomy, the Octave
oracle's dumps, or an online stream): it takes, per axis, the final 17-column ``llbehStruc``
array (spec §5.4; columns T1S and T2E give each LLB's interval) and the trial's state times.

This module turns that into, per automaton state (Rotation, Snap, Mating) and per axis:

* the state's LLB list ``[code, start, end]`` (``DivideLLB2States``), and
* on the filter's sample grid: the current LLB (``ReturnLLB``) and the cumulative duration of
  each of the six LLBs up to that sample (``ExtractCumDuration``), vectorised over samples.

Times are in seconds. LLB codes in the filter use the probabilistic order of spec §7.1
(FX, CT, PS, PL, SH, AL = 0..5, 0-based); ``U`` and ``N`` map to :data:`NO_LLB` and are skipped.
"""

from __future__ import annotations

import gzip
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
PROB_LLBS: tuple[str, ...] = ("FX", "CT", "PS", "PL", "SH", "AL")
"""Filter hypotheses in the probabilistic order of ``convertLLB2int`` (SH before AL)."""
STATES: tuple[str, ...] = ("Rotation", "Snap", "Mating")
"""Automaton states the filter runs on (Approach is excluded, spec §7.1)."""
NO_LLB = -1
"""Code of 'no usable LLB' (a gap, or U/N, which the six-LLB filter cannot represent)."""

# Deterministic llbehStruc codes (Appendix B: 1 FX, 2 CT, 3 PS, 4 PL, 5 AL, 6 SH, 7 U, 8 N)
# to 0-based probabilistic indices (FX CT PS PL SH AL).
_DET_TO_PROB = {1: 0, 2: 1, 3: 2, 4: 3, 5: 5, 6: 4}
COL_LABEL, COL_T1S, COL_T2E = 0, 12, 15
"""0-based llbehStruc columns: LLB label, T1S (start), T2E (end) (spec §5.4)."""
STEP_TOLERANCE_S = 0.005
"""``ExtractCumDuration`` stops at the first row starting more than this after t."""


class LLBInputError(ValueError):
    """An LLB matrix or state vector the probabilistic layer cannot use."""


@dataclass(frozen=True)
class LLBTrial:
    """One trial as the probabilistic layer sees it.

    ``llbs[axis]`` is the final (m, 17) llbehStruc of that axis (spec §5.4);
    ``state_times_s`` the state file's times (0, approach end, rotation end, snap end, ...);
    ``t_end_s`` the last sample time; ``period_s`` the sampling period.
    """

    name: str
    llbs: Mapping[str, np.ndarray]
    state_times_s: tuple[float, ...]
    t_end_s: float
    period_s: float = 0.005
    digest: str = field(default="", compare=False)
    """Content hash of the inputs (for the training-manifest hash); computed if empty."""

    def content_digest(self) -> str:
        if self.digest:
            return self.digest
        h = hashlib.sha256(self.name.encode())
        h.update(np.asarray(self.state_times_s, float).tobytes())
        h.update(np.float64(self.t_end_s).tobytes())
        for axis in AXES:
            h.update(np.ascontiguousarray(self.llbs[axis], float).tobytes())
        return h.hexdigest()

    @property
    def n_state_times(self) -> int:
        return len(self.state_times_s)


@dataclass(frozen=True)
class StateWindow:
    """Time span of one automaton state as the filter sees it."""

    state: str
    start_s: float
    end_s: float
    reached: bool
    """False when the state file never enters it (or enters it after the data end)."""
    complete: bool
    """True when the state file also gives its end (before the data end)."""


def state_windows(
    state_times_s: Sequence[float], t_end_s: float, mating_cap_s: float | None = None
) -> dict[str, StateWindow]:
    """Rotation/Snap/Mating spans from the state times (spec §6.1, §7.1, §7.5 last paragraph).

    The state file lists ``0, approach end, rotation end, snap end[, mating end]``; as in
    ``loadData`` a 5th entry is ignored and the data end closes the last state. A state whose
    start is missing or not before the data end is unreached. ``mating_cap_s`` limits the
    Mating span to that many seconds after its start, so that the recording length cannot leak
    into the beliefs.
    """
    times = [float(t) for t in state_times_s[:4]]
    out: dict[str, StateWindow] = {}
    for s, name in enumerate(STATES):
        i = s + 1  # index of the state's start in the state vector
        if i >= len(times) or not times[i] < t_end_s:
            out[name] = StateWindow(name, float("nan"), float("nan"), False, False)
            continue
        start = times[i]
        if i + 1 < len(times) and times[i + 1] <= t_end_s:
            end, complete = max(times[i + 1], start), True
        else:
            end, complete = t_end_s, name == "Mating"
        if name == "Mating" and mating_cap_s is not None:
            end = min(end, start + mating_cap_s)
        out[name] = StateWindow(name, start, end, True, complete)
    return out


def prob_codes(labels: np.ndarray) -> np.ndarray:
    """Deterministic LLB labels (1..8) to filter indices 0..5, U/N and others to NO_LLB."""
    lab = np.asarray(labels).astype(int)
    out = np.full(lab.shape, NO_LLB, dtype=int)
    for det, prob in _DET_TO_PROB.items():
        out[lab == det] = prob
    return out


def state_lists(
    llb: np.ndarray, windows: Mapping[str, StateWindow], t_data_end_s: float
) -> dict[str, np.ndarray]:
    """``DivideLLB2States`` for one axis: per state an (n, 3) array ``[code, start, end]``.

    An LLB is listed in the state its end falls in and, clipped, in every earlier state it
    overlaps (later states own boundary times, as in the code). LLBs ending after the data end
    are dropped (code). With a Mating cap, an LLB running past the cap is clipped at it (the code
    would drop it from every state, which would empty a capped Mating state).
    """
    llb = np.asarray(llb, dtype=float)
    if llb.ndim != 2 or llb.shape[1] < 16:
        raise LLBInputError(f"llbehStruc must be (m, 17), got shape {llb.shape}")
    codes = prob_codes(llb[:, COL_LABEL])
    ts_all, te_all = llb[:, COL_T1S], llb[:, COL_T2E]
    bounds = [(w.start_s, w.end_s) if w.reached else None for w in windows.values()]
    names = list(windows)
    rows: dict[str, list[tuple[float, float, float]]] = {n: [] for n in names}
    for code, ts, te in zip(codes, ts_all, te_all, strict=True):
        if not np.isfinite(ts) or not np.isfinite(te) or te > t_data_end_s + 1e-9:
            continue
        # state whose interval holds te (Rotation includes its start; later states own starts)
        owner = None
        for s, b in enumerate(bounds):
            if b is None:
                continue
            lo, hi = b
            if (lo <= te if s == 0 else lo < te) and te <= hi:
                owner = s
        if owner is None:
            # ends after the last reached (possibly capped) state: clip into that state
            last = max((s for s, b in enumerate(bounds) if b is not None), default=None)
            if last is None or te <= bounds[last][1] or ts >= bounds[last][1]:
                continue  # ends before the first state, or lies wholly after the (capped) end
            owner, te = last, bounds[last][1]
        for s in range(owner + 1):
            b = bounds[s]
            if b is None:
                continue
            lo, hi = b
            if s < owner and not ts < hi:
                continue
            rows[names[s]].append((float(code), max(ts, lo), min(te, hi)))
    return {n: np.array(r, dtype=float).reshape(-1, 3) for n, r in rows.items()}


def sample_times(window: StateWindow, period_s: float, first_state: bool) -> np.ndarray:
    """The filter's sample grid of one state (spec §7.3).

    Rotation starts one sample after the approach end; Snap and Mating start on their start
    sample (the code processes boundary samples twice, once per state).
    """
    if not window.reached:
        return np.zeros(0)
    # Times as the log prints them (multiples of the period, rounded to 1 ns), so that a
    # period read as the median of file differences (0.00499999...) gives the same grid.
    period_s = round(period_s, 9)
    i0 = int(round(window.start_s / period_s)) + (1 if first_state else 0)
    i1 = int(round(window.end_s / period_s))
    return np.round(np.arange(i0, i1 + 1) * period_s, 9)


def current_llb(entries: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``ReturnLLB``: code of the first entry with ``start <= t < end``; NO_LLB if none."""
    if len(entries) == 0:
        return np.full(t.shape, NO_LLB, dtype=int)
    start, end = entries[:, 1], entries[:, 2]
    usable = (start != 0) & (end != 0)  # the code skips rows whose start or end is 0
    inside = (start[None, :] <= t[:, None]) & (t[:, None] < end[None, :]) & usable[None, :]
    first = inside.argmax(axis=1)
    code = entries[first, 0].astype(int)
    return np.where(inside.any(axis=1), code, NO_LLB)


def cumulative_durations(entries: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``ExtractCumDuration`` for all six LLBs: (len(t), 6) seconds spent in each LLB so far."""
    out = np.zeros((len(t), len(PROB_LLBS)))
    if len(entries) == 0:
        return out
    code, start, end = entries[:, 0].astype(int), entries[:, 1], entries[:, 2]
    started = start[None, :] - t[:, None] <= STEP_TOLERANCE_S
    part = np.where(started, np.minimum(t[:, None], end[None, :]) - start[None, :], 0.0)
    onehot = np.zeros((len(code), len(PROB_LLBS)))
    ok = code >= 0
    onehot[np.nonzero(ok)[0], code[ok]] = 1.0
    return part @ onehot


@dataclass(frozen=True)
class StateObservations:
    """What the filter of one state sees, stacked over the six axes."""

    state: str
    window: StateWindow
    t_s: np.ndarray
    """(K,) sample times."""
    current: np.ndarray
    """(K, 6 axes) current LLB index, NO_LLB when none."""
    cumulative_s: np.ndarray
    """(K, 6 axes, 6 LLBs) cumulative duration of each LLB in this state up to t."""
    lists: tuple[np.ndarray, ...]
    """Per axis the (n, 3) state list ``[code, start, end]``."""


def observe(trial: LLBTrial, mating_cap_s: float | None) -> dict[str, StateObservations]:
    """Per state the filter inputs of one trial (all axes at once)."""
    for axis in AXES:
        if axis not in trial.llbs:
            raise LLBInputError(f"{trial.name}: no LLB matrix for axis {axis}")
    windows = state_windows(trial.state_times_s, trial.t_end_s, mating_cap_s)
    per_axis_lists = [state_lists(trial.llbs[a], windows, trial.t_end_s) for a in AXES]
    out = {}
    for s, name in enumerate(STATES):
        t = sample_times(windows[name], trial.period_s, s == 0)
        lists = tuple(pl[name] for pl in per_axis_lists)
        cur = (np.stack([current_llb(e, t) for e in lists], axis=1)
               if len(t) else np.zeros((0, 6), int))
        cum = (np.stack([cumulative_durations(e, t) for e in lists], axis=1)
               if len(t) else np.zeros((0, 6, 6)))
        out[name] = StateObservations(name, windows[name], t, cur, cum, lists)
    return out


# ---------------------------------------------------------------------------------------------
# Reading the Octave oracle's final LLB matrices (development and cross-checks).

def read_octave_llbs(trial_dir: str | Path) -> LLBTrial:
    """An :class:`LLBTrial` from ``<trial>/rcbht_octave/full_precision`` (final ``pass5`` LLBs).

    The state times are the trial's own state file; the data end is the last time of the
    oracle's ``state.csv`` (``loadData`` appends it).
    """
    trial_dir = Path(trial_dir)
    fp = trial_dir / "rcbht_octave" / "full_precision"
    path = fp / "llbs.csv.gz"
    if not path.is_file():
        raise LLBInputError(f"{path}: no oracle LLB dump")
    per_axis: dict[str, list[list[float]]] = {a: [] for a in AXES}
    with gzip.open(path, "rt") as fh:
        next(fh)
        for line in fh:
            parts = line.rstrip("\n").split(",")
            if parts[1] == "pass5":
                per_axis[parts[0]].append([float(v) for v in parts[3:]])
    llbs = {a: np.array(r, dtype=float).reshape(-1, 17) for a, r in per_axis.items()}
    state_file = next((trial_dir / n for n in ("R_State.dat", "State.dat")
                       if (trial_dir / n).is_file()), None)
    if state_file is None:
        raise LLBInputError(f"{trial_dir}: no R_State.dat or State.dat")
    raw = state_file.read_text().split()
    times = tuple(float(v) for v in raw)
    sd = [float(v) for v in (fp / "state.csv").read_text().split()[1:]]
    t_end = sd[-1] if sd else 0.0
    wrench = next((trial_dir / n for n in ("R_Torques.dat", "Torques.dat")
                   if (trial_dir / n).is_file()), None)
    h = hashlib.sha256(trial_dir.name.encode())
    for f in (wrench, state_file):
        if f is not None:
            h.update(f.read_bytes())
    return LLBTrial(trial_dir.name, llbs, times, t_end, 0.005, h.hexdigest())
