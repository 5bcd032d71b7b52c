"""The generic automaton: transitions, ordering, guards, entry/exit actions, Abort."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pivot.automaton import ABORT, Automaton, Guard, State, Transition
from pivot.predicates import (
    Signals,
    force_norm,
    held_for,
    joint,
    time,
    time_in_state,
    value,
    wrench,
)


def sig(t=0.0, t_state=0.0, fx=0.0, my=0.0, q4=0.5, frame="S", **values):
    w = np.zeros(6)
    w[0], w[4] = fx, my
    q = np.zeros(6)
    q[4] = q4
    ws = w if frame == "S" else np.zeros(6)
    ww = w if frame == "W" else np.zeros(6)
    return Signals(t=t, t_state=t_state, wrench_S=ws, wrench_W=ww, q=q, values=values)


def test_predicates_compare_and_describe():
    p = wrench("Fx", "S") > 9.0
    assert p(sig(fx=9.5)) and not p(sig(fx=9.0))
    assert p.describe() == "Fx_S > 9 N"
    assert (wrench("My") > 0.6).describe() == "My_S > 0.6 N m"
    assert not (wrench("Fx", "W") > 9.0)(sig(fx=20.0, frame="S"))
    assert (wrench("Fx", "W") > 9.0)(sig(fx=20.0, frame="W"))
    assert (joint(4, "q4") < 0.4455)(sig(q4=0.44))
    assert not (joint(4) < 0.4455)(sig(q4=0.45))
    assert (time() >= 2.0)(sig(t=2.0))
    assert (time_in_state() > 1.0)(sig(t_state=1.01))
    assert (value("pitch_W") < -1.55)(sig(pitch_W=-1.56))
    assert not (value("missing") < 1.0)(sig())  # absent -> NaN -> false
    assert (force_norm() > 5)(sig(fx=-6.0))


def test_nan_never_triggers():
    assert not (wrench("Fx") > 9.0)(sig(fx=math.nan))
    assert not (wrench("Fx") < 9.0)(sig(fx=math.nan))


def test_combinators_and_persistence():
    a = (wrench("Fx") > 9.0) & (time() > 3.6)
    assert not a(sig(t=3.0, fx=10)) and a(sig(t=3.7, fx=10))
    o = (wrench("Fx") > 9.0) | (time() > 8.0)
    assert o(sig(t=9.0)) and o(sig(fx=10)) and not o(sig())
    h = held_for(wrench("Fx") > 1.0, 3)
    assert [h(sig(fx=f)) for f in (2, 2, 0, 2, 2, 2)] == [False, False, False, False, False, True]
    with pytest.raises(ValueError, match="axis"):
        wrench("Fq")
    with pytest.raises(ValueError, match="frame"):
        wrench("Fx", "T")


def _press():
    log = []
    a = Automaton(
        [
            State(
                "Approach",
                controller="approach",
                transitions=[
                    Transition((wrench("Fx") > 9.0) & (time() > 1.0), "Press"),
                    Transition(time_in_state() > 5.0, "Fail"),
                ],
                on_exit=[lambda ctx: log.append(("exit", ctx.signals.t))],
            ),
            State(
                "Press",
                controller="press",
                transitions=[Transition(time_in_state() >= 1.0, "Done")],
                on_entry=[lambda ctx: log.append(("enter", ctx.signals.t))],
            ),
            State("Fail", terminal=True),
            State("Done", terminal=True),
        ],
        initial="Approach",
        guards=[Guard(force_norm() > 60.0, "wrench above 60 N")],
    )
    return a, log


def test_run_through_states_with_actions():
    a, log = _press()
    a.start(sig())
    assert a.current.name == "Approach" and a.current.controller == "approach"
    assert a.evaluate(sig(t=0.5, fx=10)) is None  # time gate
    e = a.evaluate(sig(t=1.2, fx=10))
    assert e.name == "Press" and a.current.name == "Press"
    assert log == [("exit", 1.2), ("enter", 1.2)]
    assert a.evaluate(sig(t=1.5, t_state=a.time_in_state(1.5))) is None
    assert a.evaluate(sig(t=2.2, t_state=a.time_in_state(2.2))).name == "Done"
    assert a.finished and not a.aborted
    assert a.start_times() == [("Approach", 0.0), ("Press", 1.2), ("Done", 2.2)]
    assert a.evaluate(sig(t=3.0, fx=100)) is None  # terminal: nothing fires


def test_first_transition_wins_and_timeout():
    a, _ = _press()
    a.start(sig())
    assert a.evaluate(sig(t=5.5, t_state=5.5)).name == "Fail"


def test_guard_sends_to_abort_with_reason():
    a, _ = _press()
    a.start(sig())
    e = a.evaluate(sig(t=0.3, fx=70.0))
    assert e.name == ABORT and a.aborted and a.finished
    assert a.abort_reason == "wrench above 60 N"
    assert a.current.controller is None  # Abort holds position


def test_explicit_abort_keeps_first_reason():
    a, _ = _press()
    a.start(sig())
    a.abort(sig(t=0.1), "QP failure: infeasible")
    a.abort(sig(t=0.2), "later")
    assert a.abort_reason == "QP failure: infeasible"
    assert [e.name for e in a.history] == ["Approach", ABORT]


def test_declaration_errors():
    with pytest.raises(ValueError, match="unknown state 'Nowhere'"):
        Automaton([State("A", transitions=[Transition(time() > 1, "Nowhere")])], initial="A")
    with pytest.raises(ValueError, match="initial"):
        Automaton([State("A")], initial="B")
    with pytest.raises(ValueError, match="duplicate"):
        Automaton([State("A"), State("A")], initial="A")
    with pytest.raises(RuntimeError, match="start"):
        _ = Automaton([State("A")], initial="A").current
