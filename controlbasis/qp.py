"""QP resolution: a composed command -> joint velocities under position and velocity limits.

    minimise   sum_k w_k ||A_k dq - b_k||^2 + w_reg ||dq - dq_cmd||^2
    subject to max(-v_max, (q_min - q)/dt) <= dq <= min(v_max, (q_max - q)/dt)

The levels (A_k, b_k) come from the command, most important first (the dominant's task
rows, then each subordinate's), weighted w_k = level_ratio^k. When no limit binds, the
optimum is dq_cmd itself (every level is exact there) and is returned exactly. When a limit
binds, the solver's active set is refined: the weighted optimum is made exact (active-set
method on the box), and the strict-priority point (levels solved in order, each in the
nullspace of the ones before, on the joints left free) replaces it whenever it serves the
dominant level at least as well, so the dominant task keeps priority and the subordinate
gives way. The osqp problem is set up once and updated in place (warm-started) every cycle;
daqp is called directly; any other qpsolvers solver through `qpsolvers.solve_qp`. A step
never raises for run-time trouble: a solver failure is first recovered by the exact
box active-set method, else comes back as a `StepResult` with `ok=False`, a `status`, a
`reason`, and a zero command (hold position).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from enum import StrEnum
from functools import cache

import numpy as np
import qpsolvers
import scipy.sparse as sp

from controlbasis.composition import Compound
from controlbasis.controller import ControlCommand, Controller, State
from controlbasis.effector import Effector
from controlbasis.linalg import all_finite, identity, svd_thin

__all__ = ["QPResolver", "StepResult", "StepStatus"]

_BIG = 1e20  # stands in for infinity in solver bounds


class StepStatus(StrEnum):
    OK = "ok"
    SOLVER_FAILED = "solver_failed"
    INFEASIBLE = "infeasible"
    INVALID_COMMAND = "invalid_command"
    INVALID_INPUT = "invalid_input"  #: NaN/inf joint positions


_OK = StepStatus.OK  # a module constant: cheaper to read than the enum's class attribute


@dataclass(slots=True)
class StepResult:
    """Outcome of one control cycle.

    dq: effector joint velocities, rad/s, within all limits (zeros when not ok).
    delta_q: the per-cycle joint-position increment dq * dt, rad (what the original sent).
    q_next: full configuration after the increment (joints outside the effector unchanged).
    command: the composed command before the QP (states, per-member values).
    state / states: Control Basis state(s), see `ControlCommand`.
    solved: whether a QP solver ran (False when the command was already feasible and
        `skip_feasible` is on, or on failure before solving).
    """

    ok: bool
    status: StepStatus
    reason: str
    dq: np.ndarray
    delta_q: np.ndarray
    q_next: np.ndarray
    command: ControlCommand | None
    solved: bool = False

    @property
    def state(self) -> str:
        return self.command.state if self.command is not None else State.UNDEFINED.value

    @property
    def states(self) -> dict[str, State]:
        return self.command.states if self.command is not None else {}


class QPResolver:
    """Persistent QP turning commands of controllers on `effector` into limited joint velocities.

    Parameters
    ----------
    effector: the commanded joints (limits from it).
    dt: control period, s (default 0.005, 200 Hz): position limits hold after one step.
    solver: "osqp" (default), "daqp" or any name in `qpsolvers.available_solvers`.
    level_ratio: weight ratio between consecutive priority levels (default 1e-3).
    regularization: weight of ||dq - dq_cmd||^2 (keeps the QP strictly convex).
    skip_feasible: return dq_cmd without solving when it already satisfies every bound
        (it is then the exact optimum); the benchmark turns this off.
    eps: solver tolerance (osqp eps_abs/eps_rel).
    persistent: False sends osqp/daqp through qpsolvers' one-shot `solve_qp` too (rebuilt
        every step, as other solvers are): for comparison and debugging.
    fallback: when the solver fails (e.g. osqp's iteration limit on an ill-conditioned
        priority weighting), solve the box-constrained QP exactly by an active-set method in
        numpy instead; the result says so in `reason`.
    """

    def __init__(
        self,
        effector: Effector,
        dt: float = 0.005,
        solver: str = "osqp",
        *,
        level_ratio: float = 1e-3,
        regularization: float = 1e-6,
        skip_feasible: bool = True,
        eps: float = 1e-6,
        fallback: bool = True,
        persistent: bool = True,
    ):
        if not dt > 0:
            raise ValueError(f"dt: must be > 0 s, got {dt}")
        if solver not in qpsolvers.available_solvers:
            installed = ", ".join(qpsolvers.available_solvers)
            raise ValueError(f"solver: {solver!r} is not available; installed: {installed}")
        if not 0 < level_ratio <= 1:
            raise ValueError(f"level_ratio: must be in (0, 1], got {level_ratio}")
        self.effector = effector
        self.model = effector.model
        self.dt = float(dt)
        self.solver = solver
        self.level_ratio = float(level_ratio)
        self.regularization = float(regularization)
        self.skip_feasible = skip_feasible
        self.eps = float(eps)
        self.fallback = fallback
        self.persistent = persistent
        n = effector.size
        self._n = n
        # CSC order of a dense upper triangle: column by column, rows 0..j
        cols, rows = np.meshgrid(np.arange(n), np.arange(n))
        keep = rows <= cols
        self._csc_rows = rows.T[keep.T]
        self._csc_cols = cols.T[keep.T]
        self._osqp = None
        self._last_q: np.ndarray | None = None
        self._eye = np.eye(n)
        self._inv_dt = 1.0 / self.dt
        # limits pre-divided by dt (the effector's limits are fixed at construction)
        self._neg_vmax = -effector.velocity_limit
        with np.errstate(invalid="ignore"):
            self._lower_dt = effector.position_lower * self._inv_dt
            self._upper_dt = effector.position_upper * self._inv_dt
        self._daqp_sense = np.zeros(n, dtype=np.int32)
        self._daqp_A = np.zeros((0, n))
        # the same limits clamped to +-_BIG: bounds built from them are what solvers accept
        self._neg_vmax_s = np.maximum(self._neg_vmax, -_BIG)
        self._vmax_s = np.minimum(effector.velocity_limit, _BIG)
        # constants as arrays: an array product rounds exactly as the scalar one, and costs less
        self._inv_dt_vec = np.full(n, self._inv_dt)
        self._dt_vec = np.full(n, self.dt)
        self._csc_flat = self._csc_rows * n + self._csc_cols  # P.take(flat) = its upper CSC data
        # the QP's P is built in place in one buffer every cycle; `_P_diag` views its diagonal
        self._P = np.zeros((n, n))
        self._P_diag = self._P.ravel()[:: n + 1]
        # so are c and the bounds: a persistent daqp workspace then reads them where they are
        self._c = np.zeros(n)
        self._lo = np.zeros(n)
        self._hi = np.zeros(n)
        self._daqp_model = None
        self._daqp_data = None  # the arrays daqp's workspace was last given (kept alive)
        self._identity = identity(n)

    # ---------------------------------------------------------------- public
    def step(self, controller: Controller | Compound, q: np.ndarray) -> StepResult:
        """Update kinematics at `q` (full, shape (nq,)), evaluate `controller`, solve the QP.

        Returns a `StepResult`; use `result.delta_q` (per-cycle joint increment, rad, over the
        effector's joints) or `result.q_next` (full configuration). Wrong sizes raise
        ValueError (a programming error); everything that can happen at run time (NaN
        sensors or joint positions, solver failure) comes back in the result instead.
        """
        if controller.effector is not self.effector:
            raise ValueError(
                f"controller: commands effector {controller.effector.name!r}, "
                f"this QPResolver resolves {self.effector.name!r}"
            )
        model = self.model
        try:
            model.update(q)  # validates q (ValueError on a wrong size)
            q = model.q  # the validated float copy
            command = controller.evaluate(self.dt)
        except ValueError:
            raise  # programming errors (wrong sizes, bad wrench source) surface at once
        except Exception as exc:  # noqa: BLE001 - the loop must keep running
            return self._fail(q, None, StepStatus.INVALID_COMMAND, f"controller raised {exc!r}")
        return self._solve(command, q, model.q_finite)  # update() just checked q

    def bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """Velocity bounds (lower, upper), rad/s, for the next step from `q`; and a note."""
        lo, hi = np.empty(self._n), np.empty(self._n)
        return self._bounds(q, self._neg_vmax, self.effector.velocity_limit, lo, hi)[:3]

    def _bounds(self, q, neg_vmax, vmax, lo, hi):
        """(lo, hi, note, lo.tolist(), hi.tolist()), written into the arrays lo, hi (the
        lists serve the Python-side tests)."""
        eff = self.effector
        if eff._q_full:
            pos = q
        else:
            sl = eff._q_slice
            pos = q[sl] if sl is not None else eff.positions(q)
        pos_dt = pos * self._inv_dt_vec
        # position limits over the next step, then the speed limits
        np.subtract(self._lower_dt, pos_dt, out=lo)
        np.subtract(self._upper_dt, pos_dt, out=hi)
        np.maximum(lo, neg_vmax, out=lo)
        np.minimum(hi, vmax, out=hi)
        note = ""
        lo_l, hi_l = lo.tolist(), hi.tolist()
        if any(map(operator.gt, lo_l, hi_l)):
            bad = lo > hi
            pos = eff.positions(q)
            # already further outside a limit than one step can fix: go back at full speed
            above = bad & (pos > eff.position_upper)
            below = bad & ~above
            lo[above] = hi[above] = -vmax[above]
            lo[below] = hi[below] = vmax[below]
            names = [eff.joint_names[i] for i in np.flatnonzero(bad)]
            note = f"outside position limits, returning: {', '.join(names)}"
            lo_l, hi_l = lo.tolist(), hi.tolist()
        return lo, hi, note, lo_l, hi_l

    def solve(self, command: ControlCommand, q: np.ndarray) -> StepResult:
        """Resolve an already evaluated `command` at configuration `q`."""
        q = np.asarray(q, dtype=float)
        return self._solve(command, q, all_finite(q))

    def _solve(self, command: ControlCommand, q: np.ndarray, q_finite: bool) -> StepResult:
        n = self._n
        dq_cmd = command.dq
        if not q_finite:
            positions = self.effector.positions(q)
            names = self.effector.joint_names
            bad = [names[i] for i in np.flatnonzero(~np.isfinite(positions))]
            bad = bad or ["(joints outside the effector)"]
            reason = f"q: non-finite joint positions: {', '.join(bad)}; holding last command"
            return self._fail(q, command, StepStatus.INVALID_INPUT, reason)
        dq_l = dq_cmd.tolist() if dq_cmd.shape == (n,) else None
        if dq_l is None or not math.isfinite(sum(dq_l)):
            reason = "command is not a finite vector"
            return self._fail(q, command, StepStatus.INVALID_COMMAND, reason)
        # bounds clamped to +-_BIG (solvers want finite numbers; nothing moves at 1e20 rad/s)
        lo, hi, note, lo_l, hi_l = self._bounds(
            q, self._neg_vmax_s, self._vmax_s, self._lo, self._hi
        )
        feasible = all(map(operator.ge, dq_l, lo_l)) and all(map(operator.le, dq_l, hi_l))
        if self.skip_feasible and feasible:
            return self._ok(q, command, dq_cmd.copy(), note, solved=False)
        P, c = self._objective(command)
        # P = sum w A^T A + d I: a NaN/inf anywhere in it shows on its diagonal (sum of squares)
        if not math.isfinite(sum(self._P_diag.tolist()) + sum(c.tolist())):
            return self._fail(q, command, StepStatus.INVALID_COMMAND, "non-finite QP objective")
        try:
            x, status = self._solve_qp(P, c, lo, hi)
        except Exception as exc:  # noqa: BLE001 - never let a solver exception reach the loop
            x, status = None, f"raised {exc!r}"
        if x is None:
            # the bounds are a non-empty box (see `bounds`), so the QP is feasible and strictly
            # convex: an exact active-set pass in numpy recovers what the solver missed
            x = _box_active_set(P, c, lo, hi) if self.fallback else None
            if x is None:
                kind = StepStatus.INFEASIBLE if "infeasible" in status else StepStatus.SOLVER_FAILED
                return self._fail(q, command, kind, f"{self.solver}: {status}")
            note = f"{note}; " if note else ""
            note += f"{self.solver}: {status}; solved by the box active-set fallback"
        if feasible:
            # the unconstrained optimum (every level exact) is feasible, hence optimal: no
            # priority refinement, and no clipping (it is inside every bound already)
            return self._ok(q, command, dq_cmd.copy(), note, solved=True)
        strict = _lexicographic_on_active_set(command.levels, dq_cmd, lo, hi, x)
        if strict is dq_cmd:
            x = strict
        else:
            # bounds are active: make the weighted optimum exact (an iterative solver's x is
            # only eps-accurate), then keep the strict-priority point if it serves the dominant
            # level as well
            exact = _box_active_set(P, c, lo, hi)
            if exact is not None:
                x = exact
            if strict is not None and _lex_not_worse(command.levels, strict, x):
                x = strict
        dq = np.minimum(np.maximum(x, lo), hi)  # solver tolerance must never cross a limit
        return self._ok(q, command, dq, note, solved=True)

    # ---------------------------------------------------------------- internals
    def _objective(self, command: ControlCommand) -> tuple[np.ndarray, np.ndarray]:
        """(P, c) of the QP; P is this resolver's buffer, valid until the next call."""
        w = 1.0
        P = self._P  # sum of w A^T A over non-identity levels, built in place
        empty = True
        r = None  # sum of w A^T b over the levels (c = -r - w_dq dq_cmd)
        diag = 0.0  # weight added to P's diagonal (identity levels, the last level)
        w_dq = 0.0  # weight of the levels whose target is dq_cmd itself (folded into one term)
        eye = self._identity
        dq_cmd = command.dq
        for A, b in command.levels:
            if A is eye:  # joint-space rows (posture, limits): A^T A = I
                diag += w
                if b is dq_cmd:
                    w_dq += w
                else:
                    r = b * w if r is None else _add_scaled(r, w, b)
            elif A.shape[0]:
                At = A.T
                if empty:
                    # a C-ordered A^T: the plain product path, cheaper than the transposed
                    # view's (same sums, same order)
                    np.dot(At.copy(), A, out=P)
                    empty = False
                    if w != 1.0:
                        P *= w
                else:
                    P += w * At.dot(A)
                r_level = b.dot(A)  # A^T b
                if r is None:
                    r = r_level
                    if w != 1.0:
                        r *= w
                else:
                    r = _add_scaled(r, w, r_level)
            w *= self.level_ratio
        # the full command is the last, weakest level (it fixes what the levels leave free),
        # plus the regularisation, both pulling towards dq_cmd
        w_last = w + self.regularization
        diag += w_last
        w_dq += w_last
        c = np.multiply(dq_cmd, -w_dq, out=self._c)
        if r is not None:
            c -= r
        if empty:
            P.fill(0.0)
        self._P_diag += diag
        return P, c

    def _solve_qp(self, P, c, lo_s, hi_s):
        """Solve with bounds already finite (clamped to +-_BIG, see `_bounds`)."""
        if self.solver == "osqp" and self.persistent:
            return self._solve_osqp(P, c, lo_s, hi_s)
        if self.solver == "daqp" and self.persistent:
            # one persistent daqp workspace, its data updated every cycle; sense 0: every
            # bound is a plain inequality (daqp leaves the array unchanged)
            model = self._daqp_model
            data = self._daqp_data
            if model is None:
                import daqp

                model = daqp.Model()
                model.setup(P, c, self._daqp_A, hi_s, lo_s, self._daqp_sense)
            elif (
                data[0] is P and data[1] is c and data[2] is hi_s and data[3] is lo_s
                and _daqp_reads_in_place()
            ):
                # the workspace points at these very arrays, rewritten in place: a new H
                # refreshes its whole LDP form from them (f and the bounds included)
                model.update(H=P)
            else:
                model.update(H=P, f=c, bupper=hi_s, blower=lo_s)
            self._daqp_data = (P, c, hi_s, lo_s)
            x, _, flag, _ = model.solve()  # x: a fresh ndarray
            if flag < 1:
                self._daqp_model = None  # set up afresh next time
                return None, f"daqp exit flag {flag}"
            self._daqp_model = model
            return x, "solved"
        kwargs = {"verbose": False, "eps_abs": self.eps, "eps_rel": self.eps} if (
            self.solver == "osqp") else {}
        x = qpsolvers.solve_qp(P, c, lb=lo_s, ub=hi_s, solver=self.solver, **kwargs)
        return (None, "no solution") if x is None else (np.asarray(x), "solved")

    def _solve_osqp(self, P, c, lo, hi):
        import osqp

        Px = P.take(self._csc_flat)
        if self._osqp is None:
            n = self._n
            # build the dense upper-triangle pattern with ones, so that zeros in today's P
            # are not dropped from the sparsity structure updated in place later
            Pu = sp.csc_matrix(
                (np.ones_like(Px), (self._csc_rows, self._csc_cols)), shape=(n, n)
            )
            Pu.data[:] = Px
            self._osqp = osqp.OSQP()
            self._osqp.setup(
                Pu, c, sp.identity(n, format="csc"), lo, hi,
                verbose=False, polishing=False, warm_starting=True,
                eps_abs=self.eps, eps_rel=self.eps, max_iter=4000, check_termination=10,
            )
            # osqp >= 1.0 wraps its C solver in `_solver`; calling it directly skips the
            # wrapper's per-call bookkeeping (a SimpleNamespace of all info fields per solve)
            self._osqp_ext = getattr(self._osqp, "_solver", None)
            if not all(hasattr(self._osqp_ext, a) for a in ("update_data_vec", "solve", "info")):
                self._osqp_ext = None
        ext = self._osqp_ext
        if ext is not None:
            ext.update_data_vec(q=c, l=lo, u=hi)
            ext.update_data_mat(P_x=Px, P_i=None, A_x=None, A_i=None)
            ext.solve()
            info = ext.info
            x = ext.solution.x
        else:
            self._osqp.update(Px=Px, q=c, l=lo, u=hi)
            res = self._osqp.solve(raise_error=False)
            info, x = res.info, res.x
        self.last_solver_info = info
        if info.status_val not in (1, 2) or x is None or not all_finite(np.asarray(x)):
            self._osqp = None  # rebuild next time from a clean state
            return None, str(info.status)
        return np.array(x, dtype=float), "solved"

    def _ok(self, q, command, dq, note, solved):
        eff = self.effector
        delta_q = dq * self._dt_vec
        if eff._q_full:
            q_next = q + delta_q
        elif eff._additive:
            q_next = eff._advance(q.copy(), delta_q)  # q: a float array (step, solve)
        else:
            q_next = eff.apply(q, dq, self.dt)
        self._last_q = q_next
        return StepResult(True, _OK, note, dq, delta_q, q_next, command, solved)

    def _fail(self, q, command, status, reason):
        n = self._n
        q_arr = np.array(q, dtype=float)
        if not all_finite(q_arr):  # never hand NaN back: hold the last finite configuration
            q_arr = self._last_q.copy() if self._last_q is not None else np.nan_to_num(q_arr)
        return StepResult(False, status, reason, np.zeros(n), np.zeros(n), q_arr, command, False)


@cache
def _daqp_reads_in_place() -> bool:
    """Whether a daqp `Model` reads f and the bounds from the very arrays it was given (so
    that `update(H=...)` after rewriting them in place refreshes everything): probed once on
    a 2-variable QP, so that a daqp that copies its inputs falls back to full updates."""
    import daqp

    H, f = np.eye(2), np.zeros(2)
    lo, hi = np.full(2, -1.0), np.full(2, 1.0)
    model = daqp.Model()
    model.setup(H, f, np.zeros((0, 2)), hi, lo, np.zeros(2, dtype=np.int32))
    model.solve()
    # min 1/2 |x|^2 + f.x on the box: x = clip(-f) = (0.25, -1) once f and hi change
    f[:] = (-0.5, 3.0)
    hi[0] = 0.25
    model.update(H=H)
    x, _, flag, _ = model.solve()
    return flag >= 1 and bool(np.allclose(x, [0.25, -1.0], atol=1e-12))


def _within(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """lo <= x <= hi elementwise (False where anything is NaN); in Python, which at n ~ 7
    costs a fraction of numpy's comparisons plus reductions."""
    xs = x.tolist()
    return all(map(operator.ge, xs, lo.tolist())) and all(map(operator.le, xs, hi.tolist()))


def _add_scaled(r: np.ndarray, w: float, b: np.ndarray) -> np.ndarray:
    """r + w b, r updated in place (r is always this module's own array)."""
    r += b if w == 1.0 else b * w
    return r


def _lexicographic_on_active_set(levels, dq_cmd, lo, hi, x, tol=1e-5):
    """Strict-priority solution on the active set guessed from the weighted QP's solution.

    Joints at a bound in `x` stay there; the free joints solve the levels in order, each in
    the nullspace of the ones before (exact task priority), the last level being dq_cmd. A
    free joint that then leaves its box is fixed at the bound it crosses and the levels are
    solved again. Returns None if no feasible point is found that way.
    """
    if _within(dq_cmd, lo, hi):
        # the unconstrained optimum (every level exact) is feasible, hence optimal
        return dq_cmd
    at_lo = x <= lo + tol
    at_hi = (x >= hi - tol) & ~at_lo
    if not (at_lo | at_hi).any():
        return None  # the solver saw no active bound although dq_cmd violates one
    for _ in range(dq_cmd.size):
        z = _solve_levels_on_free(levels, dq_cmd, lo, hi, at_lo, at_hi)
        below, above = z < lo - 1e-9, z > hi + 1e-9
        if not (below.any() or above.any()):
            return z
        excess = np.where(below, lo - z, 0.0) + np.where(above, z - hi, 0.0)
        i = int(np.argmax(excess))
        at_lo[i], at_hi[i] = bool(below[i]), bool(above[i])
    return None


def _lex_not_worse(levels, z, x, rtol=1e-4):
    """Whether the strict solution z serves the dominant level no worse than x does (to
    `rtol`: x may be an iterative solver's answer, a little off its bounds). Only the first
    level decides: z is exact in priority order on its active set, x only weighted."""
    for A, b in levels:
        if A.shape[0] == 0:
            continue
        rz = float(np.linalg.norm(A @ z - b))
        rx = float(np.linalg.norm(A @ x - b))
        return rz <= rx + rtol * (1.0 + rx)
    return True


def _solve_levels_on_free(levels, dq_cmd, lo, hi, at_lo, at_hi):
    """Levels solved in priority order on the joints not fixed at a bound."""
    fixed = at_lo | at_hi
    z = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
    free = ~fixed
    nf = int(free.sum())
    if nf == 0:
        return z
    xf = np.zeros(nf)
    N = None  # projector onto what earlier levels left free (None: identity)
    z_fixed = z[fixed]
    for A, b in (*levels, (None, dq_cmd)):
        if A is None:
            r = (b - z)[free] - xf
            M = np.eye(nf) if N is None else N
            scale = np.sqrt(nf)
        else:
            if A.shape[0] == 0:
                continue
            Af = A[:, free]
            r = b - A[:, fixed] @ z_fixed - Af @ xf
            M = Af if N is None else Af @ N
            scale = np.sqrt((Af * Af).sum())
        u, s, vt = svd_thin(M)
        # rank relative to the level itself, not to what the projection left of it
        keep = s > 1e-9 * max(float(scale), 1e-300)
        if not keep.any():
            continue
        u, s, vt = u[:, keep], s[keep], vt[keep]
        step = vt.T @ ((u.T @ r) / s)
        xf = xf + (step if N is None else N @ step)
        N = (np.eye(nf) if N is None else N) - vt.T @ vt
        if keep.sum() >= nf or np.abs(N).max() < 1e-12:
            break  # nothing left free for lower levels
    z[free] = xf
    return z


def _box_active_set(P, c, lo, hi, tol=1e-10):
    """min 1/2 x^T P x + c^T x s.t. lo <= x <= hi for positive definite P (small n), exactly.

    Primal active-set method: solve on the free variables, fix the most violated bound, or
    release the bound whose multiplier has the wrong sign; None if it does not settle.
    """
    n = c.size
    try:
        x = np.linalg.solve(P, -c)
    except np.linalg.LinAlgError:
        return None
    at_lo, at_hi = x < lo, x > hi
    for _ in range(4 * n + 10):
        fixed = at_lo | at_hi
        free = ~fixed
        z = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
        if free.any():
            rhs = -(c[free] + P[np.ix_(free, fixed)] @ z[fixed])
            try:
                z[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
            except np.linalg.LinAlgError:
                return None
        below = free & (z < lo - tol)
        above = free & (z > hi + tol)
        if below.any() or above.any():
            # fix the variable that leaves the box furthest
            excess = np.where(below, lo - z, 0.0) + np.where(above, z - hi, 0.0)
            i = int(np.argmax(excess))
            at_lo[i], at_hi[i] = bool(below[i]), bool(above[i])
            continue
        g = P @ z + c  # KKT: g >= 0 on lower bounds, g <= 0 on upper bounds
        wrong = np.where(at_lo, -g, 0.0) + np.where(at_hi, g, 0.0)
        i = int(np.argmax(wrong))
        if wrong[i] <= 1e-9 * (1.0 + np.abs(g).max()):
            return np.minimum(np.maximum(z, lo), hi)
        at_lo[i] = at_hi[i] = False
    return None
