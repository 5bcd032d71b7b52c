"""Writers for the original's output files (spec Appendix A) and the JSON of all layers.

Each ``format_*`` function returns the exact text the original writes (byte for byte, given
the same matrix).  Sections: A.1/A.2 primitives and compositions, A.3/A.4 behaviours.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_MC_LETTERS = {1: "a", 2: "i", 3: "d", 4: "k", 5: "pc", 6: "nc", 7: "c", 8: "u", 9: "n"}
_LLB_LETTERS = {1: "FX", 2: "CT", 3: "PS", 4: "PL", 5: "AL", 6: "SH", 7: "U", 8: "N"}


def _mc_letter(code: float) -> str:
    """``actionInt2actionLbl``: MC class code -> letters; any other value prints ``z``."""
    return _MC_LETTERS.get(int(code), "z") if float(code).is_integer() else "z"


# ------------------------------------------------------------------------------------------
# A.3 llBehaviors, A.4 hlBehaviors

_LLB_FIELDS = (
    ("averageVal1   ", 1), ("averageVal2   ", 2), ("AVG_MAG_VAL   ", 3),
    ("rmsVal1       ", 4), ("rmsVal2       ", 5), ("AVG_RMS_Val   ", 6),
    ("amplitudeVal1 ", 7), ("amplitudeVal2 ", 8), ("AVG_AMP_VAL   ", 9),
)
_LLB_TIMES = (("t1Start       ", 12), ("t1End         ", 13), ("t2Start       ", 14),
              ("t2End         ", 15), ("tAvgIndex     ", 16))


def format_llbehaviors(llbs: np.ndarray) -> str:
    """``llBehaviors_<Axis>.txt`` (Appendix A.3) for a final ``llbehStruc`` (m x 17)."""
    parts: list[str] = []
    for i, row in enumerate(np.asarray(llbs, dtype=float).reshape(-1, 17).tolist(), 1):
        lines = [f"Iteration     : {i}", f"CompLabel     : {_LLB_LETTERS.get(int(row[0]), '')}"]
        lines += [f"{name}: {row[col]:.5f}" for name, col in _LLB_FIELDS]
        lines += [f"Label 1       : {_mc_letter(row[10])}",
                  f"Label 2       : {_mc_letter(row[11])}"]
        lines += [f"{name}: {row[col]:.5f}" for name, col in _LLB_TIMES]
        parts.append("\n".join(lines) + "\n\n")
    return "".join(parts)


def format_hlbehaviors(vector: Sequence[int]) -> str:
    """``hlBehaviors.txt`` (Appendix A.4): ``%d\\t`` per state, no newline; empty for >= 5."""
    if len(vector) >= 5:
        return ""
    return "".join(f"{int(v)}\t" for v in vector)
