"""End-to-end report on a sweep: train the verifier on part of it, judge it on the rest.

The sweep's simulator ground truth (``manifest.csv``: ``outcome``, ``failed_state``) is the
reference. The trials that finished are split, stratified by outcome and seeded, into a training
part and a test part; :class:`rcbht.verifier.SnapVerifier` is fitted on the training trials'
logs and verifies the test trials from their logs alone. Reported on the test part: accuracy,
balanced accuracy, the Brier score of the calibrated success belief, the confusion matrix, the
accuracy of the failed-state name against the simulator's, and a success-envelope PNG (the
deviation plane coloured by ground truth, test trials where the verifier disagrees marked).

Outputs go to ``SWEEP_DIR/report/`` (or ``--out``): ``report.json``, ``predictions.csv``,
``envelope.png`` and the fitted ``model.json`` — each written to a temporary file, then renamed.

``snapsense report NOMINAL_DIR --compare RECOVER_DIR`` (:func:`compare_envelopes`) instead sets
two sweeps side by side, typically the same plan run without and with ``--recover``: both
envelopes in one PNG (deviation plane coloured by final ground truth, the common deviation box
drawn), the success rate inside that box for each, the mean extra simulated time per recovered
trial (manifest ``extra_s``: time before the last attempt) and, when the two sweeps share
their trial ids and deviations, the trial-by-trial changes (failures turned successes,
successes turned failures). Files: ``compare.json`` and ``envelope_compare.png`` in
``RECOVER_DIR/compare/`` (or ``--out``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pivot.sweep import SweepError, read_manifest, write_atomic
from rcbht.writers import save_figure_atomic

AXES = (("dx_m", "dx [mm]", 1e3), ("dy_m", "dy [mm]", 1e3), ("dyaw_rad", "dyaw [deg]",
                                                             180.0 / math.pi))


@dataclass
class TrialVerdict:
    """The verifier's verdict on one test trial beside the simulator's ground truth."""

    trial_id: str
    dx_m: float
    dy_m: float
    dyaw_rad: float
    outcome: str
    failed_state: str | None
    verdict: str
    p_success: float
    predicted_failed_state: str | None

    @property
    def agrees(self) -> bool:
        return self.verdict == self.outcome


@dataclass
class SweepReport:
    """Figures of one train/test split of a sweep (test part), in plain numbers."""

    sweep_dir: str
    model: str
    n_trials: int
    n_excluded: int
    n_train: int
    n_test: int
    n_test_failures: int
    failure_share: float
    accuracy: float
    balanced_accuracy: float
    brier: float
    failed_state_accuracy: float | None
    confusion: dict[str, dict[str, int]]
    threshold: float
    test_fraction: float
    seed: int
    files: dict[str, str] = field(default_factory=dict)
    verdicts: list[TrialVerdict] = field(default_factory=list, repr=False)

    def to_json(self) -> dict:
        out = asdict(self)
        out.pop("verdicts")
        return out


def split_train_test(outcomes: Sequence[str], test_fraction: float, seed: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Indices of a stratified, seeded train/test split (each part gets both outcomes)."""
    from sklearn.model_selection import train_test_split

    if not 0.0 < test_fraction < 1.0:
        raise SweepError(f"--test-fraction must be in (0, 1), got {test_fraction}")
    y = np.asarray(outcomes)
    counts = {c: int((y == c).sum()) for c in ("success", "failure")}
    if min(counts.values()) < 2:
        raise SweepError(f"the sweep needs at least 2 successes and 2 failures to train and "
                         f"test a verifier, it has {counts}")
    train, test = train_test_split(np.arange(len(y)), test_size=test_fraction,
                                   random_state=seed, stratify=y)
    return np.sort(train), np.sort(test)


def brier_score(p_success: Sequence[float], outcomes: Sequence[str]) -> float:
    """Mean squared error of the success belief against the 0/1 ground truth."""
    y = np.array([o == "success" for o in outcomes], float)
    return float(np.mean((np.asarray(p_success, float) - y) ** 2))


def balanced_accuracy(verdicts: Sequence[str], outcomes: Sequence[str]) -> float:
    """Mean of the per-class recalls over the classes present in the ground truth."""
    v, y = np.asarray(verdicts), np.asarray(outcomes)
    return float(np.mean([np.mean(v[y == c] == c) for c in np.unique(y)]))


