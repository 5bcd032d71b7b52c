"""Low-level behaviours (LLBs): spec §5, the third layer of the RCBHT.

Input is one axis's final motion-composition matrix ``motComps`` (m x 11, §4.5); output is
the ``llbehStruc`` matrix (m x 17, §5.4) after the composition rules (§5.1) and every
refinement call (§5.2, merges per §5.3).  Every stage's matrix is kept so that the fidelity
check can compare it with the original's dumps, and so that a streaming version can re-run
only the stages it needs.

Column layout of ``llbehStruc`` (0-based index / spec column):

====  ======  ==============================================================
idx   col     meaning
====  ======  ==============================================================
0     1       LLB code (FX=1, CT=2, PS=3, PL=4, AL=5, SH=6, U=7, N=8)
1-3   2-4     averageVal1, averageVal2, AVG_MAG_VAL (signal units, N or Nm)
4-6   5-7     rmsVal1, rmsVal2, AVG_RMS_VAL (really maxima of the signal)
7-9   8-10    amplitudeVal1, amplitudeVal2, AVG_AMP_VAL
10,11 11,12   mc1, mc2: MC class codes (10 = none: single LLB; 9 = noisy); after a
              refinement merge both hold the LLB code (the original's quirk, E-27)
12-15 13-16   T1S, T1E, T2S, T2E (s): the LLB spans [T1S, T2E]
16    17      TAVG (s)
====  ======  ==============================================================

All arithmetic follows the original's order of operations so that values agree bit for bit
with the original run in Octave (rcbht-2016) given the same input matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .matlab_floats import ieee_div, matlab_max
from .profiles import BehaviourParams

# LLB codes (Appendix B, deterministic order).
FX, CT, PS, PL, AL, SH, U, N = 1, 2, 3, 4, 5, 6, 7, 8
LLB_NAMES: dict[int, str] = {FX: "FX", CT: "CT", PS: "PS", PL: "PL", AL: "AL", SH: "SH", U: "U",
                             N: "N"}
LLB_CODES: dict[str, int] = {v: k for k, v in LLB_NAMES.items()}

# Motion-composition class codes (Appendix B) and the special mc2 values.
MC_A, MC_I, MC_D, MC_K, MC_PC, MC_NC, MC_C, MC_U, MC_NOISY, MC_NONE = range(1, 11)
MC_NAMES: dict[int, str] = {MC_A: "a", MC_I: "i", MC_D: "d", MC_K: "k", MC_PC: "pc",
                            MC_NC: "nc", MC_C: "c", MC_U: "u", MC_NOISY: "n"}
_CONTACT_MCS = (MC_C, MC_PC, MC_NC)

# motComps columns (0-based).
_MC_CLS, _MC_AVG, _MC_RMS, _MC_AMP = 0, 1, 2, 3
_MC_T1S, _MC_T1E, _MC_T2S, _MC_T2E, _MC_TAVG = 6, 7, 8, 9, 10

# llbehStruc columns (0-based).
COL_LABEL, COL_AV1, COL_AV2, COL_AVG_MAG = 0, 1, 2, 3
COL_RMS1, COL_RMS2, COL_AVG_RMS = 4, 5, 6
COL_AMP1, COL_AMP2, COL_AVG_AMP = 7, 8, 9
COL_MC1, COL_MC2 = 10, 11
COL_T1S, COL_T1E, COL_T2S, COL_T2E, COL_TAVG = 12, 13, 14, 15, 16
N_COLS = 17


class RefinementHangError(RuntimeError):
    """The original's refinement R1 would loop forever here (spec E-26)."""


@dataclass
class LLBStages:
    """Every stage of the LLB layer for one axis: ``pass0`` then one matrix per refinement."""

    pass0: np.ndarray
    passes: list[np.ndarray] = field(default_factory=list)

    @property
    def final(self) -> np.ndarray:
        return self.passes[-1] if self.passes else self.pass0

    def stage(self, name: str) -> np.ndarray:
        """The matrix of stage ``"pass0"`` ... ``"pass<k>"``, as the oracle's dumps name them."""
        k = int(name.removeprefix("pass"))
        return self.pass0 if k == 0 else self.passes[k - 1]


# --------------------------------------------------------------------------------------------


def _similar(a: float, b: float, rho: float) -> bool:
    """``computePercentageThresh`` (spec §4.6): sign-blind, scaled by |max(a, b)|."""
    return abs(abs(a) - abs(b)) <= rho * abs(matlab_max(a, b))


def _delete_empty_rows(rows: list[list[float]]) -> list[list[float]]:
    """``DeleteEmptyRows``: drop all-zero rows; a 1-row table is returned untouched (E-31)."""
    if len(rows) <= 1:
        return rows
    return [r for r in rows if r[COL_LABEL] or any(r)]  # any(): C-speed test for a non-zero


