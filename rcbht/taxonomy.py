"""The whole RCBHT of one trial: ``analyze(trial) -> Taxonomy`` (spec §1.1 data flow).

For each axis Fx..Mz: primitives (§3) -> motion compositions (§4) -> low-level behaviours
(§5); then, over the six axes, high-level behaviours and the rule verdict (§6).

Public contract (used by the pRCBHT filter, the verifier and the CLI; keep it stable):

* :class:`Taxonomy`: ``trial`` (:class:`rcbht.trial.Trial`), ``profile``
  (:class:`rcbht.profiles.Profile`), ``state_times_s`` (the state vector SD after the
  original's end-time rule, §2.2: state start times, then the end of the task; it may be
  non-monotonic), ``axes`` (dict "Fx".."Mz" in that order -> :class:`AxisTaxonomy`), ``hlb``
  (tuple of 0/1 per state, or None if the HLB layer could not run), ``verdict``
  ("success" | "failure" | None), ``failed_state`` ("Rotation" | "Snap" | "Mating" | None),
  ``state_llbs`` and ``hlb_result`` (details), ``hlb_error`` (why the HLB layer did not run).
* :class:`AxisTaxonomy`: final matrices in the original layouts, float arrays:
  ``primitives`` = ``statData`` m x 7 after clean-up (§3.3: dAvg, dMax, dMin, dStart [s],
  dFinish [s], dGradient [units/s], dLabel 1..10); ``compositions`` = ``motComps`` m x 11
  (§4.5: class 1..7, avg, max, amplitude, glabel1, glabel2, T1S, T1E, T2S, T2E, TAVG [s]);
  ``llbs`` = ``llbehStruc`` m x 17 (§5.4: col 0 LLB code FX=1 CT=2 PS=3 PL=4 AL=5 SH=6 U=7
  N=8, cols 1-9 values, 10-11 mc1/mc2, 12 T1S, 13 T1E, 14 T2S, 15 T2E, 16 TAVG [s]; an LLB
  spans [T1S, T2E] = columns 12 and 15 (spec columns 13 and 16)).  ``raw_primitives`` is the
  pre-clean-up ``statData`` (the Segments file); ``stages`` holds every stage's matrix.
  Label helpers: ``primitive_labels()``, ``composition_labels()``, ``llb_labels()`` and the
  matching ``*_intervals()`` in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import behaviours as beh
from . import compositions as mcl
from . import primitives as prim
from .hlb import AXES, STATES, HLBResult, HLBStateAssignmentError, high_level_behaviours
from .labels import gradient_name, mc_name
from .profiles import Profile, get_profile
from .trial import Trial, trial_state_vector

PRIMITIVE_COLUMNS = ("dAvg", "dMax", "dMin", "dStart", "dFinish", "dGradient", "dLabel")
COMPOSITION_COLUMNS = ("actnClass", "avgVal", "rmsVal", "amplitudeVal", "p1lbl", "p2lbl",
                       "t1Start", "t1End", "t2Start", "t2End", "tAvgIndex")
LLB_COLUMNS = ("llbLabel", "avgMagVal1", "avgMagVal2", "AVG_MAG_VAL", "rmsVal1", "rmsVal2",
               "AVG_RMS_VAL", "ampVal1", "ampVal2", "AVG_AMP_VAL", "mc1", "mc2", "T1S", "T1E",
               "T2S", "T2E", "TAVG_INDEX")


class AnalysisError(RuntimeError):
    """The original cannot process this input (a hazard of spec Appendix E); one line."""


@dataclass(frozen=True)
class AxisTaxonomy:
    """One axis's layers (see the module docstring for the column layouts)."""

    axis: str
    domain: float
    raw_primitives: np.ndarray
    primitives: np.ndarray
    compositions: np.ndarray
    llbs: np.ndarray
    stages: dict[str, dict[str, np.ndarray]] = field(repr=False)

    def primitive_labels(self) -> list[str]:
        return [gradient_name(v) for v in self.primitives[:, 6]]

    def primitive_intervals(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in self.primitives[:, 3:5]]

    def composition_labels(self) -> list[str]:
        return [mc_name(v) for v in self.compositions[:, 0]]

    def composition_intervals(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in self.compositions[:, [6, 9]]]

    def llb_labels(self) -> list[str]:
        return [beh.llb_label(v) for v in self.llbs[:, beh.COL_LABEL]]

    def llb_intervals(self) -> list[tuple[float, float]]:
        return [(float(a), float(b))
                for a, b in self.llbs[:, [beh.COL_T1S, beh.COL_T2E]]]


