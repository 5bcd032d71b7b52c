"""MATLAB/IEEE arithmetic on plain Python floats, as the original's code computes it.

Shared by the primitive, composition and behaviour layers, whose scalar loops must give the
original's numbers bit for bit (spec §3): Python raises on ``x / 0`` and its ``max`` is not
MATLAB's about NaN.
"""

from __future__ import annotations

import math


def ieee_div(a: float, b: float) -> float:
    """IEEE division as MATLAB does it (x/0 = ±Inf, 0/0 = NaN) without ZeroDivisionError."""
    if b != 0.0:
        return a / b
    if a == 0.0 or math.isnan(a):
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def matlab_max(a: float, b: float) -> float:
    """MATLAB ``max(a, b)``: NaN is ignored; on ties the first argument is kept."""
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b
