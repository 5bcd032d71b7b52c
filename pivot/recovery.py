"""Diagnose-and-retry around the Pivot Approach (issue 11): ``run_with_recovery``.

A supervisor over :func:`pivot.trial.run_trial`, not a state inside the automaton: each
*attempt* is one complete Pivot Approach trial. After an attempt it decides, from sensing only
(never from the simulator's ground truth):

1. **failed?** — the attempt ended other than ``settled`` (an Abort, a state timeout), or the
   bundled pRCBHT verdict on its log says failure. A failure neither sees (e.g. a y offset that
   settles in Mating with hooks unengaged) is not retried: the supervisor cannot know it;
2. **why?** — :class:`rcbht.diagnosis.DeviationDiagnoser` on the attempt's wrench log gives the
   deviation's type, sign and magnitude with a confidence (type probability × sign
   probability);
3. **retry or abort** — retry only if the confidence reaches ``min_confidence``, the attempt
   did not end on the wrench limit of the Abort rule (no second push against a jam), and fewer
   than ``max_retries`` retries were made; otherwise stop, with the reason.

A retry *backs off* to the start posture and re-runs the Approach with its target corrected by
the diagnosed deviation (the correction accumulates over retries and is clipped to the
deviation limits). In simulation the back-off is modelled as a reset of the world to the start
posture (the part back in the gripper) — the authors' generator also returned by replaying the
approach waypoints in reverse (``pivot.md`` §7); its time is counted as the failed attempt's
Approach duration plus 1 s of wait.

Logs: ``OUT/attempt_<k>/`` is attempt k's ordinary trial folder (``R_State.dat``,
``R_Torques.dat``, ``trial.json``, ...), so each attempt stays readable by the authors' tools
on its own; a retry does **not** appear inside any ``R_State.dat``. ``OUT/recovery.json`` lists
the attempts with their correction, outcome, end reason, peak |F|, diagnosis and the decision
with its time (s from the start of the first attempt, back-offs included).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pivot.deviations import Deviation
from pivot.trial import TrialConfig, TrialResult, run_trial

BACKOFF_WAIT_S = 1.0


@dataclass(frozen=True)
class RecoveryPolicy:
    """When to retry: at most ``max_retries`` retries; a diagnosis below ``min_confidence``
    aborts instead of a blind retry; ``retry_after_force_abort`` False: an attempt that hit
    the wrench limit is not retried."""

    max_retries: int = 2
    min_confidence: float = 0.5
    retry_after_force_abort: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ValueError(f"max_retries: must be an integer >= 0, got {self.max_retries!r}")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence: must be within [0, 1], got {self.min_confidence}")


@dataclass
class Attempt:
    """One attempt: the correction added to the approach target (dx m, dy m, dyaw rad), its
    result, the diagnosis of its log (if made), the decision taken after it and when."""

    index: int
    correction: tuple[float, float, float]
    result: TrialResult
    verifier_failed: bool
    diagnosis: dict | None = None
    decision: str = ""
    reason: str = ""
    decision_time_s: float = 0.0
    diagnose_s: float = 0.0

    def to_json(self) -> dict:
        r = self.result
        peak = r.peak_forces()
        return {"attempt": self.index,
                "correction": {"dx_m": self.correction[0], "dy_m": self.correction[1],
                               "dyaw_rad": self.correction[2]},
                "folder": str(r.folder) if r.folder else None, "outcome": r.outcome,
                "end_reason": r.end_reason, "abort_reason": r.abort_reason,
                "failed_state": r.failed_state, "duration_s": r.duration_s,
                "peak_force_N": float(math.sqrt(peak["Fx"] ** 2 + peak["Fy"] ** 2
                                                + peak["Fz"] ** 2)),
                "wrench_limit_N": r.profile.wrench_limit_N,
                "verifier_failed": self.verifier_failed, "diagnosis": self.diagnosis,
                "decision": self.decision, "reason": self.reason,
                "decision_time_s": self.decision_time_s, "diagnose_s": self.diagnose_s}


@dataclass
class RecoveryResult:
    """All attempts; ``outcome`` is the last attempt's ground truth (for evaluation only)."""

    attempts: list[Attempt] = field(default_factory=list)
    stop_reason: str = ""
    total_time_s: float = 0.0

    @property
    def outcome(self) -> str:
        return self.attempts[-1].result.outcome

    @property
    def n_attempts(self) -> int:
        return len(self.attempts)

    @property
    def extra_time_s(self) -> float:
        """Time spent beyond the first attempt (back-offs and retries), s."""
        return self.total_time_s - self.attempts[0].result.duration_s

    def to_json(self) -> dict:
        return {"format": "snapsense-recovery/1", "outcome": self.outcome,
                "n_attempts": self.n_attempts, "stop_reason": self.stop_reason,
                "total_time_s": self.total_time_s, "extra_time_s": self.extra_time_s,
                "attempts": [a.to_json() for a in self.attempts],
                "r_state_note": "each attempt is its own trial folder attempt_<k>/ with its "
                "own R_State.dat (times from that attempt's start); retries never appear "
                "inside an R_State.dat"}


def _failed_by_sensing(result: TrialResult, prcbht: Any) -> bool:
    if result.end_reason != "settled" or result.abort_reason:
        return True
    if prcbht is None or result.folder is None:
        return False
    return prcbht.predict(result.folder)["verdict"] != "success"


def _clip(dev: tuple[float, float, float]) -> tuple[float, float, float]:
    return (float(np.clip(dev[0], -0.1, 0.1)), float(np.clip(dev[1], -0.1, 0.1)),
            float(np.clip(dev[2], -math.pi / 2, math.pi / 2)))


