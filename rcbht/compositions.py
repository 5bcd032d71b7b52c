"""Motion-composition layer (spec §4): primitive pairs → MCs, then clean-up passes C0-C7.

Matrices keep the original's ``motComps`` layout (m × 11 float): ``class, avgVal, rmsVal
(a max), amplitudeVal, glabel1, glabel2, T1S, T1E, T2S, T2E, TAVG`` (class codes 1 a, 2 i,
3 d, 4 k, 5 pc, 6 nc, 7 c, 8 u; glabels are primitive label codes; times in s).

All functions are pure: arrays in, new arrays out, no state between calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rcbht.labels import (
    BNEG,
    BPOS,
    CONS,
    CONTACTS,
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
    NEGATIVE,
    NIMP,
    PIMP,
    POSITIVE,
    SNEG,
    SPOS,
)
from rcbht.matlab_floats import ieee_div, matlab_max
from rcbht.profiles import CompositionParams, Profile

MC_COLUMNS = ("actnClass", "avgVal", "rmsVal", "amplitudeVal", "p1lbl", "p2lbl",
              "t1Start", "t1End", "t2Start", "t2End", "tAvgIndex")
CLS, AVG, RMS, AMP, G1, G2, T1S, T1E, T2S, T2E, TAVG = range(11)
# statData columns of the primitive layer
_P_AVG, _P_MAX, _P_MIN, _P_START, _P_FINISH, _P_GRAD, _P_LABEL = range(7)

_POS, _NEG, _CONST, _PIMP, _NIMP = "positive", "negative", "constant", "pimp", "nimp"


class CompositionError(ValueError):
    """The original cannot compose these primitives (zero-length primitive, bad label)."""


@dataclass(frozen=True)
class CompositionResult:
    """MCs of one axis: ``passes[0]`` after pairing, ``passes[k]`` after the k-th clean-up
    call; ``final`` = ``passes[-1]`` (the input of the LLB layer, ``Composites_<Axis>.txt``)."""

    passes: tuple[np.ndarray, ...]

    @property
    def final(self) -> np.ndarray:
        return self.passes[-1]


def _ptype(label: float) -> str:
    lbl = int(label)
    if lbl in POSITIVE:
        return _POS
    if lbl in NEGATIVE:
        return _NEG
    if lbl == CONS:
        return _CONST
    if lbl == PIMP:
        return _PIMP
    if lbl == NIMP:
        return _NIMP
    raise CompositionError(f"primitive label {label!r} cannot start a composition "
                           "(the original loops forever)")


# Amplitude kind per (first type, second type): "rise" = |max(second) - min(first)|,
# "span" = max of both maxima - min of both minima (spec §4.4).
_RISE_PAIRS = frozenset({
    (_POS, _POS), (_POS, _CONST), (_POS, _PIMP), (_POS, _NIMP), (_NEG, _POS), (_CONST, _POS),
    (_PIMP, _POS), (_PIMP, _PIMP), (_PIMP, _CONST), (_NIMP, _POS), (_NIMP, _PIMP),
})


def _build_cells(table: str) -> dict[tuple[str, str], tuple[int, int, bool]]:
    """(class, fixed glabel2 or 0 for the second primitive's own label, tested) for every pair
    of primitive types (spec §4.3; "paper-2012": the paper's Table I)."""
    cells = {
        (_POS, _POS): (MC_I, 0, True), (_POS, _NEG): (MC_A, 0, True),
        (_POS, _CONST): (MC_I, 0, True), (_POS, _PIMP): (MC_PC, 0, False),
        (_POS, _NIMP): (MC_NC, 0, False),
        (_NEG, _POS): (MC_A, 0, True), (_NEG, _NEG): (MC_D, 0, True),
        (_NEG, _CONST): (MC_D, 0, True), (_NEG, _PIMP): (MC_PC, 0, False),
        (_NEG, _NIMP): (MC_NC, 0, False),
        (_CONST, _POS): (MC_I, MPOS, True), (_CONST, _NEG): (MC_D, MNEG, True),
        (_CONST, _CONST): (MC_K, 0, True), (_CONST, _PIMP): (MC_PC, 0, False),
        (_CONST, _NIMP): (MC_NC, 0, False),
        (_PIMP, _POS): (MC_PC, MPOS, False), (_PIMP, _NEG): (MC_C, MNEG, False),
        (_PIMP, _CONST): (MC_PC, 0, False), (_PIMP, _PIMP): (MC_PC, MPOS, False),
        (_PIMP, _NIMP): (MC_C, 0, False),
        (_NIMP, _POS): (MC_C, MPOS, False), (_NIMP, _NEG): (MC_NC, MNEG, False),
        (_NIMP, _CONST): (MC_NC, 0, False), (_NIMP, _PIMP): (MC_C, 0, False),
        (_NIMP, _NIMP): (MC_NC, 0, False),
    }
    if table == "paper-2012":
        cells[(_PIMP, _NEG)] = (MC_PC, 0, False)
        cells[(_PIMP, _PIMP)] = (MC_U, 0, False)
        cells[(_NIMP, _POS)] = (MC_NC, 0, False)
        cells[(_NIMP, _NIMP)] = (MC_U, 0, False)
    elif table != "rcbht-2016":
        raise ValueError(f"unknown Table I variant {table!r}; valid: rcbht-2016, paper-2012")
    return cells


_CELLS = {name: _build_cells(name) for name in ("rcbht-2016", "paper-2012")}


# Class of a 1-primitive composition (pair rejected by the similarity test), by first type.
_REJECTED_CLASS = {_POS: MC_I, _NEG: MC_D, _CONST: MC_K}


def pair_primitives(prims: np.ndarray, params: CompositionParams) -> np.ndarray:
    """Pairing pass (spec §4.1-§4.5): primitives (statData, m × 7) → ``motComps`` pass 0."""
    p = np.asarray(prims, dtype=np.float64).reshape(-1, 7).tolist()
    r = len(p)
    types = [_ptype(row[_P_LABEL]) for row in p]
    cells = _CELLS.get(params.table) or _build_cells(params.table)
    out: list[list[float]] = []
    amp_hi, amp_lo = params.pair_amplitude_ratio, 1.0 / params.pair_amplitude_ratio
    len_hi, len_lo = params.pair_length_ratio, 1.0 / params.pair_length_ratio
    inf = math.inf
    index = 0
    while index < r:
        m = index + 1 if index + 1 < r else index
        x, y = p[index], p[m]
        t1, t2 = types[index], types[m]
        x_avg, x_max, x_min, x_start, x_fin, _, l1 = x
        y_avg, y_max, y_min, y_start, y_fin, _, l2 = y
        p1 = x_fin - x_start
        p2 = y_fin - y_start
        if p1 == 0.0 or p2 == 0.0 or p1 == inf or p2 == inf:
            raise CompositionError(
                f"primitive {index + 1} or {m + 1} has zero or infinite duration "
                "(duplicated time stamps); the original stops without a class")
        cls, g2, tested = cells[(t1, t2)]
        if (t1, t2) in _RISE_PAIRS:
            amplitude = abs(y_max - x_min)
        else:
            amplitude = max(x_max, y_max) - min(x_min, y_min)
        if tested:
            amp_ratio = ieee_div(y_max - y_min, x_max - x_min)
            dur_ratio = p2 / p1
            rejected = (amp_ratio == 0.0 or amp_ratio == inf or amp_ratio > amp_hi
                        or amp_ratio < amp_lo or dur_ratio > len_hi or dur_ratio < len_lo)
        else:
            rejected = False
        if rejected:
            out.append([float(_REJECTED_CLASS[t1]), x_avg, x_max, amplitude, l1, l1,
                        x_start, x_start, x_fin, x_fin, (x_start + x_fin) / 2])
            index += 1
        else:
            out.append([float(cls), (x_avg + y_avg) / 2, max(x_max, y_max), amplitude, l1,
                        float(g2) if g2 else l2, x_start, x_fin, y_start, y_fin,
                        (x_start + y_fin) / 2])
            index = m + 1
    return np.array(out, dtype=np.float64).reshape(-1, 11)


# --------------------------------------------------------------------------------------------
# Clean-up (spec §4.6)


def _is_zero(row: list[float]) -> bool:
    return not any(row)  # C-speed; same truth as v != 0.0 for every float (NaN, -0.0)


def _delete_empty(rows: list[list[float]]) -> list[list[float]]:
    if len(rows) <= 1:
        return rows
    # the class, never 0 in a real row, short-circuits the all-zero test
    return [r for r in rows if r[CLS] or any(r)]


def _similar(rows: list[list[float]], i: int, col: int, rho: float) -> bool:
    """``computePercentageThresh``: sign-blind, relative to |max(a, b)| (E-17)."""
    a, b = rows[i][col], rows[i + 1][col]
    return abs(abs(a) - abs(b)) <= rho * abs(matlab_max(a, b))


def _merge(rows: list[list[float]], index: int, lbl: float, set_label: bool, set_amp: bool,
           wc: int) -> None:
    """The original's ``MergeCompositions(index, lbl, LABEL, AMP, wc)`` (0-based index)."""
    own = rows[index]
    if wc == 1:
        m = rows[index + 1]
        if set_label:
            own[CLS] = lbl
        own[AVG] = (own[AVG] + m[AVG]) / 2
        own[RMS] = matlab_max(own[RMS], m[RMS])
        if set_amp:
            own[AMP] = matlab_max(own[AMP], m[AMP])
        own[G2] = m[G2]
        own[T2E] = m[T2E]
        own[T2S] = m[T1S]
        own[T1E] = own[T2E]
        own[TAVG] = (own[T1S] + own[T2E]) / 2
        rows[index + 1] = [0.0] * 11
    elif wc == 0:
        m = rows[index - 1]
        if set_label:
            own[CLS] = lbl
        own[AVG] = (own[AVG] + m[AVG]) / 2
        own[RMS] = matlab_max(own[RMS], m[RMS])
        if set_amp:
            own[AMP] = matlab_max(own[AMP], m[AMP])
        own[G1] = m[G1]
        own[T2S] = own[T1S]
        own[T1E] = m[T2E]
        own[T1S] = m[T1S]
        own[TAVG] = (own[T1S] + own[T2E]) / 2
        rows[index - 1] = [0.0] * 11
    else:
        run = rows[index:index + wc + 1]
        total = 0.0
        for row in run:
            total += row[AVG]
        own[AVG] = total / (wc + 1)
        rms = run[0][RMS]
        for row in run[1:]:
            rms = matlab_max(rms, row[RMS])
        own[RMS] = rms
        if set_amp:
            amp = run[0][AMP]
            for row in run[1:]:
                amp = matlab_max(amp, row[AMP])
            own[AMP] = amp
        last = run[-1]
        own[T2E] = last[T2E]
        own[T2S] = last[T1S]
        own[T1E] = own[T2E]
        own[TAVG] = (own[T1S] + last[T2E]) / 2
        for j in range(index + 1, index + wc + 1):
            rows[j] = [0.0] * 11


_GLABEL_CLASS = {BPOS: MC_I, MPOS: MC_I, SPOS: MC_I, BNEG: MC_D, MNEG: MC_D, SNEG: MC_D,
                 PIMP: MC_PC, NIMP: MC_NC, CONS: MC_K}
_C6_PAIRS = frozenset({(MC_A, MC_I), (MC_A, MC_D), (MC_I, MC_A), (MC_D, MC_A)})
_C7_CODE = {(MC_I, MC_K): MC_K, (MC_K, MC_I): MC_K, (MC_D, MC_K): MC_K, (MC_K, MC_D): MC_K,
            (MC_D, MC_I): MC_K, (MC_I, MC_D): MC_K}
_C7_PAPER = {(MC_I, MC_K): MC_I, (MC_K, MC_I): MC_I, (MC_D, MC_K): MC_D, (MC_K, MC_D): MC_D,
             (MC_D, MC_I): MC_A, (MC_I, MC_D): MC_A}


def _start_index(rows: list[list[float]], state_vector: np.ndarray) -> int:
    """C0: first row (0-based) ending after the start of Rotation, else the last row."""
    if len(state_vector) < 2:
        raise CompositionError("state vector has fewer than 2 entries (the original indexes "
                               "SD(2))")
    rot = float(state_vector[1])
    for i, row in enumerate(rows):
        if row[T2E] > rot:
            return i
    return len(rows) - 1


def _c1_repeated_adjustments(rows, start, p: CompositionParams) -> list[list[float]]:
    r = len(rows)
    no_repeat, ctr = True, 0
    for i in range(start, r - 1):
        if _is_zero(rows[i]):
            continue
        j = i + 1
        if rows[i][CLS] == MC_A and rows[j][CLS] == MC_A:
            if _similar(rows, i, AVG, p.mag_window_ad_id):
                no_repeat = False
                ctr += 1
            if not no_repeat and ctr > 0:
                # 1-based test "j+1 < r" = 0-based j + 2 < r; it compares rows j+1, j+2
                if j + 2 < r and (rows[j + 1][CLS] != MC_A
                                  or not _similar(rows, j + 1, AVG, p.mag_window_ad_id)):
                    fi = i - (ctr - 1)
                    li = fi + ctr
                    n = ctr + 1
                    run = rows[fi:li + 1]
                    first = rows[fi]
                    s_avg = 0.0
                    s_rms = 0.0
                    for row in run:
                        s_avg += row[AVG]
                        s_rms += row[RMS]
                    amp = run[0][AMP]
                    for row in run[1:]:
                        amp = matlab_max(amp, row[AMP])
                    t2e_last = rows[li][T2E]
                    first[CLS] = MC_A
                    first[AVG] = s_avg / n
                    first[RMS] = s_rms / n
                    first[AMP] = amp
                    first[T1E] = (t2e_last + first[T1S]) / 2 - p.sim_time_step
                    first[T2S] = first[T1E] + p.repeat_t2s_offset
                    first[T2E] = t2e_last
                    first[TAVG] = (first[T1S] + first[T2E]) / 2
                    for k in range(fi + 1, li + 1):
                        rows[k] = [0.0] * 11
                    no_repeat, ctr = True, 0
    return _delete_empty(rows)


def _c2_repeated_classes(rows) -> list[list[float]]:
    """C2: runs of one class (not ``a``) merged. The original repeats the sweep until it finds
    nothing; merging keeps the run's class and runs are maximal, so one sweep is a fixed point."""
    r = len(rows)
    i = 0
    merged = False
    while i <= r - 2:
        cls = rows[i][CLS]
        j = i + 1
        if cls != MC_A:
            while j <= r - 1 and rows[j][CLS] == cls:
                j += 1
        k = j - i - 1
        if k == 0:
            i += 1
        else:
            _merge(rows, i, cls, False, False, k)
            merged = True
            i = i + 1 + k
    return _delete_empty(rows) if merged else rows


def _amplitude_gate(rows, i, p: CompositionParams) -> bool:
    """C3/C4: False when the amplitude ratio skips the row (uses lengthRatio, E-50)."""
    a = ieee_div(abs(rows[i + 1][AMP]), abs(rows[i][AMP]))
    if a == 0.0 or a == math.inf:
        return False
    return not (a > p.cleanup_length_ratio or a < 1.0 / p.cleanup_length_ratio)


def _c3_relabel(rows, start, p: CompositionParams) -> tuple[list[list[float]], float]:
    max_amp = 0.0
    hi, lo = p.cleanup_length_ratio, 1.0 / p.cleanup_length_ratio
    for i in range(start, len(rows) - 1):
        row = rows[i]
        if row[CLS] in CONTACTS:
            continue
        if not _amplitude_gate(rows, i, p):
            continue
        p1 = row[T1E] - row[T1S]
        p2 = row[T2E] - row[T2S]
        if p1 == 0.0 or p2 == 0.0:
            continue
        q = p1 / p2
        col = G1 if q > hi else (G2 if q < lo else None)
        if col is not None:
            row[CLS] = float(_GLABEL_CLASS[int(row[col])])
        if row[AMP] > max_amp:
            max_amp = row[AMP]
    return _delete_empty(rows), max_amp


def _c4_duration_merge(rows, start, p: CompositionParams) -> list[list[float]]:
    hi, lo = p.cleanup_length_ratio, 1.0 / p.cleanup_length_ratio
    for i in range(start, len(rows) - 1):
        if rows[i][CLS] in CONTACTS:
            continue
        if not _amplitude_gate(rows, i, p):
            continue
        c1 = rows[i][T2E] - rows[i][T1S]
        c2 = rows[i + 1][T2E] - rows[i + 1][T1S]
        if c1 == 0.0 or c2 == 0.0:
            continue
        q = c1 / c2
        if q > hi:
            _merge(rows, i, rows[i][CLS], True, False, 1)
        elif q < lo:
            _merge(rows, i + 1, rows[i + 1][CLS], False, False, 0)
    return _delete_empty(rows)


def _c5_weak_contacts(rows, max_amp: float, p: CompositionParams) -> None:
    limit = p.amp_window_pc_nc * abs(max_amp)
    for row in rows:
        if row[CLS] == MC_PC and abs(row[AMP]) < limit:
            row[CLS] = float(MC_I)
        elif row[CLS] == MC_NC and abs(row[AMP]) < limit:
            row[CLS] = float(MC_D)


def _c6_adjustments(rows, start, p: CompositionParams) -> list[list[float]]:
    for i in range(start, len(rows) - 1):
        if ((rows[i][CLS], rows[i + 1][CLS]) in _C6_PAIRS
                and _similar(rows, i, AMP, p.amp_window_ad_id)
                and _similar(rows, i, AVG, p.mag_window_ad_id)):
            _merge(rows, i, float(MC_A), True, True, 1)
    return _delete_empty(rows)


def _c7_amplitude_context(rows, start, p: CompositionParams) -> list[list[float]]:
    table = _C7_PAPER if p.amplitude_context == "paper-2012" else _C7_CODE
    for i in range(start, len(rows) - 1):
        new = table.get((rows[i][CLS], rows[i + 1][CLS]))
        if (new is not None and _similar(rows, i, AMP, p.amp_window_ikd)
                and _similar(rows, i, AVG, p.mag_window_ikd)):
            _merge(rows, i, float(new), True, True, 1)
    return _delete_empty(rows)


def _clean_up_rows(rows: list[list[float]], state_vector: np.ndarray,
                   params: CompositionParams) -> list[list[float]]:
    if not rows:
        return rows
    start = _start_index(rows, state_vector)  # C0, reused after deletions (E-19)
    rows = _c1_repeated_adjustments(rows, start, params)
    rows = _c2_repeated_classes(rows)
    rows, max_amp = _c3_relabel(rows, start, params)
    rows = _c4_duration_merge(rows, start, params)
    _c5_weak_contacts(rows, max_amp, params)
    rows = _c6_adjustments(rows, start, params)
    return _c7_amplitude_context(rows, start, params)


def clean_up(motcomps: np.ndarray, state_vector: np.ndarray,
             params: CompositionParams) -> np.ndarray:
    """One call of the original's ``cleanUp`` (passes C0-C7, spec §4.6) on an m × 11 table;
    ``state_vector`` is SD (only SD(2), the start of Rotation, gates the passes)."""
    rows = np.asarray(motcomps, dtype=np.float64).reshape(-1, 11).tolist()
    return np.array(_clean_up_rows(rows, state_vector, params),
                    dtype=np.float64).reshape(-1, 11)


def compose_axis(prims: np.ndarray, state_vector: np.ndarray,
                 profile: Profile) -> CompositionResult:
    """MCs of one axis from its clean primitives: pairing, then ``cleanup_cycles`` clean-up
    calls, every stage kept."""
    params = profile.compositions
    first = pair_primitives(prims, params)
    stages = [first]
    rows = first.tolist()
    for k in range(params.cleanup_cycles):
        rows = _clean_up_rows(rows, state_vector, params)
        stages.append(np.array(rows, dtype=np.float64).reshape(-1, 11))
        if np.array_equal(stages[-1], stages[-2]):
            # a fixed point: clean-up is a pure function of (table, SD), so the remaining
            # calls would change nothing
            stages.extend([stages[-1]] * (params.cleanup_cycles - k - 1))
            break
    return CompositionResult(tuple(stages))


def composition_stages(prims: np.ndarray, state_vector: np.ndarray,
                       profile: Profile) -> list[np.ndarray]:
    """``[pass0, pass1, ...]`` of :func:`compose_axis` as a list."""
    return list(compose_axis(prims, state_vector, profile).passes)
