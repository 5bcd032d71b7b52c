"""Fidelity of this implementation against the two oracles of ``../shared/data``.

* ``rcbht_octave``: the original code at its last commit re-run in GNU Octave, with every
  layer's matrix at each stage in ``rcbht_octave/full_precision/*.csv.gz`` (listed in
  ``<split>/rcbht_octave.csv``).
* ``rcbht_original``: the files the authors published in 2016-17 (``rcbht_original/``, listed
  in ``<split>/rcbht_original.csv``); only their ``llBehaviors`` and ``hlBehaviors`` layers are
  shipped, so the segment and composition layers have nothing to compare there.

Layers are checked by functions in :data:`CHECKS`, a registry of :class:`LayerCheck`; a layer
adds its row with :func:`register`. Each check receives a :class:`TrialContext` (the trial,
its state vector and lazily computed, cached layer results) and returns a :class:`Score` for
that trial; the scores are summed over trials.

Run ``python -m rcbht.fidelity DATA_DIR`` (``DATA_DIR`` = ``shared/data``): prints one line per
layer and oracle and exits 1 if any row with a target is below it.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rcbht.compositions import CompositionResult, clean_up, compose_axis, pair_primitives
from rcbht.primitives import PrimitiveResult, merge_by_duration, merge_repeated, segment_axes
from rcbht.profiles import AXES, Profile, get_profile
from rcbht.trial import Trial, TrialFormatError, read_trial, trial_state_vector

SPLITS = ("hiro_sim", "real_hiro")
VALUE_TOL = 1e-5  # segment values: identical to this absolute tolerance (issue 5 target)
STAGE_TOL = 1e-9  # stage-by-stage matrices: rtol and atol (the dumps carry 12 digits)
RASTER_STEP_S = 0.001  # label rasterisation grid (as rcbht_octave.md)


# --------------------------------------------------------------------------------------------
# Oracle files


def read_stages(path: Path) -> dict[tuple[str, str], np.ndarray]:
    """A ``full_precision/*.csv.gz`` dump: {(axis, stage): matrix} (rows in order)."""
    out: dict[tuple[str, str], list[list[float]]] = {}
    with gzip.open(path, "rt", newline="") as fh:
        reader = csv.reader(fh)
        next(reader)
        for row in reader:
            out.setdefault((row[0], row[1]), []).append([float(v) for v in row[3:]])
    return {k: np.array(v, dtype=np.float64) for k, v in out.items()}


def stage(stages: dict[tuple[str, str], np.ndarray], axis: str, name: str,
          n_cols: int) -> np.ndarray:
    """One stage's matrix; an empty stage (no rows dumped) is an empty (0, n_cols) array."""
    return stages.get((axis, name), np.zeros((0, n_cols)))


def parse_blocks(text: str) -> list[dict[str, str]]:
    """The blocks of one of the original's text files (``Name : value`` lines separated by an
    empty line) as dicts of stripped strings."""
    blocks, cur = [], {}
    for line in text.splitlines():
        if not line.strip():
            if cur:
                blocks.append(cur)
                cur = {}
            continue
        key, _, value = line.partition(":")
        cur[key.strip()] = value.strip()
    if cur:
        blocks.append(cur)
    return blocks


def oracle_listing(data_dir: Path, oracle: str) -> list[tuple[str, Path, dict[str, str]]]:
    """(split, trial folder, listing row) of every trial in ``<split>/<oracle>.csv``."""
    rows = []
    for split in SPLITS:
        listing = data_dir / split / f"{oracle}.csv"
        if not listing.is_file():
            continue
        with open(listing, newline="") as fh:
            for row in csv.DictReader(fh):
                rows.append((split, data_dir / split / row["trial_id"], row))
    return rows


# --------------------------------------------------------------------------------------------
# Label agreement over time


def raster(labels: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int,
           step: float = RASTER_STEP_S) -> np.ndarray:
    """Labels on a grid of ``n`` cells of ``step`` s: record i covers [start, end); later
    records override earlier ones; 0 = not covered."""
    grid = np.zeros(n, dtype=np.int64)
    for lbl, a, b in zip(labels, starts, ends, strict=True):
        i0 = max(0, int(math.ceil(a / step - 1e-9)))
        i1 = min(n, int(math.ceil(b / step - 1e-9)))
        if i1 > i0:
            grid[i0:i1] = int(lbl)
    return grid


def duration_agreement(ours: tuple[np.ndarray, np.ndarray, np.ndarray],
                       ref: tuple[np.ndarray, np.ndarray, np.ndarray],
                       step: float = RASTER_STEP_S) -> tuple[int, int]:
    """(cells with the same label, cells covered by either) for two (labels, starts, ends)
    record lists rasterised over [0, last end]."""
    t_end = max([float(np.max(x[2])) for x in (ours, ref) if len(x[2])] or [0.0])
    n = int(math.ceil(t_end / step - 1e-9)) + 1
    a = raster(*ours, n, step)
    b = raster(*ref, n, step)
    covered = (a != 0) | (b != 0)
    return int(np.count_nonzero((a == b) & covered)), int(np.count_nonzero(covered))


# --------------------------------------------------------------------------------------------
# Registry


@dataclass
class Score:
    """A trial's contribution to one layer row: ``agree`` of ``total`` units (trials, axes or
    milliseconds), plus free-form notes on disagreements."""

    agree: float = 0.0
    total: float = 0.0
    notes: list[str] = field(default_factory=list)

    def add(self, other: Score) -> None:
        self.agree += other.agree
        self.total += other.total
        self.notes.extend(other.notes)

    @property
    def ratio(self) -> float:
        return self.agree / self.total if self.total else math.nan


@dataclass
class TrialContext:
    """One trial and its lazily computed layers (shared by all checks of that trial)."""

    split: str
    trial_dir: Path
    profile: Profile
    listing: dict[str, str]
    _cache: dict[str, object] = field(default_factory=dict)

    def get(self, key: str, factory: Callable[[], object]) -> object:
        """Memoised ``factory()`` under ``key`` (exceptions propagate every time)."""
        if key not in self._cache:
            self._cache[key] = factory()
        return self._cache[key]

    @property
    def trial(self) -> Trial:
        return self.get("trial", lambda: read_trial(self.trial_dir))  # type: ignore[return-value]

    @property
    def state_vector(self) -> np.ndarray:
        return self.get("sd", lambda: trial_state_vector(self.trial))  # type: ignore[return-value]

    @property
    def primitives(self) -> list[PrimitiveResult]:
        return self.get("primitives", lambda: segment_axes(  # type: ignore[return-value]
            self.trial.time_s, self.trial.wrench, self.profile))

    @property
    def compositions(self) -> list[CompositionResult]:
        return self.get("compositions", lambda: [  # type: ignore[return-value]
            compose_axis(p.clean, self.state_vector, self.profile) for p in self.primitives])

    def oracle_stages(self, layer: str) -> dict[tuple[str, str], np.ndarray]:
        """The octave oracle's dump ``segments``, ``composites`` or ``llbs``."""
        path = self.trial_dir / "rcbht_octave" / "full_precision" / f"{layer}.csv.gz"
        return self.get(f"oracle:{layer}", lambda: read_stages(path))  # type: ignore


@dataclass(frozen=True)
class LayerCheck:
    """One row of the report: ``layer`` checked against ``oracle`` (``rcbht_octave`` or
    ``rcbht_original``), scored per trial by ``score``; ``target`` is the minimum ratio
    (None: informative only); ``unit`` names what is counted."""

    layer: str
    oracle: str
    unit: str
    score: Callable[[TrialContext], Score] | None
    target: float | None = None
    unavailable: str | None = None
    """Why the row cannot be computed (printed instead of a figure)."""


CHECKS: list[LayerCheck] = []


def register(check: LayerCheck) -> LayerCheck:
    """Add a row to :data:`CHECKS` (replacing a row of the same layer and oracle)."""
    CHECKS[:] = [c for c in CHECKS if (c.layer, c.oracle) != (check.layer, check.oracle)]
    CHECKS.append(check)
    return check


# --------------------------------------------------------------------------------------------
# Segments and motion compositions


def _same(a: np.ndarray, b: np.ndarray, tol: float = STAGE_TOL) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=tol, atol=tol))


def segments_identical(ours: np.ndarray, ref: np.ndarray) -> str | None:
    """None if two ``statData`` matrices are identical in the issue's sense (count, boundaries,
    labels, values within 1e-5), else what differs."""
    if ours.shape != ref.shape:
        return f"{len(ours)} segments vs {len(ref)}"
    same_bounds = np.isclose(ours[:, 3:5], ref[:, 3:5], rtol=0, atol=STAGE_TOL).all(axis=1)
    if not same_bounds.all():
        k = int(np.flatnonzero(~same_bounds)[0])
        return f"boundary of segment {k + 1}: {ours[k, 3:5]} vs {ref[k, 3:5]}"
    if not np.array_equal(ours[:, 6], ref[:, 6]):
        k = int(np.flatnonzero(ours[:, 6] != ref[:, 6])[0])
        return f"label of segment {k + 1}: {ours[k, 6]:g} vs {ref[k, 6]:g}"
    vals = [0, 1, 2, 5]
    if not np.allclose(ours[:, vals], ref[:, vals], rtol=0, atol=VALUE_TOL + 1e-9):
        return "values differ by more than 1e-5"
    return None


def _score_segments_e2e(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("segments")
    notes = []
    for j, axis in enumerate(AXES):
        pr = ctx.primitives[j]
        for name, ours in (("raw", pr.raw), ("merged", pr.merged), ("clean", pr.clean)):
            diff = segments_identical(ours, stage(ref, axis, name, 7))
            if diff:
                notes.append(f"{ctx.trial_dir.name} {axis} {name}: {diff}")
    return Score(0.0 if notes else 1.0, 1.0, notes)


def _score_segments_stages(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("segments")
    p = ctx.profile.primitives
    good = 0
    notes = []
    for axis in AXES:
        raw = stage(ref, axis, "raw", 7)
        merged = stage(ref, axis, "merged", 7)
        ok = (_same(merge_repeated(raw, p), merged)
              and _same(merge_by_duration(merged, p), stage(ref, axis, "clean", 7)))
        good += ok
        if not ok:
            notes.append(f"{ctx.trial_dir.name} {axis}: primitive clean-up stage differs")
    return Score(good, len(AXES), notes)


def _mc_records(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return m[:, 0], m[:, 6], m[:, 9]


def _score_mc_duration(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("composites")
    passes = ctx.profile.compositions.cleanup_cycles
    agree = total = 0
    notes = []
    for j, axis in enumerate(AXES):
        ours = ctx.compositions[j].final
        theirs = stage(ref, axis, f"pass{passes}", 11)
        a, t = duration_agreement(_mc_records(ours), _mc_records(theirs))
        agree += a
        total += t
        if a != t:
            notes.append(f"{ctx.trial_dir.name} {axis}: MC labels agree on {a}/{t} ms")
    return Score(agree, total, notes)


def _score_mc_stages(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("composites")
    seg = ctx.oracle_stages("segments")
    p = ctx.profile.compositions
    good = 0
    notes = []
    for axis in AXES:
        ok = _same(pair_primitives(stage(seg, axis, "clean", 7), p), stage(ref, axis, "pass0", 11))
        for k in range(1, p.cleanup_cycles + 1):
            ok = ok and _same(clean_up(stage(ref, axis, f"pass{k - 1}", 11), ctx.state_vector, p),
                              stage(ref, axis, f"pass{k}", 11))
        good += ok
        if not ok:
            notes.append(f"{ctx.trial_dir.name} {axis}: MC stage differs")
    return Score(good, len(AXES), notes)


def _score_mc_e2e(ctx: TrialContext) -> Score:
    ref = ctx.oracle_stages("composites")
    good = 0
    for j, axis in enumerate(AXES):
        res = ctx.compositions[j]
        good += all(_same(m, stage(ref, axis, f"pass{k}", 11)) for k, m in enumerate(res.passes))
    return Score(good, len(AXES))


_NOT_SHIPPED = ("not in shared/: only llBehaviors and hlBehaviors of the published outputs are "
                "shipped (rcbht_original.csv: files_omitted_for_size)")

register(LayerCheck("segments (trials identical, all stages)", "rcbht_octave", "trials",
                    _score_segments_e2e, target=1.0))
register(LayerCheck("segments clean-up stage by stage", "rcbht_octave", "axes",
                    _score_segments_stages))
register(LayerCheck("segments", "rcbht_original", "trials", None, unavailable=_NOT_SHIPPED))
register(LayerCheck("MC labels over time", "rcbht_octave", "ms", _score_mc_duration,
                    target=0.99))
register(LayerCheck("MC matrices stage by stage", "rcbht_octave", "axes", _score_mc_stages))
register(LayerCheck("MC matrices end to end", "rcbht_octave", "axes", _score_mc_e2e))
register(LayerCheck("MC labels over time", "rcbht_original", "ms", None,
                    unavailable=_NOT_SHIPPED))


# --------------------------------------------------------------------------------------------
# Runner


@dataclass
class Row:
    check: LayerCheck
    score: Score
    n_trials: int = 0
    skipped: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        if self.check.target is None or self.check.unavailable:
            return True
        return self.score.total > 0 and self.score.ratio >= self.check.target


def _usable(oracle: str, row: dict[str, str]) -> bool:
    if oracle == "rcbht_octave":
        return row.get("status") == "ok"
    return True


def run(data_dir: Path, profile: Profile | None = None, limit: int | None = None,
        checks: list[LayerCheck] | None = None, progress: bool = True) -> list[Row]:
    """Score every check over the trials its oracle lists (``limit`` per oracle for quick
    runs). A trial our reader rejects counts as a disagreement for every row."""
    profile = profile or get_profile()
    checks = CHECKS if checks is None else checks
    rows = [Row(c, Score()) for c in checks]
    trials: dict[Path, tuple[str, dict[str, dict[str, str]]]] = {}
    for oracle in sorted({c.oracle for c in checks}):
        listing = [x for x in oracle_listing(data_dir, oracle) if _usable(oracle, x[2])]
        for split, trial_dir, row in listing[:limit] if limit is not None else listing:
            trials.setdefault(trial_dir, (split, {}))[1][oracle] = row
    items = sorted(trials.items())
    if progress:
        try:
            from tqdm import tqdm
            items = tqdm(items, desc="fidelity", leave=False, file=sys.stderr,
                         disable=not sys.stderr.isatty())
        except ImportError:  # pragma: no cover
            pass
    for trial_dir, (split, listed) in items:
        ctx = TrialContext(split, trial_dir, profile, next(iter(listed.values())))
        for r in rows:
            if r.check.oracle not in listed or r.check.score is None or r.check.unavailable:
                continue
            ctx.listing = listed[r.check.oracle]
            try:
                s = r.check.score(ctx)
            except (TrialFormatError, FileNotFoundError, ValueError, RuntimeError) as exc:
                s = Score(0.0, 1.0, [f"{trial_dir.name}: {exc}"])
                r.skipped.append(trial_dir.name)
            r.score.add(s)
            r.n_trials += 1
    return rows


def format_report(rows: list[Row]) -> str:
    lines = [f"{'layer':44s} {'oracle':15s} {'agreement':>22s} {'target':>8s}  result"]
    for r in rows:
        c = r.check
        if c.unavailable:
            lines.append(f"{c.layer:44s} {c.oracle:15s} {'n/a':>22s} {'':>8s}  {c.unavailable}")
            continue
        s = r.score
        fig = (f"{100 * s.ratio:8.3f}% ({s.agree:.0f}/{s.total:.0f} {c.unit})"
               if s.total else "no trials")
        tgt = f"{100 * c.target:.0f}%" if c.target is not None else "-"
        res = "info" if c.target is None else ("PASS" if r.passed else "FAIL")
        failed = f", {len(r.skipped)} could not be analysed" if r.skipped else ""
        lines.append(f"{c.layer:44s} {c.oracle:15s} {fig:>22s} {tgt:>8s}  {res}"
                     f"  [{r.n_trials} trials{failed}]")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rcbht.fidelity", description=__doc__.split(
        "\n\n")[0])
    ap.add_argument("data_dir", type=Path, help="the shared data folder (shared/data)")
    ap.add_argument("--profile", default="rcbht-2016")
    ap.add_argument("--limit", type=int, default=None, help="at most N trials per oracle")
    ap.add_argument("--notes", type=int, default=20, help="disagreements to list per row")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if not args.data_dir.is_dir():
        print(f"error: {args.data_dir}: not a folder", file=sys.stderr)
        return 2
    try:
        profile = get_profile(args.profile)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _load_layer_checks()
    t0 = time.perf_counter()
    rows = run(args.data_dir, profile, args.limit)
    print(format_report(rows))
    for r in rows:
        for note in r.score.notes[:args.notes]:
            print(f"  {r.check.layer} / {r.check.oracle}: {note}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    if args.json:
        payload = [{"layer": r.check.layer, "oracle": r.check.oracle, "unit": r.check.unit,
                    "agree": r.score.agree, "total": r.score.total,
                    "ratio": None if not r.score.total else r.score.ratio,
                    "target": r.check.target, "passed": r.passed, "n_trials": r.n_trials,
                    "unavailable": r.check.unavailable} for r in rows]
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0 if all(r.passed for r in rows) else 1


def _load_layer_checks() -> None:
    """Import the modules that register further rows (LLB, HLB), if they provide any."""
    import importlib

    for name in ("rcbht.fidelity_behaviours",):
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
    # Run as ``python -m rcbht.fidelity`` this module is ``__main__``, and the row modules
    # registered into the importable copy ``rcbht.fidelity``: take their rows over.
    registry = sys.modules.get("rcbht.fidelity")
    if registry is not None and registry.CHECKS is not CHECKS:
        for check in registry.CHECKS:
            register(check)


if __name__ == "__main__":
    sys.exit(main())
