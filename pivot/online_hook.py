"""The online pRCBHT verifier attached to a running trial (issue 8).

:class:`OnlineHook` is a ``run_trial`` observer: every control period it feeds the logged
world-frame wrench (rounded as ``R_Torques.dat`` prints it, so that the final verdict equals
``rcbht verify`` on the written folder) and the automaton state to an
:class:`rcbht.online.OnlineVerifier`, keeps the running verdict per sample and optionally prints
it when it changes. :meth:`OnlineHook.write` adds ``R_Verdict.dat`` to the trial folder.

:class:`VerifierSaysFailed` is an automaton predicate, "the verifier says <state> failed", e.g.
as a guard that aborts the trial as soon as the Snap stage is judged failed:

>>> hook = OnlineHook()                                                  # doctest: +SKIP
>>> guard = Guard(VerifierSaysFailed(hook, "Snap"), "verifier: Snap failed")  # doctest: +SKIP
>>> run_trial(config, observers=[hook], guards=[guard])                  # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from pivot.predicates import Predicate, Signals
from pivot.sweep import write_atomic
from rcbht.online import AUTOMATON_STATES, OnlineVerdict, OnlineVerifier, SampleError
from rcbht.state_llbs import STATES

VERDICT_FILE = "R_Verdict.dat"
VERDICT_COLUMNS = ("t", "code", "state", "level", "B_Rotation", "B_Snap", "B_Mating")
"""``R_Verdict.dat`` columns: time [s]; code 1 = success so far, 0 = failing, -1 = sample
rejected by the verifier; state index (0 Approach, 1 Rotation, 2 Snap, 3 Mating: the failing
state when failing, else the automaton state); SVL level of the completed states; the latest
HLB belief of each state (nan before the state has a filter sample). With in-loop recovery
(``--recover``) there is no row while the automaton is in ``Recover``, and the verifier restarts
at each retry's Approach (times stay on the run's clock)."""
_CODES = {"success_so_far": 1, "success": 1, "failing": 0, "failure": 0}
RECOVER_STATE = "Recover"


@dataclass
class VerdictChange:
    t_s: float
    status: str
    state: str


@dataclass
class OnlineHook:
    """``run_trial`` observer running the online verifier (see the module docstring).

    ``model``: a fitted :class:`rcbht.prcbht.PRCBHT` (default: the bundled one).
    ``stream``: where verdict changes are printed (None: silent).
    """

    model: object = None
    period_s: float = 0.005
    stream: TextIO | None = None
    rows: list[tuple[float, ...]] = field(default_factory=list, init=False)
    changes: list[VerdictChange] = field(default_factory=list, init=False)
    rejected: list[str] = field(default_factory=list, init=False)
    final: dict | None = field(default=None, init=False)
    attempt: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.model is None:
            from rcbht.prcbht import load_bundled

            self.model = load_bundled()
        self._recovering = False
        self.restart(0.0)
        self.attempt = 0

    def restart(self, t0_s: float) -> None:
        """A fresh verifier for an attempt starting at ``t0_s`` (a retry after ``Recover``)."""
        # gaps cannot come from the loop (one call per period); flag rather than stop
        self.verifier = OnlineVerifier(self.model, period_s=self.period_s, on_gap="flag",
                                       t0_s=float(f"{t0_s:g}"))
        self.final = None
        self.attempt += 1

    @property
    def verdict(self) -> OnlineVerdict:
        return self.verifier.verdict

    def __call__(self, signals: Signals, state_name: str) -> None:
        if state_name == RECOVER_STATE:  # backing off: not part of any attempt's verdict
            self._recovering = True
            return
        if self._recovering:
            self._recovering = False
            self.restart(signals.t)
        t = float(f"{signals.t:g}")  # as the log prints it
        wrench = [float(f"{v:g}") for v in np.asarray(signals.wrench_W, float)]
        try:
            v = self.verifier.update(t, wrench, state=state_name)
        except SampleError as exc:  # a bad sample is reported, never absorbed
            self.rejected.append(str(exc))
            self.rows.append((t, -1.0, float(_state_index(self.verifier.state)), math.nan,
                              math.nan, math.nan, math.nan))
            return
        self._record(v)

    def _record(self, v: OnlineVerdict) -> None:
        hlb = self.verifier.hlb_belief
        self.rows.append((v.t_s, float(_CODES[v.status]), float(_state_index(v.state)),
                          v.level, *(math.nan if hlb[s] is None else hlb[s] for s in STATES)))
        last = self.changes[-1] if self.changes else None
        if last is None or (last.status, last.state) != (v.status, v.state):
            self.changes.append(VerdictChange(v.t_s, v.status, v.state))
            if self.stream is not None:
                print(f"  [online pRCBHT] t = {v.t_s:7.3f} s  {v.status:<15} {v.state}",
                      file=self.stream, flush=True)

    def finish(self) -> dict:
        """Judge the complete log (equal to the batch verdict of the written folder)."""
        if self.final is None:
            self.final = self.verifier.finalize()
            if self.rows and self.rows[-1][0] == self.verifier.t_s:
                self.rows.pop()  # the last sample's row carries the final verdict instead
            self._record(self.verifier.verdict)
        return self.final

    def first_failing(self) -> VerdictChange | None:
        """The first 'failing'/'failure' verdict, if any."""
        return next((c for c in self.changes if c.status in ("failing", "failure")), None)

    def write(self, folder: str | os.PathLike) -> Path:
        """Write ``R_Verdict.dat`` into ``folder`` (temporary file, then rename)."""
        folder = Path(folder)
        path = folder / VERDICT_FILE
        lines = ["# " + " ".join(VERDICT_COLUMNS) + "\n"]
        lines += ["\t".join(f"{x:g}" for x in row) + "\n" for row in self.rows]
        write_atomic(path, "".join(lines).encode("ascii"))
        return path


def _state_index(name: str) -> int:
    return AUTOMATON_STATES.index(name) if name in AUTOMATON_STATES else -1


@dataclass(frozen=True, repr=False)
class VerifierSaysFailed(Predicate):
    """True once the online verifier's running verdict says ``state`` failed (any state when
    ``state`` is None), and, with ``max_belief``, the failing state's latest HLB belief is at
    most that ("failing with enough belief"). It sees the verdict of the previous control cycle
    (observers run after the transitions)."""

    hook: OnlineHook
    state: str | None = "Snap"
    max_belief: float | None = None

    def __call__(self, s: Signals) -> bool:
        v = self.hook.verdict
        if not (v.failing and (self.state is None or v.state == self.state)):
            return False
        if self.max_belief is None:
            return True
        b = self.hook.verifier.hlb_belief.get(v.state)
        return b is not None and b <= self.max_belief

    def describe(self) -> str:
        tail = "" if self.max_belief is None else f" (belief <= {self.max_belief:g})"
        return f"verifier says {self.state or 'a state'} failed{tail}"


def plot_verdict(folder: str | os.PathLike, out_png: str | os.PathLike,
                 title: str | None = None) -> Path:
    """Wrench, HLB beliefs and the running verdict of a trial run with ``--online``
    (``R_Torques.dat``, ``R_State.dat``, ``R_Verdict.dat``) as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    w = np.loadtxt(folder / "R_Torques.dat")
    v = np.loadtxt(folder / VERDICT_FILE, comments="#")
    states = [float(x) for x in (folder / "R_State.dat").read_text().split()]
    t_end = float(w[-1, 0])
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, sharex=True, figsize=(9, 7),
                                        gridspec_kw={"height_ratios": [3, 2, 1]})
    for j, name in enumerate(("Fx", "Fy", "Fz")):
        ax1.plot(w[:, 0], w[:, 1 + j], lw=0.8, label=f"{name} [N]")
    ax1.plot(w[:, 0], 10 * w[:, 5], lw=0.8, label="My x10 [N m]")
    ax1.set_ylabel("wrench (W)")
    ax1.legend(loc="upper left", fontsize=8, ncol=4)
    for k, s in enumerate(STATES):
        b = v[:, 4 + k]
        ax2.plot(v[:, 0], b, lw=1.2, label=f"B {s}")
    ax2.set_ylim(-0.02, 1.05)
    ax2.set_ylabel("HLB belief")
    ax2.legend(loc="upper left", fontsize=8)
    ax3.step(v[:, 0], v[:, 1], where="post", color="k", lw=1.2)
    ax3.set_yticks([-1, 0, 1], ["rejected", "failing", "ok so far"])
    ax3.set_xlabel("t [s]")
    failing = np.flatnonzero(v[:, 1] == 0)
    for ax in (ax1, ax2, ax3):
        for t0 in states[1:4]:
            ax.axvline(t0, color="0.6", lw=0.8, ls=":")
        if failing.size:
            ax.axvline(v[failing[0], 0], color="r", lw=1.0)
        ax.axvline(t_end, color="k", lw=0.8, ls="--")
    if failing.size:
        lead = t_end - v[failing[0], 0]
        ax3.annotate(f"first 'failing' at {v[failing[0], 0]:.3f} s: {lead:.2f} s before the end",
                     (v[failing[0], 0], 0.0), xytext=(5, 8), textcoords="offset points",
                     color="r", fontsize=8)
    names = ["Rotation", "Snap", "Mating"]
    for name, t0 in zip(names, states[1:4], strict=False):
        ax1.annotate(name, (t0, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                     textcoords="offset points", fontsize=8, color="0.4")
    ax1.set_title(title or f"{folder.name}: online pRCBHT verdict")
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".png", dir=out.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    finally:
        plt.close(fig)
        Path(tmp).unlink(missing_ok=True)
    return out


@dataclass(frozen=True)
class EarlyDetection:
    """Early-detection figures of the online verifier over labelled trial folders.

    ``lead_times_s``: per failed trial (simulator ground truth) that the verifier flagged,
    trial end minus the first 'failing'/'failure' verdict; ``median_lead_s`` their median;
    ``n_failed``/``n_flagged``: failed trials and how many were flagged at all;
    ``false_alarm_rate``: fraction of successful trials with any 'failing' verdict while
    streaming (retracted or not); ``n_success``; ``per_trial``: the raw rows.
    """

    n_failed: int
    n_flagged: int
    lead_times_s: list[float]
    median_lead_s: float | None
    n_success: int
    n_false_alarm: int
    false_alarm_rate: float | None
    per_trial: list[dict]


def early_detection(folders, model=None) -> EarlyDetection:
    """Replay each trial folder (with a ``trial.json`` holding ``outcome``) through the online
    verifier and measure early detection (see :class:`EarlyDetection`)."""
    import json

    from rcbht.online import replay
    from rcbht.trial import read_trial

    if model is None:
        from rcbht.prcbht import load_bundled

        model = load_bundled()
    rows = []
    for d in folders:
        d = Path(d)
        outcome = json.loads((d / "trial.json").read_text()).get("outcome")
        res = replay(read_trial(d), model)
        t_end = float(res.verifier.t_s)
        first = next((v for v in res.timeline if v.failing), None)
        rows.append({"trial": d.name, "outcome": outcome, "verdict": res.final["verdict"],
                     "t_end_s": t_end,
                     "first_failing_s": None if first is None else first.t_s,
                     "streaming_failing": any(v.status == "failing" for v in res.timeline)})
    failed = [r for r in rows if r["outcome"] == "failure"]
    leads = [r["t_end_s"] - r["first_failing_s"] for r in failed
             if r["first_failing_s"] is not None]
    succ = [r for r in rows if r["outcome"] == "success"]
    alarms = sum(r["streaming_failing"] for r in succ)
    return EarlyDetection(len(failed), len(leads), leads,
                          float(np.median(leads)) if leads else None, len(succ), alarms,
                          alarms / len(succ) if succ else None, rows)
