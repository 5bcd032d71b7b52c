"""A generic automaton of controller templates (the Control Basis "automata state" layer).

A strategy is a list of :class:`State` objects. Each state carries a *controller template*
(any object the runner knows how to execute, e.g. a ``controlbasis`` compound controller, or
``None`` to hold the command), outgoing :class:`Transition` s guarded by predicates over the
sensed :class:`~pivot.predicates.Signals`, and entry/exit actions. Global *guards* (safety:
NaN sensor, wrench limit, solver failure) send any state to the ``Abort`` state.

The cycle follows the original (pivot.md §1.3): the runner executes the current state's
controller, then calls :meth:`Automaton.evaluate`, which tests the guards, then the current
state's transitions in order; the first true one fires. A transition only changes the state;
the new controller runs on the next cycle. There is no hysteresis unless a predicate asks for
it (:func:`pivot.predicates.held_for`). A transition into ``Abort`` records its label as the
abort reason, like a guard.

*Attempts*: every entry into the initial state starts an attempt (a strategy that retries,
e.g. through :func:`pivot.recovery.recover_state`, re-enters it); :attr:`Automaton.attempt_start_s`
is the entry time of the current attempt, and the runner offers ``time in attempt`` to the
predicates (:func:`pivot.predicates.time_in_attempt`), which equals the trial time in a run
without retries.

Example (a two-state press)::

    press = Automaton(
        [
            State("Approach", controller=approach,
                  transitions=[Transition(wrench("Fx") > 9, "Press")]),
            State("Press", controller=press_ctrl,
                  transitions=[Transition(time_in_state() > 2, "Done")]),
            State("Done", terminal=True),
        ],
        initial="Approach",
    )
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pivot.predicates import Predicate, Signals

ABORT = "Abort"

Action = Callable[["StateContext"], None]


@dataclass
class StateContext:
    """What an entry/exit action sees: the automaton, the signals, and a free scratch dict."""

    automaton: Automaton
    signals: Signals
    scratch: dict[str, Any]


@dataclass(frozen=True)
class Transition:
    """Go to ``target`` when ``when`` holds (evaluated after the state's controller ran)."""

    when: Predicate
    target: str
    label: str = ""

    def describe(self) -> str:
        return f"-> {self.target} when {self.when.describe()}"


@dataclass(frozen=True)
class Guard:
    """A safety predicate checked in every non-terminal state; true sends to ``target``
    (``Abort`` by default; e.g. ``"Recover"`` for a failure a strategy can recover from; a
    guard never fires in its own target state)."""

    when: Predicate
    reason: str
    target: str = ABORT


@dataclass
class State:
    """One automaton state.

    Attributes:
        name: unique state name (``"Abort"`` is reserved and added automatically).
        controller: the state's controller template, executed by the runner; ``None`` holds
            the joint command (as the original's Mating, pivot.md §1.2).
        transitions: tested in order; the first that holds fires.
        on_entry / on_exit: actions called with a :class:`StateContext`.
        logged: whether the state's start time goes to the lab's ``R_State.dat``.
        terminal: the run ends when a terminal state is entered.
    """

    name: str
    controller: Any = None
    transitions: Sequence[Transition] = ()
    on_entry: Sequence[Action] = ()
    on_exit: Sequence[Action] = ()
    logged: bool = True
    terminal: bool = False

    def describe(self) -> str:
        ctrl = type(self.controller).__name__ if self.controller is not None else "hold"
        lines = [f"{self.name} [{ctrl}]" + (" (terminal)" if self.terminal else "")]
        lines += [f"  {t.describe()}" for t in self.transitions]
        return "\n".join(lines)


@dataclass(frozen=True)
class StateEntry:
    """One visit of a state: its name, entry time (s) and why it was entered."""

    name: str
    t_start: float
    reason: str = ""


@dataclass
class Automaton:
    """Runs a list of states. See the module docstring for the cycle semantics."""

    states: Sequence[State]
    initial: str
    guards: Sequence[Guard] = ()
    history: list[StateEntry] = field(default_factory=list, init=False)
    abort_reason: str | None = field(default=None, init=False)
    scratch: dict[str, Any] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        names = [s.name for s in self.states]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"states: duplicate state names {sorted(dup)}")
        if ABORT not in names:
            # Abort holds position: no controller, terminal.
            self.states = [*self.states, State(ABORT, controller=None, logged=False, terminal=True)]
            names.append(ABORT)
        self._by_name = {s.name: s for s in self.states}
        if self.initial not in self._by_name:
            raise ValueError(f"initial: unknown state {self.initial!r}; states are {names}")
        for s in self.states:
            for tr in s.transitions:
                if tr.target not in self._by_name:
                    raise ValueError(
                        f"state {s.name!r}: transition to unknown state {tr.target!r}; "
                        f"states are {names}"
                    )
        self.check_guards()
        self._current: State | None = None
        self._t_entry = 0.0
        self._t_attempt = 0.0

    # ---------------------------------------------------------------- queries
    @property
    def current(self) -> State:
        if self._current is None:
            raise RuntimeError("automaton not started: call start(signals) first")
        return self._current

    @property
    def finished(self) -> bool:
        return self._current is not None and self._current.terminal

    @property
    def aborted(self) -> bool:
        return self._current is not None and self._current.name == ABORT

    def state(self, name: str) -> State:
        return self._by_name[name]

    def check_guards(self) -> None:
        """Raise ``ValueError`` naming a guard whose target is not a state."""
        for g in self.guards:
            if g.target not in self._by_name:
                raise ValueError(f"guard {g.reason!r}: unknown target state {g.target!r}; "
                                 f"states are {[s.name for s in self.states]}")

    def time_in_state(self, t: float) -> float:
        return t - self._t_entry

    @property
    def attempt_start_s(self) -> float:
        """Entry time (s) of the latest entry into the initial state (0 before the start)."""
        return self._t_attempt

    @property
    def n_attempts(self) -> int:
        """How many times the initial state was entered (1 without retries)."""
        return sum(e.name == self.initial for e in self.history)

    def time_in_attempt(self, t: float) -> float:
        return t - self._t_attempt

    def start_times(self, logged_only: bool = True) -> list[tuple[str, float]]:
        """(state name, start time) of every visit, optionally only the logged states."""
        return [
            (e.name, e.t_start)
            for e in self.history
            if not logged_only or self._by_name[e.name].logged
        ]

    def describe(self) -> str:
        body = "\n".join(s.describe() for s in self.states)
        guards = "\n".join(f"  guard: {g.reason} when {g.when.describe()}" for g in self.guards)
        return body + ("\n" + guards if guards else "")

    # ---------------------------------------------------------------- running
    def start(self, signals: Signals) -> None:
        self.history.clear()
        self.abort_reason = None
        self.scratch.clear()
        self._enter(self._by_name[self.initial], signals, reason="start")

    def evaluate(self, signals: Signals) -> StateEntry | None:
        """Test guards and transitions of the current state; fire at most one. Returns the
        new :class:`StateEntry` if a transition (or abort) fired, else ``None``."""
        cur = self.current
        if cur.terminal:
            return None
        for g in self.guards:
            if g.target != cur.name and g.when(signals):
                if g.target == ABORT:
                    return self.abort(signals, g.reason)
                return self._switch(self._by_name[g.target], signals, g.reason)
        for tr in cur.transitions:
            if tr.when(signals):
                reason = tr.label or tr.describe()
                if tr.target == ABORT:
                    return self.abort(signals, reason)
                return self._switch(self._by_name[tr.target], signals, reason)
        return None

    def abort(self, signals: Signals, reason: str) -> StateEntry:
        """Go to ``Abort`` now (the runner calls this on solver failures too)."""
        if self.abort_reason is None:
            self.abort_reason = reason
        if self._current is not None and self._current.name == ABORT:
            return self.history[-1]
        return self._switch(self._by_name[ABORT], signals, reason)

    def _switch(self, target: State, signals: Signals, reason: str) -> StateEntry:
        ctx = StateContext(self, signals, self.scratch)
        for act in self.current.on_exit:
            act(ctx)
        return self._enter(target, signals, reason)

    def _enter(self, state: State, signals: Signals, reason: str) -> StateEntry:
        self._current = state
        self._t_entry = signals.t
        if state.name == self.initial:
            self._t_attempt = signals.t
        for tr in state.transitions:
            tr.when.reset()
        entry = StateEntry(state.name, signals.t, reason)
        self.history.append(entry)
        ctx = StateContext(self, signals, self.scratch)
        enter = getattr(state.controller, "enter", None)
        if callable(enter):
            enter(signals.t)  # templates that need the entry time or pose
        for act in state.on_entry:
            act(ctx)
        return self.history[-1]  # an entry action may have switched on (e.g. to Abort)