@dataclass(frozen=True)
class Taxonomy:
    """The RCBHT of one arm of one trial (see the module docstring)."""

    trial: Trial
    profile: Profile
    state_times_s: np.ndarray
    axes: dict[str, AxisTaxonomy]
    hlb_result: HLBResult | None
    hlb_error: str | None = None

    @property
    def hlb(self) -> tuple[int, ...] | None:
        return None if self.hlb_result is None else self.hlb_result.vector

    @property
    def verdict(self) -> str | None:
        return None if self.hlb_result is None else self.hlb_result.verdict

    @property
    def failed_state(self) -> str | None:
        return None if self.hlb_result is None else self.hlb_result.failed_state

    @property
    def state_llbs(self) -> dict[str, dict[str, list[str]]] | None:
        return None if self.hlb_result is None else self.hlb_result.state_llbs

    def state_intervals(self) -> list[tuple[str, float, float]]:
        """(state name, start s, end s) for each state the state vector spans."""
        sd = [float(v) for v in self.state_times_s]
        return [(STATES[s] if s < len(STATES) else f"State{s + 1}", sd[s], sd[s + 1])
                for s in range(len(sd) - 1)]

    def to_json(self) -> dict[str, Any]:
        """Every layer and stage as a plain, JSON-serialisable dict (non-finite -> None)."""
        trial = self.trial
        hr = self.hlb_result
        return {
            "format": "snapsense-rcbht/1",
            "trial": {"name": trial.name, "path": str(trial.path), "arm": trial.arm,
                      "n_samples": trial.n_samples, "period_s": trial.period_s,
                      "t_end_s": trial.t_end_s,
                      "state_file_times_s": [float(v) for v in trial.state_times_s]},
            "profile": self.profile.name,
            "state_vector_s": _floats(self.state_times_s),
            "states": [{"name": n, "start_s": a, "end_s": b}
                       for n, a, b in self.state_intervals()],
            "columns": {"primitives": list(PRIMITIVE_COLUMNS),
                        "compositions": list(COMPOSITION_COLUMNS),
                        "llbs": list(LLB_COLUMNS)},
            "axes": {
                name: {
                    "domain": _finite(ax.domain),
                    "labels": {"primitives": ax.primitive_labels(),
                               "compositions": ax.composition_labels(),
                               "llbs": ax.llb_labels()},
                    "stages": {layer: {stage: _floats(m) for stage, m in stages.items()}
                               for layer, stages in ax.stages.items()},
                }
                for name, ax in self.axes.items()
            },
            "hlb": None if hr is None else {
                "vector": list(hr.vector), "state_llbs": hr.state_llbs,
                "verdict": hr.verdict, "success": hr.success,
                "code_success": hr.code_success, "failed_state": hr.failed_state,
            },
            "hlb_error": self.hlb_error,
        }


def _finite(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _floats(m: np.ndarray) -> list:
    arr = np.asarray(m, dtype=float)
    if np.isfinite(arr).all():
        return arr.tolist()
    if arr.ndim == 1:
        return [_finite(v) for v in arr]
    return [[_finite(v) for v in row] for row in arr]


def _resolve(profile: str | Profile) -> Profile:
    return get_profile(profile) if isinstance(profile, str) else profile


def analyze(trial: Trial, profile: str | Profile = "rcbht-2016") -> Taxonomy:
    """All layers of one trial (one arm).  Raises :class:`AnalysisError` where the original
    would hang or crash inside the layers (E-9 gradient exactly nimp, a zero-duration
    primitive in the MC pairing, E-26 R1 hang); an HLB
    state-assignment failure (E-33) is not raised but reported in ``hlb_error``."""
    prof = _resolve(profile)
    sd = trial_state_vector(trial)
    try:
        prims = prim.segment_axes(trial.time_s, trial.wrench, prof)
    except prim.PrimitiveError as exc:
        raise AnalysisError(f"{trial.path}: primitives: {exc}") from None
    axes: dict[str, AxisTaxonomy] = {}
    for j, pr in enumerate(prims):
        axis = AXES[j]
        try:
            mc_stages = mcl.composition_stages(pr.clean, sd, prof)
        except mcl.CompositionError as exc:
            raise AnalysisError(f"{trial.path}: {axis}: compositions: {exc}") from None
        try:
            llb_stages = beh.low_level_behaviours(mc_stages[-1], prof.behaviours)
        except beh.RefinementHangError as exc:
            raise AnalysisError(f"{trial.path}: {axis}: {exc}") from None
        stages = {
            "segments": {"raw": pr.raw, "merged": pr.merged, "clean": pr.clean},
            "composites": {f"pass{k}": m for k, m in enumerate(mc_stages)},
            "llbs": {"pass0": llb_stages.pass0,
                     **{f"pass{k}": m for k, m in enumerate(llb_stages.passes, 1)}},
        }
        axes[axis] = AxisTaxonomy(axis=axis, domain=pr.domain, raw_primitives=pr.raw,
                                  primitives=pr.clean, compositions=mc_stages[-1],
                                  llbs=llb_stages.final, stages=stages)
    hlb_result, hlb_error = None, None
    try:
        hlb_result = high_level_behaviours([axes[a].llbs for a in AXES], sd, prof.hlb)
    except HLBStateAssignmentError as exc:
        hlb_error = str(exc)
    return Taxonomy(trial=trial, profile=prof, state_times_s=sd, axes=axes,
                    hlb_result=hlb_result, hlb_error=hlb_error)
