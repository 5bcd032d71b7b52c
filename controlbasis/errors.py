"""Errors raised by controlbasis at construction time (never inside a control step)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class ModelLoadError(ValueError):
    """A URDF file could not be parsed into a kinematic model; the message names the file."""


class UnknownNameError(LookupError):
    """A frame or joint name does not exist; the message lists the closest existing names."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        known = list(known)
        close = difflib.get_close_matches(name, known, n=5, cutoff=0.0)
        self.kind, self.name, self.closest = kind, name, close
        super().__init__(f"unknown {kind} {name!r}; closest names: {', '.join(close) or '(none)'}")

    def __str__(self) -> str:  # LookupError would otherwise quote the message like a KeyError
        return self.args[0]
