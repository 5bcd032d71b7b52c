"""Diagnose-and-retry inside the automaton (issue 11): the declared ``Recover`` state.

:class:`InLoopRecovery` is the strategy option behind ``snapsense run --recover``; the
automaton declares its state with :func:`recover_state` (``pivot.pivot_approach`` does it when
given a recovery; another strategy adds it to its own state list the same way). In ONE
continuous simulated run (no world reset):

1. **failure sensed** — a transition or guard of the strategy goes to ``Recover``: in the Pivot
   Approach the Approach / Rotation / Snap timeouts (the strategy cannot progress), optionally
   the online verifier saying a state failed (``--online-abort STATE`` with ``--recover``, a
   :class:`~pivot.automaton.Guard` whose target is ``Recover``), optionally a failure verdict
   of a verifier at the end of Mating (``verifier=``). Never the simulator's ground truth.
   A guard to ``Abort`` (non-finite wrench, the wrench limit) is never recovered from.
2. **diagnose** (on entering ``Recover``) — :class:`rcbht.diagnosis.DeviationDiagnoser` on the
   in-memory wrench log of the failed attempt (times relative to the attempt's start, values
   rounded as ``R_Torques.dat`` prints them, the attempt's state times), giving the
   deviation's type, sign and magnitude with a confidence (type probability x sign
   probability). A confidence below ``min_confidence`` aborts at once with the reason (no
   blind retry); so does a failure after ``max_retries`` retries.
3. **back off** — :class:`pivot.templates.RetreatTemplate`: the TCP moves back along the
   approach axis (``backoff_m`` over ``backoff_s``) under the pose controller, attitude held,
   every guard of the automaton (the wrench limit of the Abort rule among them) active.
4. **retry** — ``Recover -> Approach``: the Approach re-plans from the backed-off pose, its
   waypoint schedule shifted to the re-entry time, the target corrected by minus the
   accumulated estimate (:meth:`pivot.trial.ApproachTargets.retarget`).

Logs: the one trial folder holds the whole run (``R_Torques.dat`` and the other per-cycle files
cover every attempt and back-off, time from 0). ``R_State.dat`` lists the start times of
Approach, Rotation, Snap, Mating of the **last attempt only** (on the run's clock), so the
authors' tools read it as one trial whose states are the final attempt's, and a verdict of the
folder judges the final attempt; earlier samples lie before its first line. ``trial.json``
``recovery`` holds every attempt (start, correction, state times, how its failure was sensed
and when, the diagnosis, the decision and its time, diagnosis wall ms, peak |F| of the attempt
and of its back-off) and ``automaton_history`` the full state sequence.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pivot.automaton import ABORT, State, StateContext, Transition
from pivot.deviations import Deviation
from pivot.predicates import Predicate, Signals
from pivot.templates import RetreatTemplate, Rig

RECOVER = "Recover"
PIVOT_LOGGED = ("Approach", "Rotation", "Snap", "Mating")


@dataclass(frozen=True)
class RecoveryPolicy:
    """When and how to retry.

    ``max_retries``: at most this many retries (attempts = retries + 1). ``min_confidence``: a
    diagnosis below it aborts instead of a blind retry. ``backoff_m`` / ``backoff_s``: the
    back-off distance (m) along the approach axis and its duration (s).
    ``max_failure_p_success``: with a Mating-end verifier, recover only when its P(success) is
    below this (and below the verifier's own threshold). ``correct``: ``"joint"`` corrects
    every component of the diagnoser's joint estimate that is significant (|estimate| >
    ``significance`` x its sigma; models without a joint estimate fall back to the dominant
    type), ``"dominant"`` only the diagnosed type's component; ``min_correction`` (dx m, dy m,
    dyaw rad): a non-diagnosed component below it is left alone (our success envelope is about
    ±2 mm / ±0.01 rad around a nominal on its edge, so a 1 mm correction from a 3-sigma
    estimate error can move a retry out of it). ``max_offset``: a diagnosis beyond (dx m,
    dy m, dyaw rad) — the authors' generator ranges — is implausible: abort.
    ``backoff_resistance_N``: a back-off that meets this much force against the retreat
    direction (N, world frame) is pulling on a held part — the hooks snapped, the failure was
    wrongly sensed: the TCP returns to where the back-off started, holds for ``return_s`` and
    the run ends (no retry).
    """

    max_retries: int = 2
    min_confidence: float = 0.5
    backoff_m: float = 0.02
    backoff_s: float = 1.0
    max_failure_p_success: float = 0.05
    correct: str = "joint"
    significance: float = 3.0
    min_correction: tuple[float, float, float] = (0.0015, 0.0015, 0.015)
    max_offset: tuple[float, float, float] = (0.02, 0.02, 0.5)
    backoff_resistance_N: float = 25.0
    return_s: float = 0.5

    def __post_init__(self) -> None:
        if self.correct not in ("joint", "dominant"):
            raise ValueError(f"correct: must be 'joint' or 'dominant', got {self.correct!r}")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ValueError(f"max_retries: must be an integer >= 0, got {self.max_retries!r}")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence: must be within [0, 1], got {self.min_confidence}")
        if not (0.0 <= self.backoff_m <= 0.1 and self.backoff_s > 0):
            raise ValueError(f"backoff_m: must be within [0, 0.1] m and backoff_s > 0, got "
                             f"{self.backoff_m}, {self.backoff_s}")
        if not 0.0 <= self.max_failure_p_success <= 1.0:
            raise ValueError("max_failure_p_success: must be within [0, 1], got "
                             f"{self.max_failure_p_success}")

    def to_json(self) -> dict:
        return {"max_retries": self.max_retries, "min_confidence": self.min_confidence,
                "backoff_m": self.backoff_m, "backoff_s": self.backoff_s,
                "max_failure_p_success": self.max_failure_p_success, "correct": self.correct,
                "significance": self.significance,
                "min_correction": list(self.min_correction), "max_offset": list(self.max_offset),
                "backoff_resistance_N": self.backoff_resistance_N, "return_s": self.return_s}


@dataclass
class AttemptRecord:
    """One attempt of the run (times in s on the run's clock)."""

    index: int
    t_start_s: float
    log_start: int
    correction: tuple[float, float, float]
    state_times: list[tuple[str, float]] = field(default_factory=list)
    failure: str | None = None
    t_failure_s: float | None = None
    recover_log_start: int | None = None
    diagnosis: dict | None = None
    diagnose_ms: float | None = None
    verdict: dict | None = None
    decision: str = "none"
    reason: str = ""
    decision_time_s: float | None = None
    resisted: bool = False


def attempt_trial(log: Any, start: int, t0_s: float, state_times: list[tuple[str, float]],
                  last_sample: tuple[float, np.ndarray] | None = None, name: str = "attempt"):
    """The :class:`rcbht.trial.Trial` of one attempt from the in-memory log: rows ``start`` on
    (plus ``last_sample`` (t s, wrench_W), the cycle not logged yet), time from the attempt's
    start ``t0_s``, values rounded as ``R_Torques.dat`` prints them (world frame W)."""
    from rcbht.trial import Trial

    ts = list(log.time_s[start:])
    ws = list(log.wrench_W[start:])
    if last_sample is not None:
        ts.append(float(last_sample[0]))
        ws.append(np.asarray(last_sample[1], float))
    t = np.array([float(f"{round(x - t0_s, 9):g}") for x in ts])
    w = np.array([[float(f"{v:g}") for v in row] for row in ws]).reshape(-1, 6)
    states = tuple(float(f"{round(t1 - t0_s, 9):g}") for _, t1 in state_times)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.005
    return Trial(name=name, path=Path(name), time_s=t, wrench=w, state_times_s=states,
                 period_s=period, arm="R")


def verdict_of(model: Any, trial: Any) -> dict:
    """{"verdict", "p_success"} of a fitted :class:`rcbht.verifier.SnapVerifier` (calibrated
    P(success), its threshold) or :class:`rcbht.prcbht.PRCBHT` (verdict only) on ``trial``."""
    if hasattr(model, "threshold_"):
        p = float(model.predict_proba([trial])[0, 1])
        return {"verdict": "success" if p >= model.threshold_ else "failure", "p_success": p,
                "threshold": float(model.threshold_)}
    out = model.predict(trial)
    return {"verdict": out["verdict"], "p_success": None}


class InLoopRecovery:
    """The ``Recover`` state's logic (module docstring). ``diagnoser``: a fitted
    :class:`rcbht.diagnosis.DeviationDiagnoser`; ``prcbht``: the pRCBHT whose beliefs the
    diagnoser reads (default: the bundled one, when the diagnoser uses beliefs);
    ``verifier``: optional SnapVerifier / PRCBHT judging each attempt at the end of Mating.

    One object serves one run (:func:`pivot.trial.run_trial` binds it to the run's log and
    targets); build a new one per trial.
    """

    def __init__(self, diagnoser: Any, policy: RecoveryPolicy | None = None,
                 prcbht: Any | None = None, verifier: Any | None = None,
                 clock: Callable[[], float] = _time.perf_counter):
        self.diagnoser = diagnoser
        self.policy = policy or RecoveryPolicy()
        if prcbht is None and getattr(diagnoser, "use_beliefs", False):
            from rcbht.prcbht import load_bundled

            prcbht = load_bundled()
        self.prcbht = prcbht
        self.verifier = verifier
        self.clock = clock
        self.attempts: list[AttemptRecord] = []
        self.estimate = Deviation()
        self.stop_reason = ""
        self._log: Any = None
        self._targets: Any = None
        self._tcp: Any = None

    # -- wiring ----------------------------------------------------------------------------
    def bind(self, log: Any, targets: Any, tcp: Any) -> None:
        """Called by the runner: the run's :class:`pivot.logs.TrialLog`, its
        :class:`pivot.trial.ApproachTargets` and the TCP frame sensor."""
        if self._log is not None:
            raise RuntimeError("InLoopRecovery: one object per run (build a new one)")
        self._log, self._targets, self._tcp = log, targets, tcp

    def max_cycles(self, profile: Any) -> int:
        """Control cycles of the whole run: the profile's maximum time per attempt plus a
        back-off per retry."""
        n = self.policy.max_retries
        total = profile.max_time_s * (n + 1) + n * self.policy.backoff_s
        return int(round(total / profile.control_period_s))

    @property
    def current(self) -> AttemptRecord:
        return self.attempts[-1]

    # -- automaton actions -----------------------------------------------------------------
    def begin_attempt(self, ctx: StateContext) -> None:
        """The initial state's entry action: record the attempt; a retry re-plans the
        Approach from the TCP pose now with the accumulated correction."""
        t = ctx.signals.t
        k = len(self.attempts)
        if k > 0:
            from pivot.waypoints import rpy_near

            # the rpy nearest the first waypoint's: the blend must not swing through a half turn
            wp1_rpy = self._targets.waypoints_W[0, 4:7]
            start = np.concatenate([self._tcp.position(), rpy_near(self._tcp.rotation(), wp1_rpy)])
            self._targets.retarget(t, start, self.estimate)
        e = self.estimate
        self.attempts.append(AttemptRecord(k, t, len(self._log.time_s),
                                           (0.0 - e.dx_m, 0.0 - e.dy_m, 0.0 - e.dyaw_rad)))

    def _attempt_states(self, ctx: StateContext) -> list[tuple[str, float]]:
        att = self.current
        hist = ctx.automaton.history
        first = max(i for i, e in enumerate(hist) if e.name == ctx.automaton.initial)
        return [(e.name, e.t_start) for e in hist[first:] if e.name in PIVOT_LOGGED
                and e.t_start >= att.t_start_s]

    def _trial(self, ctx: StateContext):
        att = self.current
        return attempt_trial(self._log, att.log_start, att.t_start_s, self._attempt_states(ctx),
                             (ctx.signals.t, ctx.signals.wrench_W), name=f"attempt_{att.index}")

    def on_recover(self, ctx: StateContext) -> None:
        """``Recover``'s entry action: diagnose the failed attempt and decide."""
        att = self.current
        t = ctx.signals.t
        att.failure = ctx.automaton.history[-1].reason
        att.t_failure_s = t
        att.state_times = self._attempt_states(ctx)
        att.recover_log_start = len(self._log.time_s)
        att.decision_time_s = t
        if att.index >= self.policy.max_retries:
            self._abort(ctx, f"recovery: {self.policy.max_retries} retries used, still failing "
                        f"({att.failure})")
            return
        t0 = self.clock()
        diag = self._diagnose(self._trial(ctx))
        att.diagnose_ms = 1000.0 * (self.clock() - t0)
        att.diagnosis = diag.to_json()
        if diag.confidence < self.policy.min_confidence:
            self._abort(ctx, f"recovery: low-confidence diagnosis ({diag.type} {diag.sign:+d}, "
                        f"confidence {diag.confidence:.2f} < {self.policy.min_confidence:g}); "
                        f"no blind retry after {att.failure}")
            return
        step = self._correction_step(diag)
        names = ("dx", "dy", "dyaw")
        if any(abs(v) > lim for v, lim in zip(step, self.policy.max_offset, strict=True)):
            self._abort(ctx, "recovery: implausible diagnosis (" + ", ".join(
                f"{n} {v:+.4g}" for n, v in zip(names, step, strict=True)) + " beyond the "
                f"deviation limits {list(self.policy.max_offset)}); no retry after "
                f"{att.failure}")
            return
        est = self.estimate
        self.estimate = Deviation(float(np.clip(est.dx_m + step[0], -0.1, 0.1)),
                                  float(np.clip(est.dy_m + step[1], -0.1, 0.1)),
                                  float(np.clip(est.dyaw_rad + step[2], -math.pi / 2,
                                                math.pi / 2)))
        att.decision = "retry"
        att.reason = (f"{att.failure}: diagnosed {diag.type} {diag.sign:+d} "
                      f"{diag.magnitude:.4g} {diag.unit} (confidence {diag.confidence:.2f}); "
                      "correcting " + ", ".join(f"{n} {-v:+.4g}" for n, v in
                                                zip(names, step, strict=True) if v)
                      + "; back off, retry from Approach")
        self.stop_reason = att.reason

    def _correction_step(self, diag: Any) -> tuple[float, float, float]:
        """The deviation (dx m, dy m, dyaw rad) this diagnosis adds to the estimate."""
        joint = getattr(diag, "estimate", None)
        sigma = getattr(diag, "estimate_sigma", None)
        if self.policy.correct == "dominant" or joint is None or sigma is None \
                or not any(joint):
            return tuple(float(v) for v in diag.deviation)  # type: ignore[return-value]
        k = self.policy.significance
        out = [float(e) if abs(e) > max(k * float(sg), lo) else 0.0
               for e, sg, lo in zip(joint, sigma, self.policy.min_correction, strict=True)]
        # the diagnosed type's component is always corrected (it passed the confidence bar)
        i = ("x", "y", "yaw").index(diag.type)
        out[i] = float(diag.deviation[i])
        return out[0], out[1], out[2]

    def _diagnose(self, trial: Any) -> Any:
        """The diagnoser's :class:`rcbht.diagnosis.Diagnosis` of one attempt's trial (the
        taxonomy and pRCBHT beliefs are computed only if the model reads them)."""
        d = self.diagnoser
        if hasattr(d, "diagnose_trial"):
            return d.diagnose_trial(trial, self.prcbht)
        from rcbht.diagnosis import prepare_input

        return d.diagnose(prepare_input(trial, self.prcbht if d.use_beliefs else None))

    def _abort(self, ctx: StateContext, reason: str) -> None:
        att = self.current
        att.decision, att.reason = "abort", reason
        self.stop_reason = reason
        ctx.automaton.abort(ctx.signals, reason)

    def retry_ready(self) -> Predicate:
        """True when the decision is a retry and the back-off is complete."""
        return _RetryReady(self)

    def backoff_resisted(self, template: RetreatTemplate) -> Predicate:
        """True ``return_s`` after the back-off met ``backoff_resistance_N`` against its
        direction; at that first sample it sends ``template`` back to its start pose."""
        return _BackoffResisted(self, template)

    def failure_at_mating_end(self, settle_s: float) -> Predicate:
        """True at the end of Mating (``t_state >= settle_s``) when ``verifier`` judges the
        attempt a failure with P(success) below the policy's bar (computed once)."""
        return _MatingEndFailure(self, float(settle_s))

    # -- record ----------------------------------------------------------------------------
    def to_json(self, automaton: Any = None) -> dict:
        """The run's recovery record (``trial.json`` ``recovery``)."""
        log = self._log
        f = np.linalg.norm(np.asarray(log.wrench_S, float).reshape(-1, 6)[:, :3], axis=1) \
            if log is not None and log.wrench_S else np.zeros(0)

        def peak(a: int | None, b: int | None) -> float | None:
            if a is None or f.size == 0:
                return None
            seg = f[a:b]
            return float(np.nanmax(seg)) if seg.size else None

        rows = []
        for i, a in enumerate(self.attempts):
            nxt = self.attempts[i + 1].log_start if i + 1 < len(self.attempts) else None
            end = a.recover_log_start if a.recover_log_start is not None else nxt
            rows.append({
                "attempt": a.index, "t_start_s": a.t_start_s,
                "correction": {"dx_m": a.correction[0], "dy_m": a.correction[1],
                               "dyaw_rad": a.correction[2]},
                "state_times_s": [[n, t] for n, t in a.state_times],
                "failure_sensed": a.failure, "t_failure_s": a.t_failure_s,
                "verdict_at_mating_end": a.verdict, "diagnosis": a.diagnosis,
                "diagnose_ms": a.diagnose_ms, "decision": a.decision, "reason": a.reason,
                "decision_time_s": a.decision_time_s,
                "peak_force_N": peak(a.log_start, end),
                "backoff_peak_force_N": peak(a.recover_log_start, nxt)
                if a.decision in ("retry", "stop") else None,
                "backoff_resisted": a.resisted,
            })
        n = len(self.attempts)
        last = self.attempts[-1] if self.attempts else None
        if last is not None and last.decision == "abort":
            stop = self.stop_reason
        elif automaton is not None and automaton.aborted:
            stop = f"aborted by a guard (no recovery from it): {automaton.abort_reason}"
        elif last is None or last.failure is None:
            stop = "no failure sensed"
        else:
            stop = self.stop_reason
        return {
            "format": "snapsense-recovery/2", "policy": self.policy.to_json(),
            "n_attempts": n, "n_retries": max(0, n - 1), "stop_reason": stop,
            "t_last_attempt_s": last.t_start_s if last else None,
            "attempts": rows,
            "r_state_note": "R_State.dat lists the last attempt's Approach, Rotation, Snap, "
            "Mating start times on the run's clock; every attempt is in trial.json recovery "
            "and automaton_history",
        }


@dataclass(frozen=True, repr=False)
class _RetryReady(Predicate):
    recovery: InLoopRecovery

    def __call__(self, s: Signals) -> bool:
        r = self.recovery
        return bool(r.attempts) and r.current.decision == "retry" and \
            s.t_state >= r.policy.backoff_s and not r.current.resisted

    def describe(self) -> str:
        return f"retry decided and backed off ({self.recovery.policy.backoff_s:g} s)"


class _BackoffResisted(Predicate):
    def __init__(self, recovery: InLoopRecovery, template: RetreatTemplate):
        self.recovery = recovery
        self.template = template
        self._t_hit: float | None = None

    def reset(self) -> None:
        self._t_hit = None

    def __call__(self, s: Signals) -> bool:
        r = self.recovery
        if self._t_hit is None:
            against = -float(np.dot(np.asarray(s.wrench_W[:3], float),
                                    self.template.direction_W))
            if not against > r.policy.backoff_resistance_N:
                return False
            self._t_hit = s.t
            self.template.return_to_start()
            att = r.current
            att.resisted = True
            att.decision = "stop"
            att.reason = (f"recovery: the back-off met {against:.1f} N against its direction "
                          f"at {s.t:.3f} s (> {r.policy.backoff_resistance_N:g} N): the part is "
                          "held, the failure was wrongly sensed; returned to the start pose, "
                          "no retry")
            r.stop_reason = att.reason
        return s.t - self._t_hit >= r.policy.return_s

    def describe(self) -> str:
        return f"back-off resisted (> {self.recovery.policy.backoff_resistance_N:g} N)"


class _MatingEndFailure(Predicate):
    def __init__(self, recovery: InLoopRecovery, settle_s: float):
        self.recovery = recovery
        self.settle_s = settle_s

    def __call__(self, s: Signals) -> bool:
        r = self.recovery
        if s.t_state < self.settle_s or not r.attempts:
            return False
        att = r.current
        if att.verdict is None:
            states = _states_from_log(r, att)
            trial = attempt_trial(r._log, att.log_start, att.t_start_s, states,
                                  (s.t, s.wrench_W), name=f"attempt_{att.index}")
            v = verdict_of(r.verifier, trial)
            p = v.get("p_success")
            v["failed"] = v["verdict"] != "success" and (
                p is None or p < r.policy.max_failure_p_success)
            att.verdict = v
        return bool(att.verdict["failed"])

    def describe(self) -> str:
        return "verifier: failure at the end of Mating"


def _states_from_log(r: InLoopRecovery, att: AttemptRecord) -> list[tuple[str, float]]:
    """State start times of the attempt from the per-cycle state column of the log."""
    log = r._log
    out: list[tuple[str, float]] = []
    prev = None
    for t, name in zip(log.time_s[att.log_start:], log.state[att.log_start:], strict=True):
        if name != prev and name in PIVOT_LOGGED and all(n != name for n, _ in out):
            out.append((name, t))
        prev = name
    if out and out[0][0] == "Approach":
        out[0] = ("Approach", att.t_start_s)
    return out


def recover_state(rig: Rig, recovery: InLoopRecovery, retreat_direction_W: np.ndarray,
                  retry_state: str = "Approach", name: str = RECOVER,
                  end_state: str = "End") -> State:
    """The declared ``Recover`` state for any automaton of these templates.

    Add it to the state list, send the strategy's failure transitions (or a guard with
    ``target=name``) to it, and give the ``retry_state`` (the automaton's initial state)
    ``on_entry=(recovery.begin_attempt,)``. On entry it diagnoses and decides (an abort goes
    to ``Abort`` at once, with the reason); then it backs off along
    ``retreat_direction_W`` and goes to ``retry_state`` — unless the back-off meets the
    policy's resistance (a held part): then it returns to its start pose and goes to
    ``end_state``. Not logged in ``R_State.dat``.
    """
    p = recovery.policy
    retreat = RetreatTemplate(rig, retreat_direction_W, p.backoff_m, p.backoff_s)
    return State(
        name,
        retreat,
        transitions=[Transition(recovery.backoff_resisted(retreat), end_state,
                                "recovery: back-off resisted, returned"),
                     Transition(recovery.retry_ready(), retry_state,
                                "recovery: backed off, retry from Approach")],
        on_entry=(recovery.on_recover,),
        logged=False,
    )


def bundled_diagnoser_path() -> Path:
    """``pivot/models/diagnoser_paper.json``: fitted on our own sweeps (profile paper)."""
    return Path(__file__).resolve().parent / "models" / "diagnoser_paper.json"


def build_recovery(max_retries: int = 2, diagnoser_path: str | Path | None = None,
                   min_confidence: float = 0.5, verifier_path: str | Path | None = None
                   ) -> InLoopRecovery:
    """An :class:`InLoopRecovery` from files (CLI and sweep workers). Raises ``ValueError``
    (``DiagnosisError``, ``ModelFormatError``) naming the bad option or file."""
    from rcbht.diagnosis import DeviationDiagnoser

    policy = RecoveryPolicy(max_retries=max_retries, min_confidence=min_confidence)
    verifier = None if verifier_path is None else load_verifier(verifier_path)
    diagnoser = DeviationDiagnoser.load(diagnoser_path or bundled_diagnoser_path())
    return InLoopRecovery(diagnoser, policy, verifier=verifier)


def load_verifier(path: str | Path) -> Any:
    """A SnapVerifier or PRCBHT model file (by its ``format``)."""
    import json

    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such verifier model file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON model file ({exc})") from None
    fmt = str(data.get("format", "")) if isinstance(data, dict) else ""
    if fmt.endswith("SnapVerifier"):
        from rcbht.verifier import SnapVerifier

        return SnapVerifier.from_dict(data, str(path))
    from rcbht.prcbht import PRCBHT

    try:
        return PRCBHT.load(path)
    except Exception as exc:  # noqa: BLE001 - one line naming the file
        raise ValueError(f"{path}: neither a SnapVerifier nor a pRCBHT model ({exc})") from None


__all__ = ["ABORT", "AttemptRecord", "InLoopRecovery", "RECOVER", "RecoveryPolicy",
           "attempt_trial", "build_recovery", "bundled_diagnoser_path", "load_verifier",
           "recover_state", "verdict_of"]
