"""Per-state, per-axis features of one trial's taxonomy, for the SnapVerifier.

Every feature is computed from one *capped window* of one automaton state: the window of state
s starts at its transition time and ends at the earliest of the next transition time, the end of
the recording and `start + cap_s[s]` (Mating: 2 s by default). Nothing outside the capped windows
is read, so the recording length is not a feature, and the features of a state are final as soon
as its window closes: an online verifier can compute them state by state
(`state_features(...)` for one window, `FeatureExtractor.transform_states(...)` for a prefix).

Inputs are the taxonomy's matrices in the original column layouts (`rcbht.md` §3.3, §4.5, §5.4):
per axis `statData` (m×7), `motComps` (m×11) and `llbehStruc` (m×17), plus the state times. They
can come from `rcbht.taxonomy.analyze` (`matrices_from_taxonomy`) or from the Octave oracle's
dumps (`rcbht.oracle_matrices`), the extractor does not care.

The feature table (name, definition, unit) is `feature_table()`; `docs/features.md` is generated
from it (`python -m rcbht.features --markdown`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
STATES: tuple[str, ...] = ("Approach", "Rotation", "Snap", "Mating")
# llbehStruc column 1 codes (§5.4): FX=1 CT=2 PS=3 PL=4 AL=5 SH=6 U=7 N=8.
LLB_NAMES: tuple[str, ...] = ("FX", "CT", "PS", "PL", "AL", "SH")
# statData dLabel codes (§3.4 / Appendix B): 7 cons, 8 pimp, 9 nimp.
PRIM_CONS, PRIM_PIMP, PRIM_NIMP = 7, 8, 9

DEFAULT_CAPS_S: dict[str, float] = {"Approach": 8.0, "Rotation": 8.0, "Snap": 4.0, "Mating": 2.0}

# statData columns (0-based)
_P_AVG, _P_MAX, _P_MIN, _P_START, _P_END, _P_GRAD, _P_LBL = range(7)
# motComps columns (0-based)
_M_CLASS, _M_AVG, _M_MAX, _M_AMP = 0, 1, 2, 3
_M_START, _M_END = 6, 9
# llbehStruc columns (0-based)
_L_LBL, _L_AVG, _L_AMP = 0, 3, 9
_L_START, _L_END = 12, 15


@dataclass(frozen=True)
class TaxonomyMatrices:
    """One trial's taxonomy output as plain matrices (original column layouts, times in s).

    `primitives[axis]` is statData (m×7), `compositions[axis]` motComps (m×11), `llbs[axis]`
    llbehStruc (m×17); `state_times_s` the state file's transition times (start of Approach,
    Rotation, Snap, Mating[, end of Mating]); `t_end_s` the time of the last wrench sample.
    Force axes are in N, moment axes in N·m (wrench in the sensor/end-effector frame).
    """

    primitives: Mapping[str, np.ndarray]
    compositions: Mapping[str, np.ndarray]
    llbs: Mapping[str, np.ndarray]
    state_times_s: np.ndarray
    t_end_s: float
    name: str = ""


@dataclass(frozen=True)
class StateWindow:
    """The capped window [start_s, end_s] of one automaton state (times in s)."""

    state: str
    reached: bool
    start_s: float
    end_s: float
    complete: bool  # the next transition time lies inside the recording and inside the cap

    @property
    def duration_s(self) -> float:
        return max(self.end_s - self.start_s, 0.0) if self.reached else 0.0


def clean_state_times(state_times_s: Sequence[float], t_end_s: float) -> np.ndarray:
    """State times usable as windows: finite, non-decreasing from the first, inside the recording.

    State files may list nominal times beyond the end of the data (hiro_sim quirk 3) or be
    malformed (real_hiro S-54: two numbers that are not transition times); times after the
    recording ends mark states that were never entered, so they are dropped.
    """
    times = np.asarray(state_times_s, dtype=float).ravel()
    kept: list[float] = []
    for t in times:
        if not math.isfinite(t) or t > t_end_s + 1e-9:
            break
        if kept and t < kept[-1]:
            break
        kept.append(float(t))
    return np.asarray(kept, dtype=float)


def state_windows(
    state_times_s: Sequence[float], t_end_s: float, caps_s: Mapping[str, float] | None = None
) -> list[StateWindow]:
    """The four capped state windows (unreached states get `reached=False`, zero length)."""
    caps = {**DEFAULT_CAPS_S, **(caps_s or {})}
    times = clean_state_times(state_times_s, t_end_s)
    windows: list[StateWindow] = []
    for i, state in enumerate(STATES):
        if i >= len(times):
            windows.append(StateWindow(state, False, math.nan, math.nan, False))
            continue
        start = float(times[i])
        nxt = float(times[i + 1]) if i + 1 < len(times) else math.inf
        cap_end = start + float(caps[state])
        end = min(nxt, cap_end, float(t_end_s))
        complete = nxt <= min(cap_end, float(t_end_s))
        windows.append(StateWindow(state, True, start, end, complete))
    return windows


# ---- the feature table ---------------------------------------------------------------------


@dataclass(frozen=True)
class FeatureSpec:
    """One row of the feature table; `{state}` and `{axis}` expand over STATES and AXES."""

    pattern: str
    definition: str
    unit: str
    group: str  # "state_file", "taxonomy" or "prcbht"


_AXIS_FEATURES: tuple[FeatureSpec, ...] = tuple(
    [
        FeatureSpec(
            f"{{state}}.{{axis}}.llb_share_{name}",
            f"share of the capped window covered by {name} LLBs (llbehStruc [T1S, T2E])",
            "1",
            "taxonomy",
        )
        for name in LLB_NAMES
    ]
    + [
        FeatureSpec("{state}.{axis}.llb_count", "LLBs overlapping the window", "count",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.llb_transitions",
                    "label changes between consecutive LLBs inside the window", "count",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.llb_to_CT", "transitions into CT inside the window", "count",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.llb_to_FX", "transitions into FX inside the window", "count",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.llb_last_is_FX",
                    "1 if the LLB covering the end of the window is FX", "1", "taxonomy"),
        FeatureSpec("{state}.{axis}.ct_count", "CT (contact) LLBs overlapping the window",
                    "count", "taxonomy"),
        FeatureSpec("{state}.{axis}.ct_amp_max",
                    "largest AVG_AMP_VAL of a CT LLB overlapping the window (0 if none)",
                    "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.llb_amp_mean",
                    "overlap-weighted mean AVG_AMP_VAL of the LLBs in the window", "N or N·m",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.mc_count", "motion compositions overlapping the window",
                    "count", "taxonomy"),
        FeatureSpec("{state}.{axis}.mc_amp_max",
                    "largest |amplitudeVal| of an MC overlapping the window", "N or N·m",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.mc_amp_mean",
                    "overlap-weighted mean |amplitudeVal| of the MCs in the window",
                    "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.mc_avg_mean",
                    "overlap-weighted mean avgVal of the MCs in the window", "N or N·m",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.mc_max_abs",
                    "largest |rmsVal| (the MC's max value) in the window", "N or N·m",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_mean",
                    "overlap-weighted mean dAvg of the primitives in the window", "N or N·m",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_max", "largest dMax of a primitive in the window",
                    "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_min", "smallest dMin of a primitive in the window",
                    "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_range", "prim_max − prim_min", "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_grad_absmax",
                    "largest |dGradient| of a primitive in the window", "N/s or N·m/s",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_std",
                    "overlap-weighted standard deviation of dAvg over the primitives in the"
                    " window", "N or N·m", "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_grad_absmean",
                    "overlap-weighted mean |dGradient| of the primitives in the window",
                    "N/s or N·m/s", "taxonomy"),
        FeatureSpec("{state}.{axis}.prim_cons_share",
                    "share of the window covered by constant (cons) primitives", "1",
                    "taxonomy"),
        FeatureSpec("{state}.{axis}.pimp_count",
                    "positive impulse primitives (pimp) in the window", "count", "taxonomy"),
        FeatureSpec("{state}.{axis}.nimp_count",
                    "negative impulse primitives (nimp) in the window", "count", "taxonomy"),
        FeatureSpec("{state}.{axis}.imp_mag_max",
                    "largest dMax − dMin of a pimp/nimp primitive in the window (0 if none)",
                    "N or N·m", "taxonomy"),
    ]
)

_STATE_FEATURES: tuple[FeatureSpec, ...] = (
    FeatureSpec("{state}.reached", "1 if the state file enters the state inside the recording",
                "1", "state_file"),
    FeatureSpec("{state}.window_s",
                "length of the capped window (0 if unreached; at most the state's cap)", "s",
                "state_file"),
    FeatureSpec("{state}.complete",
                "1 if the next transition time falls inside the capped window", "1",
                "state_file"),
)

_TRIAL_FEATURES: tuple[FeatureSpec, ...] = (
    FeatureSpec("states_reached", "number of states entered (0-4)", "count", "state_file"),
)

PRCBHT_STATE_FEATURES: tuple[FeatureSpec, ...] = (
    FeatureSpec("{state}.prcbht_belief",
                "the pRCBHT's success belief of the state: its SVL statistic of the HLB belief"
                " over the state's transitional window (Rotation, Snap, Mating; 0 if unreached);"
                " out-of-fold for training trials", "1", "prcbht"),
    FeatureSpec("{state}.prcbht_svl_pass",
                "1 if that belief reaches the pRCBHT's SVL threshold of the state", "1",
                "prcbht"),
)


def feature_table(include_prcbht: bool = True) -> list[FeatureSpec]:
    """The documented feature patterns, in the order the feature vector uses."""
    table = list(_TRIAL_FEATURES) + list(_STATE_FEATURES) + list(_AXIS_FEATURES)
    if include_prcbht:
        table += list(PRCBHT_STATE_FEATURES)
    return table


def feature_names(include_prcbht: bool = False) -> list[str]:
    """Every expanded feature name, in vector order."""
    return list(_feature_names(include_prcbht))


@lru_cache(maxsize=2)
def _feature_names(include_prcbht: bool) -> tuple[str, ...]:
    names = [spec.pattern for spec in _TRIAL_FEATURES]
    for state in STATES:
        names += [spec.pattern.format(state=state) for spec in _STATE_FEATURES]
        for axis in AXES:
            names += [spec.pattern.format(state=state, axis=axis) for spec in _AXIS_FEATURES]
    if include_prcbht:
        for state in STATES[1:]:
            names += [spec.pattern.format(state=state) for spec in PRCBHT_STATE_FEATURES]
    return tuple(names)


def feature_group(name: str) -> str:
    """'state_file', 'taxonomy' or 'prcbht' for an expanded feature name."""
    if ".prcbht_" in name:
        return "prcbht"
    if name == "states_reached" or name.count(".") == 1:
        return "state_file"
    return "taxonomy"


def feature_state(name: str) -> str | None:
    """The automaton state a feature belongs to (None for trial-level features)."""
    head = name.split(".", 1)[0]
    return head if head in STATES else None


def feature_table_markdown() -> str:
    """`docs/features.md`: one table, name / definition / unit / group."""
    lines = [
        "# SnapVerifier features (issue 13)",
        "",
        "Generated by `python -m rcbht.features --markdown` from `rcbht/features.py`; do not edit"
        " by hand.",
        "",
        "Every feature is computed inside one **capped window** per automaton state: the window"
        " of a state runs from its transition time to the earliest of the next transition time,"
        " the end of the recording and the state's cap after its start (defaults: "
        + ", ".join(f"{s} {c:g} s" for s, c in DEFAULT_CAPS_S.items())
        + "). Nothing after a window's end is read, so the recording length is not a feature,"
        " and each state's features are final when its window closes (online use)."
        " `{state}` expands over " + ", ".join(STATES) + "; `{axis}` over "
        + ", ".join(AXES) + " (wrench in the end-effector frame; forces N, moments N·m)."
        " Unreached states give 0 for every feature. Group `state_file` is what the leak"
        " control \"without state-file features\" drops; group `prcbht` is optional"
        " (pRCBHT beliefs, only when the verifier is built with a pRCBHT model).",
        "",
        "| name | definition | unit | group |",
        "|---|---|---|---|",
    ]
    for spec in feature_table():
        lines.append(f"| `{spec.pattern}` | {spec.definition} | {spec.unit} | {spec.group} |")
    lines.append("")
    return "\n".join(lines)


# ---- computation ---------------------------------------------------------------------------


def _overlap(starts: np.ndarray, ends: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.clip(np.minimum(ends, hi) - np.maximum(starts, lo), 0.0, None)


def _in_window(starts: np.ndarray, ends: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Intervals that intersect [lo, hi] (a zero-length interval inside counts)."""
    return (ends >= lo) & (starts <= hi) & ~((ends == lo) & (starts < lo))