def run_with_recovery(config: TrialConfig, diagnoser: Any, policy: RecoveryPolicy | None = None,
                      prcbht: Any | None = None) -> RecoveryResult:
    """Run ``config`` with diagnose-and-retry (see the module docstring).

    ``config.dx/dy/dyaw`` is the world's (unknown to the supervisor) deviation; every attempt
    runs it plus the accumulated correction. ``config.out_dir`` (if set) becomes the folder of
    attempt folders plus ``recovery.json``. ``diagnoser`` is a fitted
    :class:`rcbht.diagnosis.DeviationDiagnoser`; ``prcbht`` the verifier (default: bundled).
    """
    from rcbht.diagnosis import prepare_input

    policy = policy or RecoveryPolicy()
    if prcbht is None:
        from rcbht.prcbht import load_bundled

        prcbht = load_bundled()
    root = Path(config.out_dir) if config.out_dir is not None else None
    if root is not None and root.exists():
        raise FileExistsError(f"{root}: exists already")
    # Attempts go to a temporary folder beside OUT, renamed to OUT at the end.
    if root is not None:
        root.parent.mkdir(parents=True, exist_ok=True)
    base_work = Path(tempfile.mkdtemp(prefix=".snapsense-recovery-",
                                      dir=root.parent if root is not None else None))
    out = RecoveryResult()
    correction = (0.0, 0.0, 0.0)
    clock = 0.0
    for k in range(policy.max_retries + 1):
        applied = _clip((config.dx + correction[0], config.dy + correction[1],
                         config.dyaw + correction[2]))
        Deviation(*applied)  # validates
        cfg = replace(config, out_dir=base_work / f"attempt_{k}", dx=applied[0],
                      dy=applied[1], dyaw=applied[2])
        result = run_trial(cfg)
        clock += result.duration_s
        failed = _failed_by_sensing(result, prcbht)
        att = Attempt(k, correction, result, failed)
        out.attempts.append(att)
        if not failed:
            att.decision, att.reason = "stop", "no failure sensed (settled, pRCBHT success)"
        elif result.abort_reason and "wrench" in result.abort_reason \
                and not policy.retry_after_force_abort and k > 0:
            att.decision, att.reason = "abort", f"retry hit the force limit: {result.abort_reason}"
        elif k == policy.max_retries:
            att.decision, att.reason = "abort", f"{policy.max_retries} retries used"
        else:
            t0 = _time.perf_counter()
            diag = diagnoser.diagnose(prepare_input(result.folder, prcbht if
                                                    diagnoser.use_beliefs else None))
            att.diagnose_s = _time.perf_counter() - t0
            att.diagnosis = diag.to_json()
            if diag.confidence < policy.min_confidence:
                att.decision = "abort"
                att.reason = (f"low-confidence diagnosis ({diag.type} {diag.sign:+d}, "
                              f"confidence {diag.confidence:.2f} < {policy.min_confidence})")
            else:
                est = diag.deviation
                correction = (correction[0] - est[0], correction[1] - est[1],
                              correction[2] - est[2])
                att.decision = "retry"
                att.reason = (f"diagnosed {diag.type} {diag.sign:+d} {diag.magnitude:.4g} "
                              f"{diag.unit} (confidence {diag.confidence:.2f})")
        att.decision_time_s = clock
        out.stop_reason = att.reason
        if att.decision != "retry":
            break
        approach_end = next((t for n, t in result.state_times if n == "Rotation"),
                            result.duration_s)
        clock += approach_end + BACKOFF_WAIT_S
    out.total_time_s = clock
    if root is not None:
        (base_work / "recovery.json").write_text(json.dumps(out.to_json(), indent=1) + "\n")
        os.replace(base_work, root)
        for a in out.attempts:
            a.result.folder = root / f"attempt_{a.index}"
        (root / "recovery.json").write_text(json.dumps(out.to_json(), indent=1) + "\n")
    else:
        import shutil

        shutil.rmtree(base_work, ignore_errors=True)
    return out




def bundled_diagnoser_path() -> Path:
    """``pivot/models/diagnoser_paper.json``: fitted on our own sweeps (profile paper)."""
    return Path(__file__).resolve().parent / "models" / "diagnoser_paper.json"


def recover_command(args: Any, config: TrialConfig) -> int:
    """``snapsense run --recover``: exit 0, or 2 with one line on bad options."""
    import sys

    from rcbht.diagnosis import DeviationDiagnoser, DiagnosisError

    try:
        policy = RecoveryPolicy(max_retries=args.max_retries)
        diagnoser = DeviationDiagnoser.load(args.diagnoser or bundled_diagnoser_path())
    except (ValueError, DiagnosisError) as exc:
        print(f"snapsense run: error: {exc}", file=sys.stderr)
        return 2
    res = run_with_recovery(replace(config, plot=False, gif_path=None), diagnoser, policy)
    summary = res.to_json()
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        for a in summary["attempts"]:
            c = a["correction"]
            print(f"attempt {a['attempt']}: correction dx={c['dx_m']:+.4f} m "
                  f"dy={c['dy_m']:+.4f} m dyaw={c['dyaw_rad']:+.3f} rad -> {a['outcome']} "
                  f"({a['end_reason']}); {a['decision']}: {a['reason']}")
        print(f"final: {res.outcome} after {res.n_attempts} attempt(s), "
              f"{res.total_time_s:.2f} s ({res.extra_time_s:.2f} s extra)")
    return 0


__all__ = ["Attempt", "RecoveryPolicy", "RecoveryResult", "bundled_diagnoser_path",
           "recover_command", "run_with_recovery"]
