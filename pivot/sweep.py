"""Sweeps: many Pivot trials with planned deviations, run in parallel, resumable and lossless.

A sweep is a *plan* (N trials, each a seed and a deviation ``dx_m, dy_m, dyaw_rad`` added to the
approach target) executed by a *backend* (local processes or Ray tasks) into one output folder::

    OUT/
      sweep.json          the plan's parameters (a re-run must match them)
      manifest.csv        one row per finished or crashed trial (rewritten atomically)
      labels.csv          trial_id,label of the finished trials (for ``rcbht train --labels``)
      trial_00000/ ...    one folder per finished trial, in the lab format, plus sweep_trial.json
      crashed/trial_00007.json   a trial whose function raised or whose worker died

Why it is lossless: workers never write into OUT. A worker runs the trial into its own temporary
folder and returns the files' bytes; the driver (the only writer) writes them to
``OUT/.partial/`` and renames the folder into place, so a trial folder in OUT is always complete.
Why it is resumable: a finished trial is a folder in OUT; a re-run of the same command skips it
(after checking that its seed and deviations are those of the plan) and retries crashed trials.
Why it is deterministic: per-trial seeds and deviations come from ``numpy`` ``SeedSequence(seed)
.spawn(n)`` and depend on nothing but the plan, and the manifest is sorted by trial id. The only
values that differ between runs are the wall times (``wall_s`` in ``manifest.csv``) and each
trial's ``sweep_trial.json`` (its wall time and host).
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
from tqdm import tqdm

SWEEP_FORMAT_VERSION = 1
TRIAL_RECORD_NAME = "sweep_trial.json"
TRIAL_JSON_NAME = "trial.json"
MANIFEST_NAME = "manifest.csv"
LABELS_NAME = "labels.csv"
PLAN_NAME = "sweep.json"
CRASHED_DIR = "crashed"
PARTIAL_DIR = ".partial"
LOCK_NAME = ".lock"

PlanMode = Literal["grid", "random"]
Backend = Literal["local", "ray"]


class SweepError(Exception):
    """Bad sweep input or an output folder that holds another sweep (one line, for the CLI)."""


class SweepInterrupted(Exception):
    """The sweep was interrupted (Ctrl-C); finished trials are on disk, re-run to resume."""

    def __init__(self, summary: SweepSummary):
        super().__init__(f"interrupted: {summary.n_finished} of {summary.n_planned} trials done")
        self.summary = summary


# --------------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial: its index, seed and deviation of the approach target.

    ``dx_m`` and ``dy_m`` are metres in the world frame, ``dyaw_rad`` radians about the vertical.
    """

    index: int
    seed: int
    dx_m: float
    dy_m: float
    dyaw_rad: float

    @property
    def trial_id(self) -> str:
        return trial_id(self.index)

    def to_json(self) -> dict:
        return {"trial_id": self.trial_id, **asdict(self)}


def trial_id(index: int) -> str:
    """Folder name of trial ``index``; fixed width so ids sort and stay stable as a sweep grows."""
    return f"trial_{index:05d}"