def _to_array(rows: list[list[float]]) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(len(rows), N_COLS)


# --------------------------------------------------------------------------------------------
# §5.1 composition


def _pair_row(mc: list[list[float]], i: int, m: int, label: int) -> list[float]:
    a, b = mc[i], mc[m]
    return [
        float(label),
        a[_MC_AVG], b[_MC_AVG], (a[_MC_AVG] + b[_MC_AVG]) / 2,
        a[_MC_RMS], b[_MC_RMS], matlab_max(a[_MC_RMS], b[_MC_RMS]),
        a[_MC_AMP], b[_MC_AMP], matlab_max(a[_MC_AMP], b[_MC_AMP]),
        a[_MC_CLS], b[_MC_CLS],
        a[_MC_T1S], a[_MC_T2E], b[_MC_T1S], b[_MC_T2E],
        (a[_MC_TAVG] + b[_MC_TAVG]) / 2,
    ]


def _single_row(mc: list[list[float]], i: int, label: int, mc2: int = MC_NONE) -> list[float]:
    a = mc[i]
    return [
        float(label),
        a[_MC_AVG], a[_MC_AVG], a[_MC_AVG],
        a[_MC_RMS], a[_MC_RMS], a[_MC_RMS],
        a[_MC_AMP], a[_MC_AMP], a[_MC_AMP],
        a[_MC_CLS], float(mc2),
        a[_MC_T1S], a[_MC_T1E], a[_MC_T2S], a[_MC_T2E],
        (a[_MC_T1S] + a[_MC_T2E]) / 2,
    ]


def compose(motcomps: np.ndarray, params: BehaviourParams) -> np.ndarray:
    """§5.1: pair motion compositions into LLBs (the ``pass0`` matrix, m x 17)."""
    mc = np.asarray(motcomps, dtype=float).reshape(-1, 11).tolist()
    r = len(mc)
    inc, dec = LLB_CODES[params.increase_llb], LLB_CODES[params.decrease_llb]
    out: list[list[float]] = []
    flag = False  # timeCheckFlag: set by the first k/i/d/a lasting >= time_thresh, never reset
    index = 0
    while index < r:
        row = mc[index]
        c = int(row[_MC_CLS])
        last = index == r - 1
        m = index if last else index + 1  # window 0: the next MC, the last pairs with itself
        if c in (MC_K, MC_I, MC_D, MC_A):
            if row[_MC_T2E] - row[_MC_T1S] >= params.time_thresh_s:
                flag = True
        if c in (MC_K, MC_I, MC_D):
            llb = {MC_K: FX, MC_I: inc, MC_D: dec}[c]
            if int(mc[m][_MC_CLS]) == c:
                out.append(_pair_row(mc, index, m, llb))
                index = m + 1
            else:
                out.append(_single_row(mc, index, llb if flag else N))
                index += 1
        elif c in _CONTACT_MCS:
            c2 = int(mc[m][_MC_CLS])
            if c2 == MC_C or (c == MC_PC and c2 == MC_NC) or (c == MC_NC and c2 == MC_PC):
                out.append(_pair_row(mc, index, m, CT))
                index = m + 1
            else:
                out.append(_single_row(mc, index, CT))
                index += 1
        elif c == MC_A:
            if last:
                cands = [index] if params.adjust_self_pairing else []
            elif index + 1 < r - 1:
                cands = [index + 1, index + 2]
            else:
                cands = [index + 1]
            if cands and row[_MC_T2E] - row[_MC_T1S] > params.adjust_lookahead_s:
                cands = cands[:1]
            partner = next((j for j in cands if int(mc[j][_MC_CLS]) == MC_A), None)
            if partner is not None:
                llb = AL if mc[partner][_MC_AMP] < row[_MC_AMP] else SH
                out.append(_pair_row(mc, index, partner, llb))
                index = partner + 1
            else:
                out.append(_single_row(mc, index, AL if flag else N))
                index += 1
        else:  # 'u' or anything else: noise (never produced by the MC layer)
            out.append(_single_row(mc, index, N, MC_NOISY))
            index += 1
    return _to_array(out)


# --------------------------------------------------------------------------------------------
# §5.3 merge and §5.2 refinement


