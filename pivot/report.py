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
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pivot.sweep import SweepError, read_manifest, usual_file_mode, write_atomic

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
) -> SweepReport:
    """Split the sweep's finished trials, fit the verifier, verify the test part, write files."""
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

    model = SnapVerifier(random_state=seed)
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
        sweep_dir=str(sweep_dir), model=f"SnapVerifier ({model.candidate_})",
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
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.chmod(tmp, usual_file_mode())
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        Path(tmp).unlink(missing_ok=True)
    return path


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
        f"  (verdict: success iff P(success) >= {report.threshold:.3f}, learned in training)",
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


def report_command(args) -> int:
    """Run ``snapsense report``; exit 0, or 2 with a one-line error on bad input."""
    import sys

    try:
        from rcbht.trial import TrialFormatError
    except ImportError:  # pragma: no cover - rcbht always ships with pivot
        TrialFormatError = ValueError  # noqa: N806
    try:
        report = evaluate_sweep(args.sweep_dir, test_fraction=args.test_fraction, seed=args.seed,
                                out_dir=args.out, progress=False if args.json else None)
    except (SweepError, TrialFormatError) as exc:
        print(f"snapsense report: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report.to_json()) if args.json else format_report(report))
    return 0