def failed_state_accuracy(verdicts: Sequence[TrialVerdict]) -> float | None:
    """Share of the true failures whose failed state the verifier names correctly.

    A failure the verifier calls a success names no state, so it counts as wrong.
    """
    failures = [v for v in verdicts if v.outcome == "failure" and v.failed_state]
    if not failures:
        return None
    return float(np.mean([v.predicted_failed_state == v.failed_state for v in failures]))


def evaluate_sweep(
    sweep_dir: Path | str,
    *,
    test_fraction: float = 0.5,
    seed: int = 0,
    out_dir: Path | str | None = None,
    progress: bool | None = None,
    feature_states: Sequence[str] | None = None,
) -> SweepReport:
    """Split the sweep's finished trials, fit the verifier, verify the test part, write files.

    ``feature_states``: the automaton states whose window features the verifier reads (None:
    all four; see ``rcbht.verifier.SnapVerifier``)."""
    from rcbht.verifier import SnapVerifier

    sweep_dir = Path(sweep_dir)
    rows = read_manifest(sweep_dir)
    usable = [r for r in rows if r["status"] == "ok" and r["outcome"] in ("success", "failure")]
    if not usable:
        raise SweepError(f"{sweep_dir}: no finished trial in the manifest")
    outcomes = [r["outcome"] for r in usable]
    train_idx, test_idx = split_train_test(outcomes, test_fraction, seed)
    folders = [sweep_dir / r["trial_id"] for r in usable]
    for folder in folders:
        if not folder.is_dir():
            raise SweepError(f"{folder}: listed in the manifest but missing; re-run the sweep")

    # The report scores accuracy: with calibrated probabilities its Bayes cut is 0.5 (the
    # verifier's default cut, the training success rate, maximises balanced accuracy instead).
    model = SnapVerifier(random_state=seed, threshold=0.5, feature_states=feature_states)
    # the simulator's failed state of the training trials teaches the failed-state head
    model.fit([folders[i] for i in train_idx], [outcomes[i] for i in train_idx],
              failed_states=[usable[i]["failed_state"] or None for i in train_idx])
    results = _verify(model, [folders[i] for i in test_idx], progress)
    verdicts = []
    for i, res in zip(test_idx, results, strict=True):
        row = usable[i]
        verdicts.append(TrialVerdict(
            trial_id=row["trial_id"], dx_m=float(row["dx_m"]), dy_m=float(row["dy_m"]),
            dyaw_rad=float(row["dyaw_rad"]), outcome=row["outcome"],
            failed_state=row["failed_state"] or None, verdict=res["verdict"],
            p_success=float(res["p_success"]), predicted_failed_state=res["failed_state"]))

    truth = [v.outcome for v in verdicts]
    said = [v.verdict for v in verdicts]
    confusion = {t: {s: sum(1 for v in verdicts if v.outcome == t and v.verdict == s)
                     for s in ("success", "failure")} for t in ("success", "failure")}
    report = SweepReport(
        sweep_dir=str(sweep_dir), model=f"SnapVerifier ({model.candidate_})" + (
            f", features of {' '.join(feature_states)}" if feature_states else ""),
        n_trials=len(rows), n_excluded=len(rows) - len(usable), n_train=len(train_idx),
        n_test=len(test_idx), n_test_failures=truth.count("failure"),
        failure_share=round(outcomes.count("failure") / len(outcomes), 4),
        accuracy=float(np.mean(np.asarray(truth) == np.asarray(said))),
        balanced_accuracy=balanced_accuracy(said, truth),
        brier=brier_score([v.p_success for v in verdicts], truth),
        failed_state_accuracy=failed_state_accuracy(verdicts), confusion=confusion,
        threshold=float(getattr(model, "threshold_", model.threshold)),
        test_fraction=test_fraction, seed=seed, verdicts=verdicts)

    out = Path(out_dir) if out_dir is not None else sweep_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.json")
    write_atomic(out / "predictions.csv", _predictions_csv(verdicts).encode())
    plot_envelope([_row_point(r) for r in usable], verdicts, out / "envelope.png")
    report.files = {"report": str(out / "report.json"), "predictions": str(out / "predictions.csv"),
                    "envelope": str(out / "envelope.png"), "model": str(out / "model.json")}
    write_atomic(out / "report.json", (json.dumps(report.to_json(), indent=2) + "\n").encode())
    return report


def _verify(model, folders: Sequence[Path], progress: bool | None) -> list[dict]:
    from tqdm import tqdm

    results = []
    for folder in tqdm(folders, desc="verify", unit="trial",
                       disable=(None if progress is None else not progress)):
        results.extend(model.verify([folder]))
    return results