def _weighted_mean(values: np.ndarray, weights: np.ndarray) -> float:
    total = float(weights.sum())
    if total > 0:
        return float((values * weights).sum() / total)
    return float(values.mean()) if values.size else 0.0


def _weighted_std(values: np.ndarray, weights: np.ndarray) -> float:
    mean = _weighted_mean(values, weights)
    return math.sqrt(max(_weighted_mean((values - mean) ** 2, weights), 0.0))


def axis_window_features(
    primitives: np.ndarray, compositions: np.ndarray, llbs: np.ndarray, lo: float, hi: float
) -> list[float]:
    """The per-axis features of one window [lo, hi] s, in `_AXIS_FEATURES` order."""
    length = hi - lo
    out: list[float] = []
    # LLBs
    llbs = np.asarray(llbs, dtype=float).reshape(-1, 17)
    ls, le = llbs[:, _L_START], llbs[:, _L_END]
    sel = _in_window(ls, le, lo, hi)
    lab = llbs[sel, _L_LBL].astype(int)
    ov = _overlap(ls[sel], le[sel], lo, hi)
    shares = np.bincount(np.clip(lab, 0, 9), weights=ov, minlength=10)[1:7]
    out += (shares / length).tolist() if length > 0 else [0.0] * 6
    changes = lab[1:] != lab[:-1] if lab.size > 1 else np.zeros(0, dtype=bool)
    out.append(float(lab.size))
    out.append(float(changes.sum()))
    out.append(float((changes & (lab[1:] == 2)).sum()) if lab.size > 1 else 0.0)
    out.append(float((changes & (lab[1:] == 1)).sum()) if lab.size > 1 else 0.0)
    out.append(1.0 if lab.size and lab[-1] == 1 else 0.0)
    ct = lab == 2
    amp = np.abs(llbs[sel, _L_AMP])
    out.append(float(ct.sum()))
    out.append(float(amp[ct].max()) if ct.any() else 0.0)
    out.append(_weighted_mean(amp, ov) if lab.size else 0.0)
    # motion compositions
    mcs = np.asarray(compositions, dtype=float).reshape(-1, 11)
    ms, me = mcs[:, _M_START], mcs[:, _M_END]
    sel = _in_window(ms, me, lo, hi)
    ov = _overlap(ms[sel], me[sel], lo, hi)
    mamp = np.abs(mcs[sel, _M_AMP])
    out.append(float(sel.sum()))
    out.append(float(mamp.max()) if mamp.size else 0.0)
    out.append(_weighted_mean(mamp, ov) if mamp.size else 0.0)
    out.append(_weighted_mean(mcs[sel, _M_AVG], ov) if mamp.size else 0.0)
    out.append(float(np.abs(mcs[sel, _M_MAX]).max()) if mamp.size else 0.0)
    # primitives
    prim = np.asarray(primitives, dtype=float).reshape(-1, 7)
    ps, pe = prim[:, _P_START], prim[:, _P_END]
    sel = _in_window(ps, pe, lo, hi)
    p = prim[sel]
    ov = _overlap(ps[sel], pe[sel], lo, hi)
    if p.shape[0]:
        pmax, pmin = float(p[:, _P_MAX].max()), float(p[:, _P_MIN].min())
        lbl = p[:, _P_LBL].astype(int)
        imp = (lbl == PRIM_PIMP) | (lbl == PRIM_NIMP)
        out += [
            _weighted_mean(p[:, _P_AVG], ov),
            pmax,
            pmin,
            pmax - pmin,
            float(np.abs(p[:, _P_GRAD]).max()),
            _weighted_std(p[:, _P_AVG], ov),
            _weighted_mean(np.abs(p[:, _P_GRAD]), ov),
            float(ov[lbl == PRIM_CONS].sum() / length) if length > 0 else 0.0,
            float((lbl == PRIM_PIMP).sum()),
            float((lbl == PRIM_NIMP).sum()),
            float((p[imp, _P_MAX] - p[imp, _P_MIN]).max()) if imp.any() else 0.0,
        ]
    else:
        out += [0.0] * 11
    return out


