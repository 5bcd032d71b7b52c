"""High-level behaviours (HLBs) and the rule-based verdict: spec §6.

After the six axes' LLB layers have run, every LLB is assigned to the automaton states its
interval touches (§6.1); a state's HLB is 1 when, for every axis its rule names, at least one
LLB of that state and axis is in the rule's allowed set (§6.2, presence only).  The verdict
is success iff the four states (Approach, Rotation, Snap, Mating) were all reached and all
their HLBs are 1; otherwise the failed state is the first of Rotation, Snap, Mating whose HLB
is 0 or that the state file never reached (§6.3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .behaviours import COL_LABEL, COL_T1E, COL_T1S, COL_T2E, COL_T2S, LLB_CODES, LLB_NAMES
from .profiles import HLBParams

AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
STATES: tuple[str, ...] = ("Approach", "Rotation", "Snap", "Mating")

KeyRule = tuple[tuple[str, tuple[str, ...]], ...]
"""A state's rule: ((axis, allowed LLB names), ...); every listed axis must hold one."""


class HLBStateAssignmentError(RuntimeError):
    """An LLB lies in no state interval before any did (the original errors: spec E-33)."""


@dataclass(frozen=True)
class HLBResult:
    """HLB layer output for one arm.

    ``vector[s]`` is the 0/1 HLB of state ``STATES[s]`` for the ``len(state_times) - 1`` states
    the state vector spans; ``state_llbs[state][axis]`` the LLB names assigned to that state
    (in axis order and LLB order, duplicates kept, like the original's ``stateLbl``).
    """

    vector: tuple[int, ...]
    state_llbs: dict[str, dict[str, list[str]]]
    success: bool
    code_success: bool
    failed_state: str | None

    @property
    def verdict(self) -> str:
        return "success" if self.success else "failure"


def _state_name(s: int) -> str:
    return STATES[s] if s < len(STATES) else f"State{s + 1}"


def assign_to_states(
    llbs: Sequence[np.ndarray], state_times_s: Sequence[float], stale: bool = True
) -> list[list[list[int]]]:
    """§6.1: ``result[s][axis]`` = LLB codes of state s (0-based) on that axis, in order.

    ``stale=True`` reproduces the original, whose lower/upper state indices are not reset
    between LLBs (an LLB in no interval inherits the previous LLB's states, E-33); with
    ``stale=False`` such an LLB belongs to no state.
    """
    sd = [float(t) for t in state_times_s]
    n_states = len(sd) - 1
    spans: list[list[tuple[int, int, int]]] = []  # per axis: (code, lower, upper), 0-based
    lower: int | None = None
    upper: int | None = None
    for axis_llbs in llbs:
        rows = np.asarray(axis_llbs, dtype=float).reshape(-1, 17)
        axis_spans = []
        if len(rows):
            t_last = float(rows[-1, COL_T2E])
        for row in rows:
            times = (row[COL_T1S], row[COL_T1E], row[COL_T2S], row[COL_T2E])
            tmin = min(times)
            tmax = min(max(times), t_last)
            if not stale:
                lower = upper = None
            for st in range(n_states):  # later states overwrite: a boundary goes to the later
                if sd[st] <= tmin <= sd[st + 1]:
                    lower = st
                if sd[st] <= tmax <= sd[st + 1]:
                    upper = st
            if lower is None or upper is None:
                if stale:
                    raise HLBStateAssignmentError(
                        f"LLB [{tmin:g}, {tmax:g}] s lies in no state interval of "
                        f"{[round(t, 6) for t in sd]} (the original stops here: lowerState "
                        "undefined)")
                axis_spans.append((int(row[COL_LABEL]), 1, 0))  # matches no state
                continue
            axis_spans.append((int(row[COL_LABEL]), lower, upper))
        spans.append(axis_spans)
    return [[[code for code, lo, up in axis_spans if lo <= s <= up] for axis_spans in spans]
            for s in range(n_states)]


def _state_passes(rule: KeyRule, per_axis: list[list[int]]) -> bool:
    for axis, allowed in rule:
        codes = {LLB_CODES[name] for name in allowed}
        if not any(code in codes for code in per_axis[AXES.index(axis)]):
            return False
    return True


def high_level_behaviours(
    llbs: Sequence[np.ndarray], state_times_s: Sequence[float], params: HLBParams
) -> HLBResult:
    """§6: HLB vector, per-state LLB lists and verdict from the six axes' final LLB matrices.

    ``llbs`` are the final ``llbehStruc`` matrices in axis order Fx..Mz; ``state_times_s`` is
    the state vector after the reader's end-time adjustment (start times of the states, then
    the end of the task; not necessarily increasing).
    """
    if len(llbs) != len(AXES):
        raise ValueError(f"expected {len(AXES)} LLB matrices (Fx..Mz), got {len(llbs)}")
    per_state = assign_to_states(llbs, state_times_s, params.stale_state_assignment)
    rules = dict(params.key_llbs)
    n_states = len(per_state)
    vector = [0] * n_states
    for s in range(n_states):
        name = _state_name(s)
        if s == 0:
            vector[s] = 1  # Approach: never tested (failure characterisation is off)
        elif name in rules:
            vector[s] = int(_state_passes(rules[name], per_state[s]))
    success = n_states >= len(STATES) and all(vector[: len(STATES)])
    failed = None
    if not success:
        for s in range(1, len(STATES)):
            if s >= n_states or not vector[s]:
                failed = STATES[s]
                break
    state_llbs = {
        _state_name(s): {axis: [LLB_NAMES.get(c, "?") for c in per_state[s][a]]
                         for a, axis in enumerate(AXES)}
        for s in range(n_states)
    }
    return HLBResult(vector=tuple(vector), state_llbs=state_llbs, success=success,
                     code_success=all(vector), failed_state=failed)