def _row_point(row: dict) -> tuple[float, float, float, str, int]:
    return (float(row["dx_m"]), float(row["dy_m"]), float(row["dyaw_rad"]), row["outcome"],
            _trial_number(row["trial_id"]))


def _trial_number(trial_id: str) -> int:
    tail = trial_id.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else 0


def _predictions_csv(verdicts: Sequence[TrialVerdict]) -> str:
    buf = io.StringIO()
    columns = ["trial_id", "dx_m", "dy_m", "dyaw_rad", "outcome", "failed_state", "verdict",
               "p_success", "predicted_failed_state", "agrees"]
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for v in verdicts:
        writer.writerow([v.trial_id, repr(v.dx_m), repr(v.dy_m), repr(v.dyaw_rad), v.outcome,
                         v.failed_state or "", v.verdict, f"{v.p_success:.6f}",
                         v.predicted_failed_state or "", int(v.agrees)])
    return buf.getvalue()


def plot_envelope(points: Sequence[tuple[float, float, float, str, int]],
                  verdicts: Sequence[TrialVerdict], path: Path) -> Path:
    """Success envelope: every pair of varied deviations, coloured by ground truth.

    Green dots are successes and red dots failures (all trials of the sweep); a black ring
    marks a test trial where the verifier disagrees with the simulator. ``points`` holds
    ``(dx_m, dy_m, dyaw_rad, outcome, trial number)``; with one varied deviation the vertical
    axis is the trial number.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = np.array([p[:3] for p in points], float)
    outcome = np.array([p[3] for p in points])
    varied = [k for k in range(3) if np.ptp(values[:, k]) > 0] or [0]
    pairs = ([(a, b) for i, a in enumerate(varied) for b in varied[i + 1:]]
             if len(varied) > 1 else [(varied[0], None)])
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.6 * len(pairs), 4.2), squeeze=False)
    wrong = [v for v in verdicts if not v.agrees]
    wrong_values = np.array([[v.dx_m, v.dy_m, v.dyaw_rad] for v in wrong], float).reshape(-1, 3)
    index = np.array([p[4] for p in points])
    for ax, (a, b) in zip(axes[0], pairs, strict=True):
        def coords(arr, rows, a=a, b=b):
            x = arr[:, a] * AXES[a][2]
            y = arr[:, b] * AXES[b][2] if b is not None else rows
            return x, y
        for label, colour in (("success", "tab:green"), ("failure", "tab:red")):
            mask = outcome == label
            x, y = coords(values[mask], index[mask])
            ax.scatter(x, y, s=14, c=colour, alpha=0.75, label=f"{label} (ground truth)",
                       edgecolors="none")
        if len(wrong):
            rows = np.array([_trial_number(v.trial_id) for v in wrong])
            x, y = coords(wrong_values, rows)
            ax.scatter(x, y, s=70, facecolors="none", edgecolors="black", linewidths=1.4,
                       label="verifier disagrees")
        ax.set_xlabel(AXES[a][1])
        ax.set_ylabel(AXES[b][1] if b is not None else "trial")
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    n_fail = int((outcome == "failure").sum())
    fig.suptitle(f"Success envelope: {len(values)} trials, {n_fail} failures; "
                 f"{len(wrong)} of {len(verdicts)} test verdicts disagree", fontsize=10)
    fig.tight_layout()
    return save_figure_atomic(fig, path, 120)


@dataclass
class EnvelopeSide:
    """One sweep of a comparison: its folder, trials in the box and their success rate."""

    sweep_dir: str
    n_trials: int
    n_in_box: int
    n_success_in_box: int
    success_rate_in_box: float | None
    recover: bool
    n_recovered: int = 0
    mean_attempts: float | None = None
    extra_s_per_recovery: float | None = None


@dataclass
class EnvelopeComparison:
    """Two sweeps' envelopes in one deviation box (see the module docstring)."""

    box: dict[str, list[float]]
    nominal: EnvelopeSide
    recover: EnvelopeSide
    paired: bool
    n_failure_to_success: int | None = None
    n_success_to_failure: int | None = None
    files: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self)


def _ok_rows(sweep_dir: Path) -> list[dict]:
    rows = [r for r in read_manifest(sweep_dir)
            if r["status"] == "ok" and r["outcome"] in ("success", "failure")]
    if not rows:
        raise SweepError(f"{sweep_dir}: no finished trial in the manifest")
    return rows


