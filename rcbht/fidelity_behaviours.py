"""Fidelity rows of the behaviour layers (LLB, HLB) for :mod:`rcbht.fidelity`.

Imported by ``rcbht.fidelity.main`` (``_load_layer_checks``); registers:

* ``rcbht_octave``: LLB labels over time (target 99 %), LLB matrices stage by stage and end to
  end, ``llBehaviors`` files byte for byte, the HLB vector (target 99 % of trials) and the
  ``hlBehaviors`` files;
* ``rcbht_original`` (the authors' published files): LLB labels over time, for us and (as
  the reference) for the Octave oracle's own ``llBehaviors`` files measured the same way, and
  the HLB vector (target 86.9 %, 139/160, ``rcbht_octave.md`` table (a)).

The target of our LLB row against the published files is the original's own agreement: the
Octave oracle's files give 79.47 % with this measure (1 ms raster, later records override,
share of the time covered by either).  ``rcbht_octave.md`` quotes 80.7 % for the same
comparison; the difference is its REAL_HIRO_ONE_SA_ERROR_CHARAC figure (78.7 % there, 57.0 %
here for the oracle's own files; every other publication batch agrees to 0.1 %).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rcbht import behaviours as beh
from rcbht.fidelity import (
    LayerCheck,
    Score,
    TrialContext,
    _same,
    duration_agreement,
    parse_blocks,
    register,
    stage,
)
from rcbht.hlb import (
    HLBResult,
    HLBStateAssignmentError,
    assign_to_states,
    high_level_behaviours,
)
from rcbht.profiles import AXES
from rcbht.writers import format_hlbehaviors, format_llbehaviors

ORIGINAL_LLB_TARGET = 0.7947  # the Octave oracle's own files vs published (module docstring)
ORIGINAL_HLB_TARGET = 0.869  # rcbht_octave.md (a): 139/160 HLB vectors equal


def _llb_stages(ctx: TrialContext) -> list[beh.LLBStages]:
    return ctx.get("llbs", lambda: [  # type: ignore[return-value]
        beh.low_level_behaviours(c.final, ctx.profile.behaviours) for c in ctx.compositions])


def _hlb(ctx: TrialContext) -> HLBResult | None:
    def compute() -> HLBResult | None:
        try:
            return high_level_behaviours([s.final for s in _llb_stages(ctx)],
                                         ctx.state_vector, ctx.profile.hlb)
        except HLBStateAssignmentError:
            return None
    return ctx.get("hlb", compute)  # type: ignore[return-value]


def _records(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return m[:, beh.COL_LABEL], m[:, beh.COL_T1S], m[:, beh.COL_T2E]


def _final_pass(ctx: TrialContext) -> str:
    return f"pass{ctx.profile.behaviours.refinement_cycles}"


# ------------------------------------------------------------------------------ octave


def _score_llb_duration(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("llbs")
    agree = total = 0
    notes = []
    for j, axis in enumerate(AXES):
        a, t = duration_agreement(_records(_llb_stages(ctx)[j].final),
                                  _records(stage(ref, axis, _final_pass(ctx), 17)))
        agree += a
        total += t
        if a != t:
            notes.append(f"{ctx.trial_dir.name} {axis}: LLB labels agree on {a}/{t} ms")
    return Score(agree, total, notes)


def _score_llb_stages(ctx: TrialContext) -> Score:
    """Each LLB stage fed with the oracle's own input matrix of that stage."""
    ref = ctx.oracle_stages("llbs")
    mcs = ctx.oracle_stages("composites")
    p = ctx.profile.behaviours
    n_mc = ctx.profile.compositions.cleanup_cycles
    good = 0
    notes = []
    for axis in AXES:
        failed = []
        if not _same(beh.compose(stage(mcs, axis, f"pass{n_mc}", 11), p),
                     stage(ref, axis, "pass0", 17)):
            failed.append("pass0")
        for k in range(1, p.refinement_cycles + 1):
            if not _same(beh.refine(stage(ref, axis, f"pass{k - 1}", 17), p),
                         stage(ref, axis, f"pass{k}", 17)):
                failed.append(f"pass{k}")
        good += not failed
        if failed:
            notes.append(f"{ctx.trial_dir.name} {axis}: LLB stage(s) {', '.join(failed)} differ")
    return Score(good, len(AXES), notes)


