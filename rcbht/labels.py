"""Integer label codes of the original (spec Appendix B), as used in its matrices and files."""

from __future__ import annotations

GRADIENT_LABELS: tuple[str, ...] = (
    "bpos", "mpos", "spos", "bneg", "mneg", "sneg", "cons", "pimp", "nimp", "none",
)
"""Primitive (gradient) labels; code = index + 1 (1 bpos ... 10 none)."""
BPOS, MPOS, SPOS, BNEG, MNEG, SNEG, CONS, PIMP, NIMP, NONE = range(1, 11)
POSITIVE = frozenset((BPOS, MPOS, SPOS))
NEGATIVE = frozenset((BNEG, MNEG, SNEG))

MC_LABELS: tuple[str, ...] = ("a", "i", "d", "k", "pc", "nc", "c", "u", "n", "z")
"""Motion-composition classes; code = index + 1 (1 a ... 9 n noisy, 10 z none)."""
MC_A, MC_I, MC_D, MC_K, MC_PC, MC_NC, MC_C, MC_U, MC_N, MC_Z = range(1, 11)
CONTACTS = frozenset((MC_PC, MC_NC, MC_C))


def gradient_name(code: float) -> str:
    """Name of a gradient label code (as the original prints it)."""
    c = int(code)
    return GRADIENT_LABELS[c - 1] if 1 <= c <= 10 else "none"


def mc_name(code: float) -> str:
    """Name of a motion-composition class code; any unknown code prints ``z``."""
    c = int(code)
    return MC_LABELS[c - 1] if 1 <= c <= 9 else "z"