@dataclass(frozen=True)
class SweepPlan:
    """N trials over a box of deviations, on a grid or drawn at random, all from one seed.

    Ranges are closed intervals ``(low, high)``: ``dx_range_m``, ``dy_range_m`` in metres (world
    frame), ``dyaw_range_rad`` in radians. A range with ``low == high`` holds that deviation fixed.
    """

    n: int
    mode: PlanMode = "random"
    dx_range_m: tuple[float, float] = (0.0, 0.0)
    dy_range_m: tuple[float, float] = (0.0, 0.0)
    dyaw_range_rad: tuple[float, float] = (0.0, 0.0)
    seed: int = 0
    strategy: dict | None = None  # profile / recovery options; in sweep.json only when set

    def __post_init__(self) -> None:
        if self.n < 1:
            raise SweepError(f"--n must be at least 1, got {self.n}")
        if self.mode not in ("grid", "random"):
            raise SweepError(f"plan mode must be 'grid' or 'random', got {self.mode!r}")
        if self.seed < 0:
            raise SweepError(f"--seed must be a non-negative integer, got {self.seed}")
        for name, (low, high) in self._ranges().items():
            if not (math.isfinite(low) and math.isfinite(high)):
                raise SweepError(f"--{name}-range must be finite, got {low} {high}")
            if low > high:
                raise SweepError(f"--{name}-range needs A <= B, got {low} {high}")
        object.__setattr__(self, "dx_range_m", tuple(map(float, self.dx_range_m)))
        object.__setattr__(self, "dy_range_m", tuple(map(float, self.dy_range_m)))
        object.__setattr__(self, "dyaw_range_rad", tuple(map(float, self.dyaw_range_rad)))

    def _ranges(self) -> dict[str, tuple[float, float]]:
        return {"dx": self.dx_range_m, "dy": self.dy_range_m, "dyaw": self.dyaw_range_rad}

    def trials(self) -> list[TrialSpec]:
        """The planned trials, in index order. Pure: the same plan gives the same list."""
        children = np.random.SeedSequence(self.seed).spawn(self.n)
        # Each child spawns one stream for the trial's seed and one for its random deviation,
        # so trial i is the same whatever n is (a random sweep can be extended in place).
        streams = [child.spawn(2) for child in children]
        seeds = [int(seed_ss.generate_state(1, dtype=np.uint32)[0]) for seed_ss, _ in streams]
        if self.mode == "grid":
            deviations = grid_deviations(self.n, self.dx_range_m, self.dy_range_m,
                                         self.dyaw_range_rad)
        else:
            deviations = []
            for _, dev_ss in streams:
                rng = np.random.default_rng(dev_ss)
                deviations.append(tuple(float(rng.uniform(lo, hi)) for lo, hi in
                                        (self.dx_range_m, self.dy_range_m, self.dyaw_range_rad)))
        return [TrialSpec(i, seeds[i], *deviations[i]) for i in range(self.n)]

    def to_json(self) -> dict:
        out = {"format_version": SWEEP_FORMAT_VERSION, "n": self.n, "mode": self.mode,
               "dx_range_m": list(self.dx_range_m), "dy_range_m": list(self.dy_range_m),
               "dyaw_range_rad": list(self.dyaw_range_rad), "seed": self.seed}
        if self.strategy is not None:
            out["strategy"] = self.strategy
        return out