def _merge(rows: list[list[float]], index: int, label: int | None,
           keep_mc_labels: bool = False) -> None:
    """``MergeLowLevelBehaviors(index, lbl, LBL_FLAG)``: absorb row index+1 into row index.

    ``keep_mc_labels`` is the fixed merge of ``paper-2012`` (E-27, E-30)."""
    x, y = rows[index], rows[index + 1]
    if label is not None:
        x[COL_LABEL] = float(label)
    x[COL_AV2] = y[COL_AV2]
    x[COL_AVG_MAG] = (x[COL_AVG_MAG] + y[COL_AVG_MAG]) / 2
    if keep_mc_labels:
        x[COL_RMS2] = y[COL_RMS2]
    else:
        x[COL_RMS1] = matlab_max(x[COL_RMS1], x[COL_RMS2])
    x[COL_AVG_RMS] = matlab_max(x[COL_AVG_RMS], y[COL_AVG_RMS])
    x[COL_AMP2] = y[COL_AMP2]
    x[COL_AVG_AMP] = matlab_max(x[COL_AVG_AMP], y[COL_AVG_AMP])
    if keep_mc_labels:
        x[COL_MC2] = y[COL_MC2]
    else:
        x[COL_MC1] = x[COL_MC2] = x[COL_LABEL]
    x[COL_T1E] = x[COL_T2E]
    x[COL_T2S] = y[COL_T1S]
    x[COL_T2E] = y[COL_T2E]
    if y[COL_T2E] == x[COL_T1S]:
        x[COL_T1S] = y[COL_T1S]
    if x[COL_T1E] > x[COL_T2E]:
        x[COL_T2E] = x[COL_T1E]
    if x[COL_T2S] < x[COL_T1S]:
        x[COL_T1S] = x[COL_T2S]
    if x[COL_T2E] < y[COL_T1S]:
        x[COL_T1S] = x[COL_T2S]
    x[COL_TAVG] = (x[COL_T1S] + x[COL_T2E]) / 2
    rows[index + 1] = [0.0] * N_COLS


def _r1_durations(x: list[float], y: list[float]) -> tuple[float, float]:
    # mc2 == 6 is the original's "noisy" test ('n' decodes to 6, E-27): use the first half.
    if x[COL_MC2] != 6 and y[COL_MC2] != 6:
        return x[COL_T2E] - x[COL_T1S], y[COL_T2E] - y[COL_T1S]
    if x[COL_MC2] == 6:
        return x[COL_T1E] - x[COL_T1S], y[COL_T2E] - y[COL_T1S]
    return x[COL_T2E] - x[COL_T1S], y[COL_T1E] - y[COL_T1S]


def _r1_time_context_code(rows: list[list[float]], p: BehaviourParams) -> None:
    r = len(rows)
    ratio = p.length_ratio
    index = 0
    while index < r - 2:  # the last pair is never examined
        x, y = rows[index], rows[index + 1]
        if (x[COL_LABEL] != CT and y[COL_LABEL] != CT
                and x[COL_MC2] not in (8, 10) and y[COL_MC2] not in (8, 10)):
            a = ieee_div(abs(y[COL_AVG_AMP]), abs(x[COL_AVG_AMP]))
            if a == 0.0 or a == math.inf:
                raise RefinementHangError(
                    f"refinement R1: amplitude ratio {a} at LLB row {index + 1}; the original "
                    "loops forever here (spec E-26)")
            if a > ratio:
                break
            p1, p2 = _r1_durations(x, y)
            q = ieee_div(p1, p2)
            if q > ratio:
                _merge(rows, index, None)
                index += 2
            elif q < 1 / ratio:
                rows[index], rows[index + 1] = y, x
                _merge(rows, index, None)
                index += 2
            else:
                break
        index += 1


def _r1_time_context_paper(rows: list[list[float]], p: BehaviourParams) -> None:
    """Paper §IV-D: the shorter of two contiguous non-contact LLBs is absorbed into the much
    longer one; every pair is examined, no early exit, 0/Inf ratios skip the pair."""
    ratio = p.length_ratio
    index = 0
    while index < len(rows) - 1:
        x, y = rows[index], rows[index + 1]
        if x[COL_LABEL] in (0, CT) or y[COL_LABEL] in (0, CT):
            index += 1
            continue
        a = ieee_div(abs(y[COL_AVG_AMP]), abs(x[COL_AVG_AMP]))
        if a == 0.0 or a == math.inf or a > ratio:
            index += 1
            continue
        q = ieee_div(x[COL_T2E] - x[COL_T1S], y[COL_T2E] - y[COL_T1S])
        if q > ratio:
            _merge(rows, index, None, p.merge_keeps_mc_labels)
            index += 2
        elif q < 1 / ratio:
            rows[index], rows[index + 1] = y, x
            _merge(rows, index, None, p.merge_keeps_mc_labels)
            index += 2
        else:
            index += 1