N_AXIS_FEATURES = len(_AXIS_FEATURES)


def state_features(window: StateWindow, matrices: TaxonomyMatrices) -> list[float]:
    """All features of one state's window: the state-file ones, then per axis (Fx..Mz).

    Uses only the matrix rows that intersect the window, so it can run as soon as the window
    has closed.
    """
    if not window.reached:
        return [0.0] * (len(_STATE_FEATURES) + N_AXIS_FEATURES * len(AXES))
    out = [1.0, window.duration_s, 1.0 if window.complete else 0.0]
    for axis in AXES:
        out += axis_window_features(
            matrices.primitives[axis],
            matrices.compositions[axis],
            matrices.llbs[axis],
            window.start_s,
            window.end_s,
        )
    return out


@dataclass(frozen=True)
class FeatureExtractor:
    """Turns taxonomy matrices into the verifier's feature vector (see `feature_names`).

    `caps_s` overrides the per-state window caps (seconds after the state's start).
    """

    caps_s: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_CAPS_S))

    def windows(self, matrices: TaxonomyMatrices) -> list[StateWindow]:
        return state_windows(matrices.state_times_s, matrices.t_end_s, self.caps_s)

    def transform_states(
        self, matrices: TaxonomyMatrices, n_states: int = len(STATES)
    ) -> np.ndarray:
        """Feature vector using only the first `n_states` windows (later ones read as unreached).

        This is what an online verifier knows once state `n_states` has closed.
        """
        windows = self.windows(matrices)
        reached = sum(1 for w in windows[:n_states] if w.reached)
        vec = [float(reached)]
        for i, window in enumerate(windows):
            if i >= n_states:
                window = StateWindow(window.state, False, math.nan, math.nan, False)
            vec += state_features(window, matrices)
        return np.asarray(vec, dtype=float)

    def transform_prefixes(
        self, matrices: TaxonomyMatrices, ns: Sequence[int] = (2, 3, 4)
    ) -> dict[int, np.ndarray]:
        """`transform_states(matrices, n)` for several n, computing each window once."""
        windows = self.windows(matrices)
        per_state = [state_features(w, matrices) for w in windows]
        width = len(per_state[0])
        out = {}
        for n in ns:
            reached = sum(1 for w in windows[:n] if w.reached)
            vec = [float(reached)]
            for i, feats in enumerate(per_state):
                vec += feats if i < n else [0.0] * width
            out[n] = np.asarray(vec, dtype=float)
        return out

    def transform_one(self, matrices: TaxonomyMatrices) -> np.ndarray:
        return self.transform_states(matrices, len(STATES))

    def cut_time_s(self, matrices: TaxonomyMatrices) -> float:
        """Time after which no window reads anything (end of the last capped window)."""
        ends = [w.end_s for w in self.windows(matrices) if w.reached]
        return max(ends) if ends else float(matrices.t_end_s)


def matrices_from_taxonomy(taxonomy, state_times_s, t_end_s: float, name: str = "") -> (
    TaxonomyMatrices
):
    """Adapter for `rcbht.taxonomy.analyze(...)` output (`taxonomy.axes[axis].primitives` ...)."""
    return TaxonomyMatrices(
        primitives={a: np.asarray(taxonomy.axes[a].primitives, float) for a in AXES},
        compositions={a: np.asarray(taxonomy.axes[a].compositions, float) for a in AXES},
        llbs={a: np.asarray(taxonomy.axes[a].llbs, float) for a in AXES},
        state_times_s=np.asarray(state_times_s, float),
        t_end_s=float(t_end_s),
        name=name,
    )


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m rcbht.features")
    parser.add_argument("--markdown", action="store_true", help="print docs/features.md")
    args = parser.parse_args(argv)
    if args.markdown:
        print(feature_table_markdown(), end="")
    else:
        for name in feature_names(include_prcbht=True):
            print(name)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