def grid_deviations(
    n: int,
    dx_range_m: tuple[float, float],
    dy_range_m: tuple[float, float],
    dyaw_range_rad: tuple[float, float],
) -> list[tuple[float, float, float]]:
    """N points of a regular grid over the non-degenerate ranges (dx slowest, dyaw fastest).

    With d ranges of non-zero width the grid has k = ceil(n^(1/d)) values per axis, ends
    included; when k^d > n, n grid points evenly spaced in that order are kept (choose n = k^d
    for a full grid).
    """
    ranges = [dx_range_m, dy_range_m, dyaw_range_rad]
    active = [i for i, (lo, hi) in enumerate(ranges) if hi > lo]
    if not active:
        return [tuple(lo for lo, _ in ranges)] * n
    k = max(1, math.ceil(round(n ** (1.0 / len(active)), 9)))
    axes = [np.linspace(ranges[i][0], ranges[i][1], k) if i in active else
            np.array([ranges[i][0]]) for i in range(3)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    keep = np.round(np.linspace(0, len(mesh) - 1, n)).astype(int) if len(mesh) > n else \
        np.arange(len(mesh))
    return [tuple(float(v) for v in mesh[j]) for j in keep]


# --------------------------------------------------------------------------------------------
# Trial runners (what a worker executes)
# --------------------------------------------------------------------------------------------


class TrialRunner(Protocol):
    """Writes one complete trial folder at ``trial_dir`` (which does not exist yet).

    The folder must contain ``trial.json`` with ``outcome`` ("success" | "failure"). Must be
    picklable (a module-level function or a dataclass instance), and a pure function of the spec.
    """

    def __call__(self, spec: TrialSpec, trial_dir: Path) -> None: ...


@dataclass(frozen=True)
class PivotTrialRunner:
    """The real trial: :func:`pivot.trial.run_trial` with the spec's seed and deviations.

    ``max_time_s`` overrides the profile's maximum trial length (s) when given. ``recover``:
    in-loop recovery (:mod:`pivot.recovery`) with at most ``max_retries`` retries, the
    diagnoser file ``diagnoser`` (default: bundled), ``min_confidence`` and the optional
    Mating-end ``recover_verifier`` file.
    """

    profile: str = "paper"
    max_time_s: float | None = None
    recover: bool = False
    max_retries: int = 2
    diagnoser: str | None = None
    min_confidence: float = 0.5
    recover_verifier: str | None = None

    def __call__(self, spec: TrialSpec, trial_dir: Path) -> None:
        from pivot import trial as pivot_trial  # imported in the worker, after spawn

        config = pivot_trial.TrialConfig(
            out_dir=trial_dir, dx=spec.dx_m, dy=spec.dy_m, dyaw=spec.dyaw_rad,
            seed=spec.seed, profile=self.profile, max_time_s=self.max_time_s)
        recovery = None
        if self.recover:
            from pivot.recovery import build_recovery

            recovery = build_recovery(self.max_retries, self.diagnoser, self.min_confidence,
                                      self.recover_verifier)
        pivot_trial.run_trial(config, recovery=recovery)

    def strategy(self) -> dict | None:
        """The profile (when not the default ``paper``) and recovery options for
        ``sweep.json``, so a re-run with other ones is refused (None: paper, no recovery)."""
        out: dict = {} if self.profile == "paper" else {"profile": self.profile}
        if self.recover:
            out.update({"recover": True, "max_retries": self.max_retries,
                        "diagnoser": self.diagnoser or "bundled",
                        "min_confidence": self.min_confidence,
                        "recover_verifier": self.recover_verifier})
        return out or None


    def check(self, plan: SweepPlan) -> None:
        """Fail fast, before any trial runs, on deviations the pivot trial refuses."""
        from pivot.deviations import Deviation
        from pivot.profiles import get_profile

        try:
            get_profile(self.profile)
        except (KeyError, ValueError) as exc:
            raise SweepError(f"--profile {self.profile}: {exc}") from None
        if self.recover:
            from pivot.recovery import build_recovery

            try:
                build_recovery(self.max_retries, self.diagnoser, self.min_confidence,
                               self.recover_verifier)
            except (ValueError, FileNotFoundError) as exc:
                raise SweepError(f"--recover: {exc}") from None
        for dx in plan.dx_range_m:
            for dy in plan.dy_range_m:
                for dyaw in plan.dyaw_range_rad:
                    try:
                        Deviation(dx, dy, dyaw)
                    except ValueError as exc:
                        raise SweepError(f"deviation range: {exc}") from None


@dataclass(frozen=True)
class TrialOutput:
    """What a worker returns: the trial folder's files as bytes, or the error it raised."""

    spec: TrialSpec
    files: dict[str, bytes]
    wall_s: float
    host: str
    error: str | None = None
    traceback: str | None = None


def execute_trial(runner: TrialRunner, spec: TrialSpec) -> TrialOutput:
    """Run one trial in a private temporary folder and return its files (never raises).

    Runs in a worker process (local pool or Ray task); the driver writes the result, so a
    worker that dies mid-trial leaves nothing behind in the sweep folder.
    """
    start = time.perf_counter()
    host = socket.gethostname()
    with tempfile.TemporaryDirectory(prefix=f"snapsense-{spec.trial_id}-") as tmp:
        trial_dir = Path(tmp) / spec.trial_id
        try:
            runner(spec, trial_dir)
            files = _read_tree(trial_dir)
            if TRIAL_JSON_NAME not in files:
                raise RuntimeError(f"the trial function wrote no {TRIAL_JSON_NAME}")
            outcome = json.loads(files[TRIAL_JSON_NAME]).get("outcome")
            if outcome not in ("success", "failure"):
                raise RuntimeError(f"{TRIAL_JSON_NAME} has outcome {outcome!r}, "
                                   "expected 'success' or 'failure'")
        except Exception as exc:  # a crashed trial is data, not the end of the sweep
            return TrialOutput(spec, {}, time.perf_counter() - start, host,
                               error=_one_line(f"{type(exc).__name__}: {exc}"),
                               traceback=traceback.format_exc())
    return TrialOutput(spec, files, time.perf_counter() - start, host)


def _read_tree(root: Path) -> dict[str, bytes]:
    if not root.is_dir():
        raise RuntimeError(f"the trial function did not create {root.name}/")
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------------------------
# The sweep folder: committing trials, scanning them, the manifest
# --------------------------------------------------------------------------------------------


MANIFEST_FIXED = ["trial_id", "status", "seed", "dx_m", "dy_m", "dyaw_rad", "outcome",
                  "failed_state", "n_hooks_engaged"]
MANIFEST_TAIL = ["abort_reason", "error", "wall_s"]
MANIFEST_RECOVERY = ["attempts", "recovered", "extra_s"]
"""Columns of a sweep run with recovery: attempts made, 1 when a retry ended in success, and
the simulated seconds spent before the last attempt (failed attempts and back-offs)."""


@dataclass
class TrialRow:
    """One manifest row: a finished (status "ok") or crashed (status "crashed") trial."""

    spec: TrialSpec
    status: Literal["ok", "crashed"]
    outcome: str = ""
    failed_state: str = ""
    hooks_engaged: dict[str, bool] = field(default_factory=dict)
    abort_reason: str = ""
    error: str = ""
    wall_s: float = float("nan")
    recovery: dict | None = None

    def as_dict(self, hook_names: Sequence[str], with_recovery: bool = False) -> dict[str, str]:
        row = {"trial_id": self.spec.trial_id, "status": self.status,
               "seed": str(self.spec.seed), "dx_m": repr(self.spec.dx_m),
               "dy_m": repr(self.spec.dy_m), "dyaw_rad": repr(self.spec.dyaw_rad),
               "outcome": self.outcome, "failed_state": self.failed_state,
               "n_hooks_engaged": (str(sum(self.hooks_engaged.values()))
                                   if self.status == "ok" else "")}
        for name in hook_names:
            value = self.hooks_engaged.get(name)
            row[f"engaged_{name}"] = "" if value is None else str(int(bool(value)))
        if with_recovery:
            r = self.recovery or {}
            n = r.get("n_attempts")
            row.update(attempts="" if n is None else str(n),
                       recovered="" if n is None else str(int(n > 1 and
                                                              self.outcome == "success")),
                       extra_s="" if n is None else repr(float(r.get("t_last_attempt_s") or 0.0)))
        row.update(abort_reason=self.abort_reason, error=self.error,
                   wall_s="" if math.isnan(self.wall_s) else f"{self.wall_s:.3f}")
        return row


def hook_engagement(trial_json: dict) -> dict[str, bool]:
    """Per-hook engagement (hook name -> engaged) from a pivot ``trial.json``.

    Read from the simulator's ground truth: ``ground_truth.hooks`` = [{"name", "engaged"}, ...].
    """
    hooks = (trial_json.get("ground_truth") or {}).get("hooks") or []
    return {str(h.get("name", i)): bool(h.get("engaged")) for i, h in enumerate(hooks)}


def _abort_reason(trial_json: dict) -> str:
    value = trial_json.get("abort_reason", trial_json.get("abort"))
    if isinstance(value, dict):
        value = value.get("reason", json.dumps(value, sort_keys=True))
    return "" if value is None else _one_line(str(value))


def _row_from_trial_json(spec: TrialSpec, trial_json: dict, wall_s: float) -> TrialRow:
    failed = trial_json.get("failed_state")
    return TrialRow(spec, "ok", outcome=str(trial_json.get("outcome", "")),
                    failed_state="" if failed is None else str(failed),
                    hooks_engaged=hook_engagement(trial_json),
                    abort_reason=_abort_reason(trial_json), wall_s=wall_s,
                    recovery=trial_json.get("recovery"))


class SweepFolder:
    """The output folder of one sweep. The driver process is its only writer."""

    def __init__(self, root: Path, plan: SweepPlan):
        self.root = Path(root)
        self.plan = plan

    # ---- layout ----
    def trial_dir(self, spec: TrialSpec) -> Path:
        return self.root / spec.trial_id

    def crash_path(self, spec: TrialSpec) -> Path:
        return self.root / CRASHED_DIR / f"{spec.trial_id}.json"

    # ---- opening ----
    def open(self) -> None:
        """Create the folder or check that it holds this plan; clear leftovers of a kill."""
        if self.root.exists() and not self.root.is_dir():
            raise SweepError(f"--out {self.root} exists and is not a folder")
        self.root.mkdir(parents=True, exist_ok=True)
        plan_path = self.root / PLAN_NAME
        wanted = self.plan.to_json()
        if plan_path.exists():
            try:
                found = json.loads(plan_path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise SweepError(f"{plan_path}: unreadable sweep file ({exc})") from None
            # A random sweep can be extended with a larger --n; anything else must match.
            # (keys of both: a strategy recorded here but not asked is a difference too)
            keys = [k for k in {**found, **wanted} if k != "n" or self.plan.mode == "grid"]
            diff = [k for k in keys if found.get(k) != wanted.get(k)]
            if diff:
                detail = ", ".join(f"{k}: {found.get(k)!r} here, {wanted.get(k)!r} asked"
                                   for k in diff)
                raise SweepError(f"{self.root} holds another sweep ({detail}); "
                                 "use a new --out or the same arguments")
        if not plan_path.exists() or json.loads(plan_path.read_text()) != wanted:
            write_atomic(plan_path, (json.dumps(wanted, indent=2) + "\n").encode())
        shutil.rmtree(self.root / PARTIAL_DIR, ignore_errors=True)
        (self.root / CRASHED_DIR).mkdir(exist_ok=True)
        for stale in (self.root / CRASHED_DIR).glob(".*.tmp"):
            stale.unlink(missing_ok=True)

    @contextmanager
    def locked(self) -> Iterator[None]:
        """Refuse to run two sweeps into the same folder at once."""
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / LOCK_NAME, "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise SweepError(f"another sweep is running in {self.root}") from None
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    # ---- reading what is there ----
    def scan(self, specs: Sequence[TrialSpec]) -> dict[int, TrialRow]:
        """Rows of the planned trials already on disk (finished folders and crash records)."""
        rows: dict[int, TrialRow] = {}
        for spec in specs:
            folder = self.trial_dir(spec)
            if folder.is_dir():
                rows[spec.index] = self._read_finished(spec, folder)
            elif self.crash_path(spec).is_file():
                rows[spec.index] = self._read_crash(spec)
        return rows

    def _read_finished(self, spec: TrialSpec, folder: Path) -> TrialRow:
        record_path = folder / TRIAL_RECORD_NAME
        try:
            record = json.loads(record_path.read_text())
            trial_json = json.loads((folder / TRIAL_JSON_NAME).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise SweepError(f"{folder}: not a sweep trial folder ({exc}); move it away") from None
        if record.get("spec") != spec.to_json():
            raise SweepError(f"{folder} was made by another sweep (its seed or deviations differ "
                             "from this plan); use a new --out or the same arguments")
        return _row_from_trial_json(spec, trial_json, _seconds(record.get("wall_s")))

    def _read_crash(self, spec: TrialSpec) -> TrialRow:
        record = json.loads(self.crash_path(spec).read_text())
        return TrialRow(spec, "crashed", error=record.get("error", ""),
                        wall_s=_seconds(record.get("wall_s")))

    # ---- writing ----
    def commit(self, output: TrialOutput) -> TrialRow:
        """Write a worker's output: a trial folder (temp, then rename) or a crash record."""
        spec = output.spec
        if output.error is not None:
            record = {"spec": spec.to_json(), "error": output.error,
                      "traceback": output.traceback, "host": output.host,
                      "wall_s": _rounded(output.wall_s)}
            write_atomic(self.crash_path(spec), (json.dumps(record, indent=2) + "\n").encode())
            return TrialRow(spec, "crashed", error=output.error, wall_s=output.wall_s)
        partial = self.root / PARTIAL_DIR / spec.trial_id
        shutil.rmtree(partial, ignore_errors=True)
        for rel, data in output.files.items():
            path = partial / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        record = {"spec": spec.to_json(), "host": output.host, "wall_s": _rounded(output.wall_s)}
        (partial / TRIAL_RECORD_NAME).write_text(json.dumps(record, indent=2) + "\n")
        os.rename(partial, self.trial_dir(spec))
        self.crash_path(spec).unlink(missing_ok=True)
        trial_json = json.loads(output.files[TRIAL_JSON_NAME])
        return _row_from_trial_json(spec, trial_json, output.wall_s)

    def write_manifest(self, rows: dict[int, TrialRow]) -> Path:
        """Rewrite manifest.csv (and labels.csv) atomically, sorted by trial id."""
        ordered = [rows[i] for i in sorted(rows)]
        hooks = sorted({h for r in ordered for h in r.hooks_engaged})
        with_recovery = self.plan.strategy is not None and bool(self.plan.strategy.get("recover"))
        columns = MANIFEST_FIXED + [f"engaged_{h}" for h in hooks] + (
            MANIFEST_RECOVERY if with_recovery else []) + MANIFEST_TAIL
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in ordered:
            writer.writerow(row.as_dict(hooks, with_recovery))
        write_atomic(self.root / MANIFEST_NAME, buf.getvalue().encode())
        labels = io.StringIO()
        labels.write("trial_id,label\n")
        for row in ordered:
            if row.status == "ok":
                labels.write(f"{row.spec.trial_id},{row.outcome}\n")
        write_atomic(self.root / LABELS_NAME, labels.getvalue().encode())
        return self.root / MANIFEST_NAME


def _seconds(value: object) -> float:
    return float("nan") if value is None else float(value)


def _rounded(seconds: float) -> float | None:
    return None if math.isnan(seconds) else round(seconds, 3)


def usual_file_mode() -> int:
    """The mode ``open()`` would give a new file (0o666 less the umask); mkstemp makes 0600."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (parents created) through a temporary file in the same folder
    and a rename, with the usual file mode: a reader never sees a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, usual_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_manifest(path: Path) -> list[dict[str, str]]:
    """The rows of a sweep's ``manifest.csv`` (pass the file or the sweep folder)."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST_NAME
    if not path.is_file():
        raise SweepError(f"{path}: no sweep manifest here")
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------------------------
# Backends
# --------------------------------------------------------------------------------------------


@dataclass
class SweepSummary:
    """What a sweep did, for the CLI's last line (``--json``) or a caller."""

    out_dir: str
    n_planned: int
    n_finished: int = 0
    n_skipped: int = 0
    n_ran: int = 0
    n_crashed: int = 0
    n_success: int = 0
    n_recovered: int = 0  # with --recover: successes after at least one retry
    n_failure: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    manifest: str = ""

    def to_json(self) -> dict:
        return asdict(self)


OnResult = Callable[[TrialOutput], None]


def _init_worker() -> None:
    # Ctrl-C reaches the whole foreground process group; the driver decides what to do,
    # so workers finish (or lose) their current trial quietly instead of dumping tracebacks.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # stdout belongs to the driver (`--json` prints one line there); native libraries such as
    # pybullet print banners from C, so redirect the file descriptor, not just sys.stdout.
    sys.stdout.flush()
    os.dup2(2, 1)


def _worker_died(spec: TrialSpec) -> TrialOutput:
    return TrialOutput(spec, {}, float("nan"), "",
                       error="WorkerDied: the worker process died while running this trial "
                             "(killed, out of memory or crashed in native code)")


class _Interrupt:
    """Counts Ctrl-C presses in the driver: the first drains running trials, the second quits."""

    def __init__(self, notify: Callable[[str], None] = lambda message: None) -> None:
        self.count = 0
        self.notify = notify


_POLL_S = 0.2
"""How often the local driver looks up from its running trials (to see a Ctrl-C)."""


@contextmanager
def _counting_sigint(interrupt: _Interrupt):
    """While running, the first Ctrl-C only counts (running trials finish, no new ones start),
    the second raises KeyboardInterrupt. A handler, not a caught KeyboardInterrupt: the latter
    can land inside the executor's own machinery and be swallowed there."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_sigint(signum, frame) -> None:
        interrupt.count += 1
        if interrupt.count > 1:
            raise KeyboardInterrupt
        interrupt.notify("interrupted: finishing the running trial(s); Ctrl-C again to "
                         "abandon them")

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_local(runner: TrialRunner, specs: Sequence[TrialSpec], workers: int,
              on_result: OnResult, interrupt: _Interrupt) -> None:
    """Run trials in a spawn-context ProcessPoolExecutor, at most ``workers`` in flight.

    A worker that dies breaks the pool; the trials that were in flight are then re-run one at a
    time in a fresh single-worker pool, so only the trial that kills its worker is recorded as
    crashed and the others are not lost.
    """
    todo = list(specs)[::-1]  # a stack: pop() gives index order
    with _counting_sigint(interrupt):
        _run_todo(runner, todo, workers, on_result, interrupt)


def _run_todo(runner: TrialRunner, todo: list[TrialSpec], workers: int, on_result: OnResult,
              interrupt: _Interrupt) -> None:
    while todo:
        suspects = _run_pool(runner, todo, workers, on_result, interrupt)
        if interrupt.count:
            return
        for spec in suspects:  # isolate each trial that was in flight when a worker died
            if _run_pool(runner, [spec], 1, on_result, interrupt):
                on_result(_worker_died(spec))
            if interrupt.count:
                return


def _run_pool(runner: TrialRunner, todo: list[TrialSpec], workers: int, on_result: OnResult,
              interrupt: _Interrupt) -> list[TrialSpec]:
    """Drain ``todo`` through one pool; return the in-flight specs if a worker died."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=_init_worker)
    running: dict[Future, TrialSpec] = {}
    try:
        while todo or running:
            while todo and len(running) < workers and not interrupt.count:
                try:
                    future = pool.submit(execute_trial, runner, todo[-1])
                except BrokenProcessPool:  # a worker died since the last look
                    return sorted(running.values(), key=lambda s: s.index)
                running[future] = todo.pop()
            if not running:
                break
            done, _ = wait(running, timeout=_POLL_S, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                spec = running.pop(future)
                try:
                    on_result(future.result())
                except BrokenProcessPool:
                    running[future] = spec
                    broken = True
            if broken:
                suspects = sorted(running.values(), key=lambda s: s.index)
                return suspects
        return []
    except KeyboardInterrupt:
        _terminate_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list(getattr(pool, "_processes", {}).values()):
        process.terminate()


def _project_packages() -> list[str]:
    import importlib

    return [str(Path(importlib.import_module(name).__file__).parent)
            for name in ("controlbasis", "robots", "pivot", "rcbht")]


def ray_missing_message() -> str:
    return ("the ray backend needs Ray: pip install 'snapsense[cluster]' "
            "(or pip install 'ray>=2.9')")


def run_ray(runner: TrialRunner, specs: Sequence[TrialSpec], workers: int | None,
            address: str | None, on_result: OnResult, interrupt: _Interrupt) -> None:
    """Run trials as Ray tasks (one CPU each) on a local Ray or the cluster at ``address``.

    Uses an already initialised Ray if there is one; otherwise starts a fresh local Ray with
    ``workers`` CPUs, or joins ``address`` ("auto" for the cluster this machine belongs to,
    "HOST:6379", or "ray://HOST:10001" through Ray Client).
    Every node must have snapsense installed (``pip install 'snapsense[cluster]'``).
    """
    try:
        import ray
    except ImportError:
        raise SweepError(ray_missing_message()) from None
    started = False
    if not ray.is_initialized():
        kwargs: dict = {"include_dashboard": False, "log_to_driver": False}
        if address and address.startswith("ray://"):
            kwargs = {"address": address}  # Ray Client takes no local-cluster options
        if address:
            kwargs["address"] = address
            # Ship this checkout's four packages with the job, so every node runs the same
            # code as the driver (the nodes still need the dependencies installed).
            kwargs["runtime_env"] = {"py_modules": _project_packages()}
        else:  # a fresh local Ray of `workers` CPUs; join a running one with --ray-address auto
            kwargs.update(address="local", num_cpus=workers)
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise SweepError(f"--ray-address {address}: cannot connect to Ray ({exc})") from None
        started = True
    task = ray.remote(num_cpus=1, max_retries=1)(execute_trial)
    try:
        runner_ref = ray.put(runner)
        pending = {task.remote(runner_ref, spec): spec for spec in specs}
        while pending:
            try:
                ready, _ = ray.wait(list(pending), num_returns=1)
            except KeyboardInterrupt:
                interrupt.count += 1
                for ref in pending:
                    ray.cancel(ref, force=True)
                raise
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    output = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    output = TrialOutput(spec, {}, float("nan"), "",
                                         error=_one_line(f"WorkerDied: {type(exc).__name__}: "
                                                         f"{exc}"))
                on_result(output)
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------


def run_sweep(
    plan: SweepPlan,
    out_dir: Path | str,
    *,
    runner: TrialRunner | None = None,
    workers: int = 1,
    backend: Backend = "local",
    ray_address: str | None = None,
    progress: bool | None = None,
) -> SweepSummary:
    """Run (or resume) a sweep into ``out_dir`` and return what it did.

    ``runner`` defaults to the real Pivot trial (:class:`PivotTrialRunner`). ``progress``: a
    tqdm bar with ETA; ``None`` shows it only on a terminal. Raises :class:`SweepError` on bad
    input and :class:`SweepInterrupted` after Ctrl-C (finished trials are kept).
    """
    if workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    if backend not in ("local", "ray"):
        raise SweepError(f"--backend must be 'local' or 'ray', got {backend!r}")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise SweepError(ray_missing_message()) from None
    runner = runner if runner is not None else PivotTrialRunner()
    folder = SweepFolder(Path(out_dir), plan)
    specs = plan.trials()
    start = time.perf_counter()
    with folder.locked():
        folder.open()
        rows = folder.scan(specs)
        todo = [s for s in specs if s.index not in rows or rows[s.index].status == "crashed"]
        summary = SweepSummary(out_dir=str(folder.root), n_planned=len(specs),
                               n_skipped=len(specs) - len(todo))
        folder.write_manifest(rows)
        quiet = progress is False
        bar = tqdm(total=len(specs), initial=summary.n_skipped, unit="trial",
                   desc="sweep", disable=(None if progress is None else not progress),
                   dynamic_ncols=True, smoothing=0.1)

        def on_result(output: TrialOutput) -> None:
            rows[output.spec.index] = folder.commit(output)
            folder.write_manifest(rows)
            summary.n_ran += 1
            bar.update(1)
            if output.error is not None and not quiet:
                bar.write(f"{output.spec.trial_id} crashed: {output.error}", file=sys.stderr)

        interrupt = _Interrupt(
            notify=(lambda message: None) if quiet else
            (lambda message: bar.write(message, file=sys.stderr)))
        try:
            if backend == "local":
                run_local(runner, todo, workers, on_result, interrupt)
            else:
                run_ray(runner, todo, workers, ray_address, on_result, interrupt)
        except KeyboardInterrupt:
            interrupt.count = max(interrupt.count, 1)
        finally:
            bar.close()
            folder.write_manifest(folder.scan(specs))
        final = folder.scan(specs)
        summary.n_finished = sum(r.status == "ok" for r in final.values())
        summary.n_crashed = sum(r.status == "crashed" for r in final.values())
        summary.n_success = sum(r.outcome == "success" for r in final.values())
        summary.n_failure = sum(r.outcome == "failure" for r in final.values())
        summary.n_recovered = sum(r.outcome == "success" and r.recovery is not None
                                  and r.recovery.get("n_attempts", 1) > 1
                                  for r in final.values())
        summary.wall_s = round(time.perf_counter() - start, 3)
        summary.manifest = str(folder.root / MANIFEST_NAME)
        summary.interrupted = bool(interrupt.count)
    if summary.interrupted:
        raise SweepInterrupted(summary)
    return summary


# --------------------------------------------------------------------------------------------
# Command line: `snapsense sweep` (registered by pivot.cli)
# --------------------------------------------------------------------------------------------

DEFAULT_RANGES = {"dx": (0.0, 0.0), "dy": (0.0, 0.0), "dyaw": (0.0, 0.0)}


def add_sweep_arguments(parser) -> None:
    """The options of ``snapsense sweep`` on an ``argparse`` (sub)parser."""
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="sweep folder (created; re-run the same command to resume)")
    parser.add_argument("--n", required=True, type=int, metavar="N", help="number of trials")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--grid", dest="mode", action="store_const", const="grid",
                      help="a regular grid over the ranges")
    mode.add_argument("--random", dest="mode", action="store_const", const="random",
                      help="deviations drawn uniformly in the ranges (default)")
    parser.set_defaults(mode="random")
    for name, unit in (("dx", "m, world x"), ("dy", "m, world y"), ("dyaw", "rad, about z")):
        parser.add_argument(f"--{name}-range", nargs=2, type=float, metavar=("A", "B"),
                            default=DEFAULT_RANGES[name],
                            help=f"deviation range of {name} ({unit}); default 0 0")
    parser.add_argument("--seed", type=int, default=0, help="sweep seed (default 0)")
    parser.add_argument("--profile", default="paper", help="pivot profile (default paper)")
    parser.add_argument("--workers", type=int, default=1, metavar="K",
                        help="parallel trials (local processes, or Ray CPUs; default 1)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local processes (default) or Ray tasks")
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="Ray cluster to join ('auto', HOST:6379 or ray://HOST:10001)")
    parser.add_argument("--json", action="store_true",
                        help="no progress bar; print the summary as one JSON line")
    from pivot.cli import add_recover_arguments

    add_recover_arguments(parser)


def sweep_command(args) -> int:
    """Run ``snapsense sweep``; exit 0 done, 1 some trials crashed, 2 bad input, 130 Ctrl-C."""
    try:
        if args.ray_address and args.backend != "ray":
            raise SweepError("--ray-address needs --backend ray")
        runner = PivotTrialRunner(
            profile=args.profile, recover=args.recover, max_retries=args.max_retries,
            diagnoser=None if args.diagnoser is None else str(args.diagnoser),
            min_confidence=args.min_confidence,
            recover_verifier=None if args.recover_verifier is None else
            str(args.recover_verifier))
        plan = SweepPlan(n=args.n, mode=args.mode, dx_range_m=tuple(args.dx_range),
                         dy_range_m=tuple(args.dy_range), dyaw_range_rad=tuple(args.dyaw_range),
                         seed=args.seed, strategy=runner.strategy())
        runner.check(plan)
        summary = run_sweep(plan, args.out, runner=runner, workers=args.workers,
                            backend=args.backend, ray_address=args.ray_address,
                            progress=False if args.json else None)
    except SweepError as exc:
        print(f"snapsense sweep: error: {exc}", file=sys.stderr)
        return 2
    except SweepInterrupted as exc:
        s = exc.summary
        if args.json:
            print(json.dumps(s.to_json()))
        print(f"snapsense sweep: interrupted: {s.n_finished} of {s.n_planned} trials done in "
              f"{s.out_dir}; re-run the same command to resume", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(summary.to_json()))
    else:
        print(f"sweep {summary.out_dir}: {summary.n_finished} of {summary.n_planned} trials done "
              f"({summary.n_success} success"
              + (f" ({summary.n_recovered} after a retry)" if args.recover else "")
              + f", {summary.n_failure} failure, {summary.n_crashed} "
              f"crashed; {summary.n_ran} run now, {summary.n_skipped} already done) in "
              f"{summary.wall_s:.1f} s -> {summary.manifest}")
    return 1 if summary.n_crashed else 0
