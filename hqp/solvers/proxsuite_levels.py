"""ProxSuite's dense QP as a ``LevelSolver`` (``hqp.core.contract``): one QP object per level
and shape, allocated once; ``update`` + a warm start from the level's previous result where
that converged; cold ``init`` in chunks of outer iterations, each followed by the polish
(``hqp.solvers.polish``), which certifies the exact optimum from ProxSuite's iterate as soon as
its active set is right.

The cascade's engine (``hqp.solvers.engine``) runs it with the settings below; ``hqp bench``'s
QP shoot-out runs it also as ProxSuite's plain API (no polish, one chunk of the whole budget).
How the settings were chosen, with the measurements, is in ``bench/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from proxsuite import proxqp

from hqp.core.contract import LevelAnswer, LevelQP
from hqp.solvers.polish import polish

#: Outer-iteration budget of the warm-started attempt before the cold retry.
WARM_MAX_ITER = 20
#: The cold solve runs in chunks of this many outer iterations, each followed by the polish,
#: which certifies the optimum from ProxSuite's iterate as soon as its active set is right:
#: ProxSuite's full budget (max_iter outer iterations) is spent only where that fails.
COLD_CHUNK = 10
#: Inner (Newton) iterations per outer one: with ProxSuite's default (1,500) one stalled warm
#: start can run for very many Newton steps although ``max_iter`` (outer) is bounded.
MAX_ITER_IN = 20
#: ProxSuite's factorisation of each level's KKT system. Its default for these sizes
#: (PrimalDualLDLT, updated row by row as the active set changes) took a median of 400-450
#: Newton steps per tick at random binding states, against 21-35 for PrimalLDLT (refactorised
#: each step: cheap at n = 7), which also left fewer levels unsolved and was faster; the shipped
#: scenarios' results are the same to the digit (the polish makes each level exact). Its row
#: updates also read out of bounds in C++ on one level sequence (an Eigen assertion in a debug
#: build).
DENSE_BACKEND = proxqp.dense.DenseBackend.PrimalLDLT
_DENSE = proxqp.dense.HessianType.Dense
_IG = proxqp.InitialGuess
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass(frozen=True)
class ProxSuiteSettings:
    """How ``ProxSuiteLevels`` runs ProxSuite (the defaults: the cascade's engine).

    Attributes:
        max_iter: outer iterations of a cold solve, over all its chunks.
        chunk: outer iterations per chunk of the cold solve (None: one chunk of ``max_iter``).
        warm: ``update`` + WARM_START_WITH_PREVIOUS_RESULT where the level's last answer
            converged, ``warm_max_iter`` outer iterations, before the cold solve.
        keep_scaling: the warm ``update`` keeps the preconditioner of the last ``init``.
        certify: polish each attempt's iterate (``hqp.solvers.polish``) and accept it where it
            gives the certified optimum.
        max_iter_in: inner (Newton) iterations per outer one.
        backend: ProxSuite's dense factorisation.
    """

    max_iter: int = 100
    chunk: int | None = COLD_CHUNK
    warm: bool = True
    warm_max_iter: int = WARM_MAX_ITER
    keep_scaling: bool = True
    certify: bool = True
    max_iter_in: int = MAX_ITER_IN
    backend: proxqp.dense.DenseBackend = DENSE_BACKEND

    @property
    def chunks(self) -> int:
        """How many chunks the cold solve has."""
        chunk = self.chunk or self.max_iter
        return -(-self.max_iter // chunk)


def proxsuite_qp(
    n_var: int, n_eq: int, n_in: int, box: bool, settings: ProxSuiteSettings | None = None
) -> proxqp.dense.QP:
    """A dense ProxSuite QP of that shape, with the cascade's settings."""
    settings = settings or ProxSuiteSettings()
    qp = proxqp.dense.QP(n_var, n_eq, n_in, box, _DENSE, settings.backend)
    s = qp.settings
    s.eps_rel, s.max_iter_in, s.verbose = 0.0, settings.max_iter_in, False
    # Each level QP is feasible and strictly convex (``hqp.solvers.cascade``), so a certificate
    # of infeasibility is always false; ProxSuite raised PRIMAL_INFEASIBLE on degenerate
    # feasible levels even at eps_primal_inf = 1e-14. A negative tolerance disables it.
    s.eps_primal_inf = s.eps_dual_inf = -1.0
    return qp


def proxsuite_args(qp: LevelQP) -> tuple:
    """``qp`` as ProxSuite's dense ``init`` and ``update`` take it: (P, c, A, b, C, l, u[, lb,
    ub]), the box only where there is one."""
    args = (qp.P, qp.c, qp.A, qp.b, qp.C, qp.l, qp.u)
    return args + ((qp.box_lower, qp.box_upper) if qp.box_lower is not None else ())


class ProxSuiteLevels:
    """ProxSuite's dense QP for each level of a cascade (a ``LevelSolver``): the objects, which
    level's last answer converged (a warm start), and ``solve``'s attempts."""

    name = "proxsuite"

    def __init__(self, settings: ProxSuiteSettings | None = None) -> None:
        self.settings = settings or ProxSuiteSettings()
        self._qps: dict[int, tuple[tuple, proxqp.dense.QP]] = {}  # level: (shape, QP)
        self._warm: set[int] = set()  # levels whose last answer converged
        self._run: dict[int, int] = {}  # level: chunks its last cold solve ran

    @property
    def warm_levels(self) -> frozenset[int]:
        """The levels whose next solve starts warm (their last answer converged)."""
        return frozenset(self._warm)

    def forget(self, level: int) -> None:
        self._warm.discard(level)

    def reset(self) -> None:
        """Forget every warm start: the next solves are cold."""
        self._warm.clear()

    def qp_object(self, level: int, qp: LevelQP) -> proxqp.dense.QP:
        """Level ``level``'s ProxSuite QP for the shape of ``qp`` (allocated on first use and
        where the shape changes)."""
        shape = (qp.n_var, qp.A.shape[0], qp.n_in, qp.box_lower is not None)
        held = self._qps.get(level)
        if held is None or held[0] != shape:
            held = self._qps[level] = (shape, proxsuite_qp(*shape, self.settings))
            self._warm.discard(level)
        return held[1]

    def _attempts(self, level: int, budget: int | None, resume: bool) -> list[str]:
        """warm (where the last answer converged), then cold in chunks up to max_iter, each
        chunk resuming from the last, at most ``budget`` chunks (0: the warm attempt alone);
        ``resume``: the chunks the last budgeted call of the level left."""
        chunks = self.settings.chunks
        cold = ["cold"] + ["resume"] * (chunks - 1)
        if resume:  # (from the cold solve's start where the budgeted call ran none of it)
            left = cold[self._run.get(level, 0) :]
            return left if budget is None else left[:budget]
        self._run[level] = 0
        warm = self.settings.warm and level in self._warm
        attempts = (["warm"] if warm else []) + cold
        return attempts if budget is None else attempts[: int(warm) + budget]

    def _start(self, qp: proxqp.dense.QP, attempt: str, args: tuple) -> None:
        """Set ``qp`` up for one attempt: ``warm`` (the previous result), ``cold`` (after
        ``cleanup``: without it a failed warm attempt fails the cold solve as well; the first
        chunk) or ``resume`` (the cold solve's next chunk)."""
        s, settings = qp.settings, self.settings
        chunk = settings.chunk or settings.max_iter
        if attempt == "warm":
            # (keep_scaling: the matrices change little from one tick to the next)
            qp.update(*args, update_preconditioner=not settings.keep_scaling)
            s.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
            s.max_iter = settings.warm_max_iter
        elif attempt == "cold":
            qp.cleanup()
            qp.init(*args)
            s.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
            s.max_iter = min(chunk, settings.max_iter)
        else:  # the cold solve goes on from where its last chunk stopped
            s.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
            s.max_iter = chunk

    def solve(
        self,
        level: int,
        qp: LevelQP,
        rank: int,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = False,
        zero_is_feasible: bool | None = None,
    ) -> LevelAnswer:
        """``qp`` to ProxSuite's tolerance ``eps`` (``eps_abs``), by the attempts of ``_attempts``
        (``feasible`` changes nothing here). WARM_START_WITH_PREVIOUS_RESULT needs a few Newton
        steps where the problem moves little between ticks, but can stall where it jumps; box
        duals cannot be passed as a warm start. With ``certify``, the polish after each attempt
        makes the answer the exact KKT point where its active set settles, and accepts a stalled
        attempt's answer when that makes it the certified optimum (feasible, multipliers of the
        right signs), so that the next chunk runs only where it does not. ``zero_is_feasible``: x
        = 0 meets every constraint (a lower level's rows, widened to contain it; None: checked on
        ``qp``), where the limits pinning joints at zero can make it the only feasible point, the
        vertex ProxSuite stalls at: the polish is tried from there, once."""
        obj = self.qp_object(level, qp)
        args = proxsuite_args(qp)
        obj.settings.eps_abs = eps
        its, status, residuals = 0, "PROXQP_NOT_RUN", (0.0, 0.0)
        if zero_is_feasible is None:
            zero_is_feasible = _zero_is_feasible(qp)
        tried_zero = resume or not zero_is_feasible
        for attempt in self._attempts(level, budget, resume):
            if attempt != "warm":
                self._run[level] = 1 if attempt == "cold" else self._run.get(level, 0) + 1
            self._start(obj, attempt, args)
            obj.solve()
            info, x = obj.results.info, obj.results.x
            its, status = its + int(info.iter), info.status.name
            finite = bool(np.all(np.isfinite(x)))
            converged = info.status == _SOLVED and finite
            if converged:
                self._warm.add(level)
            else:
                self._warm.discard(level)
            residuals = float(info.pri_res), float(info.dua_res)
            if not finite:
                continue
            exact = polish(qp, rank, x) if self.settings.certify else None
            if converged or exact is not None:
                z = np.array(x) if exact is None else exact
                return LevelAnswer(z, its, status, converged, residuals=residuals)
            if self.settings.certify and not tried_zero:
                tried_zero = True
                exact = polish(qp, rank, np.zeros(qp.n_var))
                if exact is not None:
                    return LevelAnswer(exact, its, status, False, residuals=residuals)
        return LevelAnswer(None, its, status, residuals=residuals)


def _zero_is_feasible(qp: LevelQP) -> bool:
    """x = 0 meets ``qp``'s equalities, rows and box."""
    rows = qp.l is None or qp.u is None or bool(np.all(qp.l <= 0.0) and np.all(qp.u >= 0.0))
    lb, ub = qp.box_lower, qp.box_upper
    box = lb is None or ub is None or bool(np.all(lb <= 0.0) and np.all(ub >= 0.0))
    return bool(np.all(qp.b == 0.0)) and rows and box