def _pairwise(rows: list[list[float]], test, label_of, first=None, second=None,
              keep_mc_labels: bool = False) -> None:
    """A for-loop pass over adjacent pairs (r fixed at the start): merge where ``test``.

    ``first``/``second``: label sets that must both occur for any pair to match (a shortcut
    that skips the loop; it changes no result)."""
    if first is not None:
        present = {r[COL_LABEL] for r in rows}
        if present.isdisjoint(first) or present.isdisjoint(second):
            return
    for index in range(len(rows) - 1):
        x, y = rows[index], rows[index + 1]
        if test(x[COL_LABEL], y[COL_LABEL], x, y):
            _merge(rows, index, label_of(x), keep_mc_labels)


def refine(llbs: np.ndarray, params: BehaviourParams) -> np.ndarray:
    """One call of ``Refinement`` (§5.2): passes R1-R6 on an LLB matrix; returns a new matrix."""
    p = params
    keep = p.merge_keeps_mc_labels
    rows = np.asarray(llbs, dtype=float).reshape(-1, N_COLS).tolist()

    # R1: time-duration context.
    if p.r1_mode == "code":
        _r1_time_context_code(rows, p)
    else:
        _r1_time_context_paper(rows, p)
    rows = _delete_empty_rows(rows)

    # R2: PS/PL in either order -> AL (both tests on the amplitude column, as coded: E-28).
    def r2(a, b, x, y):
        return (((a == PS and b == PL) or (a == PL and b == PS))
                and _similar(x[COL_AVG_AMP], y[COL_AVG_AMP], p.amp_window_ps_pl)
                and _similar(x[mag_col], y[mag_col], p.mag_window_ps_pl))
    mag_col = COL_AVG_MAG if p.r2_magnitude_test else COL_AVG_AMP
    _pairwise(rows, r2, lambda x: AL, (PS,), (PL,), keep)
    rows = _delete_empty_rows(rows)

    # R3: SH/AL pairs whose second amplitude is smaller -> AL.
    def r3(a, b, x, y):
        return a in (SH, AL) and b in (SH, AL) and y[COL_AVG_AMP] < x[COL_AVG_AMP]
    _pairwise(rows, r3, lambda x: AL, (SH, AL), (SH, AL), keep)
    rows = _delete_empty_rows(rows)

    # R4: repeated labels, until a sweep merges nothing.
    while True:
        merged = False
        for index in range(len(rows) - 1):
            a, b = rows[index][COL_LABEL], rows[index + 1][COL_LABEL]
            if a != 0 and a == b:
                _merge(rows, index, None, keep)
                merged = True
        rows = _delete_empty_rows(rows)
        if not merged:
            break

    # R5: AL/SH followed by PS/PL (and, in the paper, the reverse order) -> AL.
    def r5(a, b, x, y):
        order = (a in (AL, SH) and b in (PS, PL)) or (
            p.r5_both_orders and a in (PS, PL) and b in (AL, SH))
        return (order and _similar(x[COL_AVG_AMP], y[COL_AVG_AMP], p.amp_window_align_ps_pl)
                and _similar(x[COL_AVG_MAG], y[COL_AVG_MAG], p.mag_window_align_ps_pl))
    _pairwise(rows, r5, lambda x: AL, (AL, SH), (PS, PL), keep)
    rows = _delete_empty_rows(rows)

    # R6: FX next to PS/PL/AL/SH with similar amplitude and magnitude -> FX (code only).
    if p.r6_enabled:
        moving = (PS, PL, AL, SH)

        def r6(a, b, x, y):
            return (((a in moving and b == FX) or (a == FX and b in moving))
                    and _similar(x[COL_AVG_AMP], y[COL_AVG_AMP], p.amp_window_fix)
                    and _similar(x[COL_AVG_MAG], y[COL_AVG_MAG], p.mag_window_fix))
        _pairwise(rows, r6, lambda x: FX, (FX,), moving, keep)
    rows = _delete_empty_rows(rows)
    return _to_array(rows)


def low_level_behaviours(motcomps: np.ndarray, params: BehaviourParams) -> LLBStages:
    """The whole LLB layer for one axis: composition then ``refinement_cycles`` refinements."""
    stages = LLBStages(pass0=compose(motcomps, params))
    current = stages.pass0
    for k in range(params.refinement_cycles):
        refined = refine(current, params)
        stages.passes.append(refined)
        if np.array_equal(refined, current):
            # a fixed point: refinement is a pure function of the matrix, so every further
            # call returns it unchanged (saves most of the 5 calls)
            stages.passes.extend([refined] * (params.refinement_cycles - k - 1))
            break
        current = refined
    return stages


def llb_label(code: float) -> str:
    """Name of an LLB code (``"FX"`` ... ``"N"``); ``"?"`` for codes outside Appendix B."""
    return LLB_NAMES.get(int(code), "?")