def _plan_box(sweep_dir: Path, rows: Sequence[dict]) -> dict[str, tuple[float, float]]:
    """The sweep's deviation ranges (``sweep.json``), else the extent of its trials."""
    try:
        plan = json.loads((sweep_dir / "sweep.json").read_text())
        return {k: (float(plan[f"{k}_range_{u}"][0]), float(plan[f"{k}_range_{u}"][1]))
                for k, u in (("dx", "m"), ("dy", "m"), ("dyaw", "rad"))}
    except (OSError, KeyError, ValueError, TypeError, IndexError):
        return {k: (min(float(r[c]) for r in rows), max(float(r[c]) for r in rows))
                for k, c in (("dx", "dx_m"), ("dy", "dy_m"), ("dyaw", "dyaw_rad"))}


def _in_box(row: dict, box: dict[str, tuple[float, float]]) -> bool:
    eps = 1e-12
    return all(box[k][0] - eps <= float(row[c]) <= box[k][1] + eps
               for k, c in (("dx", "dx_m"), ("dy", "dy_m"), ("dyaw", "dyaw_rad")))


def _side(sweep_dir: Path, rows: Sequence[dict], box) -> EnvelopeSide:
    inside = [r for r in rows if _in_box(r, box)]
    n_ok = sum(r["outcome"] == "success" for r in inside)
    recover = "attempts" in rows[0]
    side = EnvelopeSide(str(sweep_dir), len(rows), len(inside), n_ok,
                        round(n_ok / len(inside), 4) if inside else None, recover)
    if recover:
        rec = [r for r in inside if r.get("recovered") == "1"]
        side.n_recovered = len(rec)
        att = [int(r["attempts"]) for r in inside if r.get("attempts")]
        side.mean_attempts = round(float(np.mean(att)), 3) if att else None
        side.extra_s_per_recovery = (round(float(np.mean([float(r["extra_s"]) for r in rec])), 3)
                                     if rec else None)
    return side


def compare_envelopes(nominal_dir: Path | str, recover_dir: Path | str, *,
                      box: dict[str, tuple[float, float]] | None = None,
                      out_dir: Path | str | None = None) -> EnvelopeComparison:
    """Compare two sweeps' success envelopes inside one deviation box (module docstring).

    ``box`` ({"dx": (lo, hi) m, "dy": (lo, hi) m, "dyaw": (lo, hi) rad}) defaults to the
    intersection of the two sweeps' deviation ranges.
    """
    nominal_dir, recover_dir = Path(nominal_dir), Path(recover_dir)
    a_rows, b_rows = _ok_rows(nominal_dir), _ok_rows(recover_dir)
    if box is None:
        ba, bb = _plan_box(nominal_dir, a_rows), _plan_box(recover_dir, b_rows)
        box = {k: (max(ba[k][0], bb[k][0]), min(ba[k][1], bb[k][1])) for k in ba}
        empty = [k for k, (lo, hi) in box.items() if lo > hi]
        if empty:
            raise SweepError(f"{nominal_dir} and {recover_dir}: their deviation ranges do not "
                             f"overlap in {', '.join(empty)}; give --box")
    cmp = EnvelopeComparison(box={k: [float(lo), float(hi)] for k, (lo, hi) in box.items()},
                             nominal=_side(nominal_dir, a_rows, box),
                             recover=_side(recover_dir, b_rows, box), paired=False)
    key = {r["trial_id"]: (r["dx_m"], r["dy_m"], r["dyaw_rad"], r["seed"]) for r in a_rows}
    other = {r["trial_id"]: (r["dx_m"], r["dy_m"], r["dyaw_rad"], r["seed"]) for r in b_rows}
    if key == other:
        cmp.paired = True
        b_by = {r["trial_id"]: r for r in b_rows}
        pairs = [(r, b_by[r["trial_id"]]) for r in a_rows if _in_box(r, box)]
        cmp.n_failure_to_success = sum(a["outcome"] == "failure" and b["outcome"] == "success"
                                       for a, b in pairs)
        cmp.n_success_to_failure = sum(a["outcome"] == "success" and b["outcome"] == "failure"
                                       for a, b in pairs)
    out = Path(out_dir) if out_dir is not None else recover_dir / "compare"
    out.mkdir(parents=True, exist_ok=True)
    png = plot_envelope_pair(a_rows, b_rows, box, out / "envelope_compare.png",
                             titles=(f"{nominal_dir.name}: nominal", f"{recover_dir.name}: "
                                     + ("with recovery" if cmp.recover.recover else "second")),
                             sides=(cmp.nominal, cmp.recover))
    cmp.files = {"compare": str(out / "compare.json"), "envelope": str(png)}
    write_atomic(out / "compare.json", (json.dumps(cmp.to_json(), indent=2) + "\n").encode())
    return cmp