def _score_llb_e2e(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("llbs")
    good = 0
    notes = []
    for j, axis in enumerate(AXES):
        st = _llb_stages(ctx)[j]
        ok = _same(st.pass0, stage(ref, axis, "pass0", 17)) and all(
            _same(m, stage(ref, axis, f"pass{k}", 17)) for k, m in enumerate(st.passes, 1))
        good += ok
        if not ok:
            notes.append(f"{ctx.trial_dir.name} {axis}: LLB matrices differ end to end")
    return Score(good, len(AXES), notes)


def _score_llb_files(ctx: TrialContext) -> Score:
    folder = ctx.trial_dir / "rcbht_octave" / "llBehaviors"
    good = 0
    notes = []
    for j, axis in enumerate(AXES):
        ok = format_llbehaviors(_llb_stages(ctx)[j].final) == (
            folder / f"llBehaviors_{axis}.txt").read_text()
        good += ok
        if not ok:
            notes.append(f"{ctx.trial_dir.name} {axis}: llBehaviors file differs")
    return Score(good, len(AXES), notes)


def _octave_hlb(ctx: TrialContext) -> tuple[int, ...] | None:
    path = ctx.trial_dir / "rcbht_octave" / "full_precision" / "hlb.csv"
    if not path.is_file():
        return None
    return tuple(int(v) for v in path.read_text().splitlines()[1].split(","))


def _score_hlb_octave(ctx: TrialContext) -> Score:
    ref = _octave_hlb(ctx)
    res = _hlb(ctx)
    ours = None if res is None else res.vector
    if ours == ref:
        return Score(1.0, 1.0)
    return Score(0.0, 1.0, [f"{ctx.trial_dir.name}: HLB {ours} vs {ref}"])


def _score_hlb_state_lists(ctx: TrialContext) -> Score:
    """The LLB labels assigned to each state (``hlb_statelbl.csv``), as lists per state/axis."""
    path = ctx.trial_dir / "rcbht_octave" / "full_precision" / "hlb_statelbl.csv"
    ref: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for line in path.read_text().splitlines()[1:]:
        s, a, slot, code = (int(v) for v in line.split(","))
        ref.setdefault((s - 1, a - 1), []).append((slot, code))
    theirs = {k: [c for _, c in sorted(v)] for k, v in ref.items()}
    per_state = assign_to_states([st.final for st in _llb_stages(ctx)], ctx.state_vector,
                                 ctx.profile.hlb.stale_state_assignment)
    ours = {(s, a): codes for s, axes in enumerate(per_state)
            for a, codes in enumerate(axes) if codes}
    ok = ours == theirs
    return Score(float(ok), 1.0, [] if ok else [f"{ctx.trial_dir.name}: state LLB lists differ"])


def _score_hlb_file(ctx: TrialContext) -> Score:
    res = _hlb(ctx)
    path = ctx.trial_dir / "rcbht_octave" / "hlBehaviors" / "hlBehaviors.txt"
    ok = res is not None and path.is_file() and format_hlbehaviors(res.vector) == path.read_text()
    return Score(float(ok), 1.0, [] if ok else [f"{ctx.trial_dir.name}: hlBehaviors differs"])


# ---------------------------------------------------------------------------- original


def _published_llbs(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(codes, t1Start, t2End) of a published ``llBehaviors_<Axis>.txt``; labels that are no
    LLB (some 2016-08 files hold MC labels) get code -1, which never agrees."""
    blocks = parse_blocks(path.read_text(errors="replace"))
    codes, starts, ends = [], [], []
    for b in blocks:
        try:
            starts.append(float(b["t1Start"]))
            ends.append(float(b["t2End"]))
        except (KeyError, ValueError):
            continue
        codes.append(beh.LLB_CODES.get(b.get("CompLabel", ""), -1))
    return np.array(codes, float), np.array(starts, float), np.array(ends, float)


def _score_llb_original(ctx: TrialContext) -> Score:
    present = set(filter(None, ctx.listing.get("files_present", "").split(";")))
    agree = total = 0
    notes = []
    for j, axis in enumerate(AXES):
        rel = f"llBehaviors/llBehaviors_{axis}.txt"
        if rel not in present:
            continue
        theirs = _published_llbs(ctx.trial_dir / "rcbht_original" / rel)
        a, t = duration_agreement(_records(_llb_stages(ctx)[j].final), theirs)
        agree += a
        total += t
        if a != t:
            notes.append(f"{ctx.trial_dir.name} {axis}: {a}/{t} ms")
    return Score(agree, total, notes)


def _score_llb_original_octave_files(ctx: TrialContext) -> Score:
    """The reference: the Octave oracle's own llBehaviors files against the published ones."""
    present = set(filter(None, ctx.listing.get("files_present", "").split(";")))
    agree = total = 0
    for axis in AXES:
        rel = f"llBehaviors/llBehaviors_{axis}.txt"
        octave = ctx.trial_dir / "rcbht_octave" / rel
        if rel in present and octave.is_file():
            a, t = duration_agreement(_published_llbs(octave),
                                      _published_llbs(ctx.trial_dir / "rcbht_original" / rel))
            agree += a
            total += t
    return Score(agree, total)


def _score_hlb_original(ctx: TrialContext) -> Score:
    present = set(filter(None, ctx.listing.get("files_present", "").split(";")))
    published = ctx.listing.get("hlBehaviors", "").split()
    if "hlBehaviors/hlBehaviors.txt" not in present or not published:
        return Score()  # no (or an empty) published hlBehaviors.txt: nothing to compare
    ref = tuple(int(v) for v in published)
    res = _hlb(ctx)
    ours = None if res is None else res.vector
    if ours == ref:
        return Score(1.0, 1.0)
    return Score(0.0, 1.0, [f"{ctx.trial_dir.name}: HLB {ours} vs published {ref}"])


register(LayerCheck("LLB labels over time", "rcbht_octave", "ms", _score_llb_duration,
                    target=0.99))
register(LayerCheck("LLB matrices stage by stage", "rcbht_octave", "axes", _score_llb_stages))
register(LayerCheck("LLB matrices end to end", "rcbht_octave", "axes", _score_llb_e2e))
register(LayerCheck("llBehaviors files byte for byte", "rcbht_octave", "axes",
                    _score_llb_files))
register(LayerCheck("HLB state LLB lists", "rcbht_octave", "trials", _score_hlb_state_lists))
register(LayerCheck("HLB vector", "rcbht_octave", "trials", _score_hlb_octave, target=0.99))
register(LayerCheck("hlBehaviors files byte for byte", "rcbht_octave", "trials",
                    _score_hlb_file))
register(LayerCheck("LLB labels over time", "rcbht_original", "ms", _score_llb_original,
                    target=ORIGINAL_LLB_TARGET - 0.0005))
register(LayerCheck("LLB labels over time, Octave oracle's own files", "rcbht_original", "ms",
                    _score_llb_original_octave_files))
register(LayerCheck("HLB vector", "rcbht_original", "trials", _score_hlb_original,
                    target=ORIGINAL_HLB_TARGET - 0.005))
