"""Transition predicates over sensed signals and time.

A predicate is a small immutable object: ``predicate(signals) -> bool`` plus a readable
``describe()``. Signals are referenced by name so that a strategy reads like the paper:

>>> from pivot.predicates import wrench, time_in_state
>>> to_rotation = wrench("Fx", frame="S") > 9.0            # Fx > 9 N in the sensor frame
>>> to_snap = wrench("My", frame="S") > 0.60                # My > 0.60 N m
>>> settled = time_in_state() >= 1.0                        # a timeout / settle time

Predicates combine with ``&``, ``|`` and ``~``. A single sample decides (no persistence),
like the original (pivot.md §6); :func:`held_for` adds persistence where a strategy wants it.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

WRENCH_AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
WRENCH_FRAMES = ("S", "W")  # S = sensor (wrist-roll link) frame, W = world frame

_OPS: dict[str, Callable[[float, float], bool]] = {
    ">": operator.gt,
    ">=": operator.ge,
    "<": operator.lt,
    "<=": operator.le,
}


@dataclass(frozen=True)
class Signals:
    """What the automaton can sense on one control cycle.

    Attributes:
        t: controller time since the trial started, s (0.005 s per cycle).
        t_state: time since the current state was entered, s.
        wrench_S: filtered wrench (Fx, Fy, Fz, Mx, My, Mz) in the sensor frame S, N and N m,
            moments about the wrist-roll origin; the environment's wrench on the robot.
        wrench_W: the same wrench with its axes rotated into the world frame W.
        q: commanded arm joint angles, rad, in effector order.
        values: further named scalars (e.g. ``"pitch_W"``, ``"tcp_z_W"``, ``"dFz_W_dt"``).
    """

    t: float
    t_state: float
    wrench_S: np.ndarray
    wrench_W: np.ndarray
    q: np.ndarray
    values: Mapping[str, float] = field(default_factory=dict)


class Predicate:
    """Base class: a boolean function of :class:`Signals` with a readable description."""

    def __call__(self, s: Signals) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self) -> None:
        """Forget internal memory (only stateful predicates such as :func:`held_for`)."""

    def __and__(self, other: Predicate) -> Predicate:
        return AllOf((self, other))

    def __or__(self, other: Predicate) -> Predicate:
        return AnyOf((self, other))

    def __invert__(self) -> Predicate:
        return Not(self)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.describe()}>"


@dataclass(frozen=True, repr=False)
class Compare(Predicate):
    """``signal op threshold`` for one scalar signal."""

    signal: SignalRef
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in _OPS:
            raise ValueError(f"op: unknown comparison {self.op!r}; use one of {sorted(_OPS)}")
        if not math.isfinite(self.threshold):
            raise ValueError(f"threshold: must be finite, got {self.threshold!r}")

    def __call__(self, s: Signals) -> bool:
        v = self.signal.value(s)
        # NaN never satisfies a comparison: a broken sensor must not trigger a transition.
        return bool(math.isfinite(v) and _OPS[self.op](v, self.threshold))

    def describe(self) -> str:
        unit = f" {self.signal.unit}" if self.signal.unit else ""
        return f"{self.signal.name} {self.op} {self.threshold:g}{unit}"


@dataclass(frozen=True, repr=False)
class AllOf(Predicate):
    parts: tuple[Predicate, ...]

    def __call__(self, s: Signals) -> bool:
        # Evaluate every part (no short-circuit) so stateful parts keep counting.
        results = [p(s) for p in self.parts]
        return all(results)

    def describe(self) -> str:
        return " and ".join(f"({p.describe()})" for p in self.parts)

    def reset(self) -> None:
        for p in self.parts:
            p.reset()


@dataclass(frozen=True, repr=False)
class AnyOf(Predicate):
    parts: tuple[Predicate, ...]

    def __call__(self, s: Signals) -> bool:
        results = [p(s) for p in self.parts]
        return any(results)

    def describe(self) -> str:
        return " or ".join(f"({p.describe()})" for p in self.parts)

    def reset(self) -> None:
        for p in self.parts:
            p.reset()


@dataclass(frozen=True, repr=False)
class Not(Predicate):
    part: Predicate

    def __call__(self, s: Signals) -> bool:
        return not self.part(s)

    def describe(self) -> str:
        return f"not ({self.part.describe()})"

    def reset(self) -> None:
        self.part.reset()


@dataclass(frozen=True, repr=False)
class Always(Predicate):
    def __call__(self, s: Signals) -> bool:
        return True

    def describe(self) -> str:
        return "always"


class HeldFor(Predicate):
    """True once ``inner`` has been true on ``n_cycles`` consecutive cycles."""

    def __init__(self, inner: Predicate, n_cycles: int):
        if n_cycles < 1:
            raise ValueError(f"n_cycles: must be >= 1, got {n_cycles}")
        self.inner = inner
        self.n_cycles = int(n_cycles)
        self._count = 0

    def __call__(self, s: Signals) -> bool:
        self._count = self._count + 1 if self.inner(s) else 0
        return self._count >= self.n_cycles

    def describe(self) -> str:
        return f"({self.inner.describe()}) for {self.n_cycles} cycles"

    def reset(self) -> None:
        self._count = 0
        self.inner.reset()


def held_for(inner: Predicate, n_cycles: int) -> Predicate:
    """Persistence: ``inner`` true on ``n_cycles`` consecutive control cycles."""
    return HeldFor(inner, n_cycles)


# --------------------------------------------------------------------------------------------
# Signal references


@dataclass(frozen=True)
class SignalRef:
    """A named scalar read from :class:`Signals`; comparison operators build predicates."""

    name: str
    getter: Callable[[Signals], float]
    unit: str = ""

    def value(self, s: Signals) -> float:
        return float(self.getter(s))

    def __gt__(self, threshold: float) -> Predicate:  # type: ignore[override]
        return Compare(self, ">", float(threshold))

    def __ge__(self, threshold: float) -> Predicate:  # type: ignore[override]
        return Compare(self, ">=", float(threshold))

    def __lt__(self, threshold: float) -> Predicate:  # type: ignore[override]
        return Compare(self, "<", float(threshold))

    def __le__(self, threshold: float) -> Predicate:  # type: ignore[override]
        return Compare(self, "<=", float(threshold))

    def __hash__(self) -> int:
        return hash(self.name)


def wrench(axis: str, frame: str = "S") -> SignalRef:
    """One wrench axis (``"Fx"`` … ``"Mz"``) in frame ``"S"`` (sensor) or ``"W"`` (world)."""
    if axis not in WRENCH_AXES:
        raise ValueError(f"axis: unknown wrench axis {axis!r}; use one of {WRENCH_AXES}")
    if frame not in WRENCH_FRAMES:
        raise ValueError(f"frame: unknown wrench frame {frame!r}; use one of {WRENCH_FRAMES}")
    i = WRENCH_AXES.index(axis)
    unit = "N" if axis.startswith("F") else "N m"
    if frame == "S":
        return SignalRef(f"{axis}_S", lambda s: s.wrench_S[i], unit)
    return SignalRef(f"{axis}_W", lambda s: s.wrench_W[i], unit)


def force_norm(frame: str = "S") -> SignalRef:
    """Euclidean norm of the force part of the wrench (frame-independent value), N."""
    if frame not in WRENCH_FRAMES:
        raise ValueError(f"frame: unknown wrench frame {frame!r}; use one of {WRENCH_FRAMES}")
    attr = "wrench_S" if frame == "S" else "wrench_W"
    return SignalRef("|F|", lambda s: float(np.linalg.norm(getattr(s, attr)[:3])), "N")


def joint(index: int, name: str | None = None) -> SignalRef:
    """Commanded joint angle ``q[index]`` (rad), e.g. ``joint(4, "q4") < 0.4455``."""
    if index < 0:
        raise ValueError(f"index: joint index must be >= 0, got {index}")
    return SignalRef(name or f"q{index}", lambda s: s.q[index], "rad")


def time() -> SignalRef:
    """Controller time since the trial started, s."""
    return SignalRef("t", lambda s: s.t, "s")


def time_in_attempt() -> SignalRef:
    """Time since the current attempt started (the latest entry into the automaton's initial
    state; signal ``t_attempt_s``), s; the trial time when the signals do not carry it."""
    return SignalRef("t_attempt", lambda s: s.values.get("t_attempt_s", s.t), "s")


def time_in_state() -> SignalRef:
    """Time since the current state was entered, s (use for timeouts and settle times)."""
    return SignalRef("t_state", lambda s: s.t_state, "s")


def value(name: str, unit: str = "") -> SignalRef:
    """A named scalar from ``Signals.values``; NaN (never true) when absent."""
    return SignalRef(name, lambda s: s.values.get(name, math.nan), unit)


def always() -> Predicate:
    return Always()