def plot_envelope_pair(a_rows: Sequence[dict], b_rows: Sequence[dict], box, path: Path,
                       titles: tuple[str, str], sides: tuple[EnvelopeSide, EnvelopeSide]
                       ) -> Path:
    """Two envelopes side by side (one row per pair of varied deviations), coloured by final
    ground truth (successes drawn over failures that share a projection); a retry that
    succeeded is ringed; the common box drawn dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    both = np.array([[float(r[c]) for c in ("dx_m", "dy_m", "dyaw_rad")]
                     for r in [*a_rows, *b_rows]], float)
    varied = [k for k in range(3) if np.ptp(both[:, k]) > 0] or [0, 1]
    if len(varied) == 1:
        varied = [varied[0], (varied[0] + 1) % 3]
    pairs = [(a, b) for i, a in enumerate(varied) for b in varied[i + 1:]]
    fig, axes = plt.subplots(len(pairs), 2, figsize=(9.6, 4.2 * len(pairs)), squeeze=False)
    names = ("dx", "dy", "dyaw")
    for row_axes, (a, b) in zip(axes, pairs, strict=True):
        for ax, rows, title, side in zip(row_axes, (a_rows, b_rows), titles, sides,
                                         strict=True):
            v = np.array([[float(r[c]) for c in ("dx_m", "dy_m", "dyaw_rad")] for r in rows])
            outcome = np.array([r["outcome"] for r in rows])
            # failures first: a success hidden behind a failure of the same projection shows
            for label, colour in (("failure", "tab:red"), ("success", "tab:green")):
                m = outcome == label
                ax.scatter(v[m, a] * AXES[a][2], v[m, b] * AXES[b][2], s=16, c=colour,
                           alpha=0.8, edgecolors="none", label=f"{label} (final ground truth)")
            rec = np.array([r.get("recovered") == "1" for r in rows])
            if rec.any():
                ax.scatter(v[rec, a] * AXES[a][2], v[rec, b] * AXES[b][2], s=70,
                           facecolors="none", edgecolors="black", linewidths=1.2,
                           label="recovered by a retry")
            lo_a, hi_a = (x * AXES[a][2] for x in box[names[a]])
            lo_b, hi_b = (x * AXES[b][2] for x in box[names[b]])
            ax.add_patch(Rectangle((lo_a, lo_b), hi_a - lo_a, hi_b - lo_b, fill=False,
                                   ls="--", lw=1.0, ec="0.3"))
            rate = ("n/a" if side.success_rate_in_box is None
                    else f"{side.success_rate_in_box:.0%}")
            ax.set_title(f"{title}\nsuccess in box {side.n_success_in_box}/{side.n_in_box} "
                         f"({rate})", fontsize=9)
            ax.set_xlabel(AXES[a][1])
            ax.set_ylabel(AXES[b][1])
            ax.grid(alpha=0.3)
        row_axes[0].legend(loc="best", fontsize=7)
    fig.tight_layout()
    return save_figure_atomic(fig, path, 110)


def format_comparison(cmp: EnvelopeComparison) -> str:
    """One screen: the box, success rate in it per sweep, recovery figures."""
    b = cmp.box
    lines = [f"deviation box: dx [{b['dx'][0] * 1e3:g}, {b['dx'][1] * 1e3:g}] mm, "
             f"dy [{b['dy'][0] * 1e3:g}, {b['dy'][1] * 1e3:g}] mm, "
             f"dyaw [{b['dyaw'][0]:g}, {b['dyaw'][1]:g}] rad"]
    for name, s in (("nominal", cmp.nominal), ("recover", cmp.recover)):
        rate = "n/a" if s.success_rate_in_box is None else f"{s.success_rate_in_box:.3f}"
        line = (f"  {name:8s} {s.sweep_dir}: success in box {s.n_success_in_box}/{s.n_in_box} "
                f"= {rate}")
        if s.recover:
            extra = "n/a" if s.extra_s_per_recovery is None else f"{s.extra_s_per_recovery:.2f} s"
            line += (f"; {s.n_recovered} recovered by a retry, mean attempts {s.mean_attempts}, "
                     f"mean extra time per recovered trial {extra}")
        lines.append(line)
    if cmp.paired:
        lines.append(f"  same trials: {cmp.n_failure_to_success} failures turned successes, "
                     f"{cmp.n_success_to_failure} successes turned failures")
    lines.append(f"envelopes: {cmp.files.get('envelope', '')}")
    return "\n".join(lines)


def format_report(report: SweepReport) -> str:
    """A one-screen text summary of the report."""
    fsa = ("n/a" if report.failed_state_accuracy is None
           else f"{report.failed_state_accuracy:.3f}")
    c = report.confusion
    lines = [
        f"sweep {report.sweep_dir}: {report.n_trials} trials ({report.n_excluded} crashed, "
        f"excluded), {report.failure_share:.0%} failures",
        f"model {report.model}: trained on {report.n_train}, tested on {report.n_test} "
        f"({report.n_test_failures} failures)",
        f"  accuracy           {report.accuracy:.3f}",
        f"  balanced accuracy  {report.balanced_accuracy:.3f}",
        f"  Brier score        {report.brier:.4f}",
        f"  (verdict: success iff calibrated P(success) >= {report.threshold:.3f})",
        f"  failed state named {fsa}",
        "  confusion (rows: ground truth, columns: verdict)",
        "             success failure",
        f"    success  {c['success']['success']:7d} {c['success']['failure']:7d}",
        f"    failure  {c['failure']['success']:7d} {c['failure']['failure']:7d}",
        f"envelope: {report.files.get('envelope', '')}",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Command line: `snapsense report SWEEP_DIR` (registered by pivot.cli)
# --------------------------------------------------------------------------------------------


def add_report_arguments(parser) -> None:
    """The options of ``snapsense report`` on an ``argparse`` (sub)parser."""
    parser.add_argument("sweep_dir", type=Path, metavar="SWEEP_DIR",
                        help="a folder written by `snapsense sweep`")
    parser.add_argument("--test-fraction", type=float, default=0.5, metavar="F",
                        help="share of the trials held out for testing (default 0.5)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the stratified split and of the model (default 0)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="where to write the report (default SWEEP_DIR/report)")
    parser.add_argument("--json", action="store_true",
                        help="no progress bar; print the figures as one JSON line")
    parser.add_argument("--feature-states", nargs="+", default=None, metavar="STATE",
                        choices=("Approach", "Rotation", "Snap", "Mating"),
                        help="the verifier reads only these states' window features (default: "
                        "all four). In a deterministic simulator the earlier states encode the "
                        "deviation, hence the outcome; with --profile paper-pull-test sweeps, "
                        "Mating alone holds the contact evidence")
    parser.add_argument("--compare", type=Path, default=None, metavar="SWEEP_DIR2",
                        help="instead of the verifier report: both envelopes side by side "
                        "(SWEEP_DIR nominal, SWEEP_DIR2 e.g. the same plan with --recover), "
                        "success rate in the common deviation box, extra time per recovery")
    parser.add_argument("--box", nargs=6, type=float, default=None,
                        metavar=("DX0", "DX1", "DY0", "DY1", "DYAW0", "DYAW1"),
                        help="with --compare: the deviation box (m, m, rad; default: the "
                        "intersection of the two sweeps' ranges)")


def report_command(args) -> int:
    """Run ``snapsense report``; exit 0, or 2 with a one-line error on bad input."""
    import sys

    try:
        from rcbht.trial import TrialFormatError
    except ImportError:  # pragma: no cover - rcbht always ships with pivot
        TrialFormatError = ValueError  # noqa: N806
    try:
        if getattr(args, "compare", None) is not None:
            box = None
            if args.box is not None:
                v = args.box
                box = {"dx": (v[0], v[1]), "dy": (v[2], v[3]), "dyaw": (v[4], v[5])}
                bad = [k for k, (lo, hi) in box.items() if not lo <= hi]
                if bad:
                    raise SweepError(f"--box: {', '.join(bad)} needs low <= high")
            cmp = compare_envelopes(args.sweep_dir, args.compare, box=box, out_dir=args.out)
            print(json.dumps(cmp.to_json()) if args.json else format_comparison(cmp))
            return 0
        if getattr(args, "box", None) is not None:
            raise SweepError("--box needs --compare")
        report = evaluate_sweep(args.sweep_dir, test_fraction=args.test_fraction, seed=args.seed,
                                out_dir=args.out, progress=False if args.json else None,
                                feature_states=args.feature_states)
    except (SweepError, TrialFormatError) as exc:
        print(f"snapsense report: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report.to_json()) if args.json else format_report(report))
    return 0
