"""A guarded call of NLopt: its quirks handled in one place.

NLopt 2.x (python bindings) quirks handled here:

* the objective must fill ``grad[:]`` in place (assigning a new array to ``grad`` is silently lost
  and the solver "converges" after one evaluation);
* errors are ``nlopt.runtime_error`` / ``nlopt.invalid_argument`` / ``nlopt.RoundoffLimited`` /
  ``nlopt.ForcedStop`` (often with empty messages, and not all subclasses of ``RuntimeError``);
* after an exception the optimizer's x is lost, so the best (feasible) x seen is kept here;
* hitting ``maxeval`` raises nothing (result code 5), so ``maxeval`` and ``ftol_rel`` are always set.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from collections.abc import Callable, Sequence

import numpy as np

log = logging.getLogger(__name__)

RESULT_NAMES = {
    1: "success", 2: "stopval_reached", 3: "ftol_reached", 4: "xtol_reached", 5: "maxeval_reached",
    6: "maxtime_reached", -1: "failure", -2: "invalid_args", -3: "out_of_memory", -4: "roundoff_limited",
    -5: "forced_stop",
}


@dataclass(frozen=True)
class Solution:
    x: np.ndarray
    f: float
    status: str
    nevals: int


def minimize(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, *,
             lower: np.ndarray | None = None, upper: np.ndarray | None = None,
             inequalities: Sequence[Callable[[np.ndarray], tuple[float, np.ndarray]]] = (),
             algorithm: str = "LD_SLSQP", maxeval: int = 200, ftol_rel: float = 1e-7,
             xtol_rel: float = 1e-8, constraint_tol: float = 1e-8) -> Solution:
    """Minimise ``fun`` (returning value and gradient) with NLopt, keeping the best feasible x.

    ``inequalities`` are functions ``c(x) -> (value, grad)`` required to be ``<= 0``.
    ``algorithm`` is an NLopt name such as ``"LD_SLSQP"``, ``"LD_LBFGS"``, ``"LD_MMA"`` or
    ``"AUGLAG:LD_LBFGS"`` (augmented Lagrangian around a local solver, for constraints with
    LBFGS).
    """
    import nlopt

    x0 = np.asarray(x0, dtype=float).copy()
    n = len(x0)
    if maxeval <= 0:
        raise ValueError("maxeval must be positive (NLopt would run unbounded)")
    best = {"x": x0.copy(), "f": np.inf, "n": 0}

    def feasible(x):
        return all(c(x)[0] <= constraint_tol * 10 for c in inequalities)

    def objective(x, grad):
        value, g = fun(x)
        if grad.size > 0:
            grad[:] = g  # in place: NLopt keeps its own array
        best["n"] += 1
        if np.isfinite(value) and value < best["f"] and (not inequalities or feasible(x)):
            best.update(x=np.array(x, copy=True), f=float(value))
        return float(value)

    def wrap(c):
        def con(x, grad):
            value, g = c(x)
            if grad.size > 0:
                grad[:] = g
            return float(value)
        return con

    if inequalities and algorithm in ("LD_LBFGS", "LD_TNEWTON", "LD_VAR1", "LD_VAR2", "LN_BOBYQA",
                                      "LN_NELDERMEAD", "LN_SBPLX", "LN_NEWUOA_BOUND", "LN_PRAXIS"):
        algorithm = "AUGLAG:" + algorithm  # these take no constraints themselves (NLopt: invalid_argument)
    if ":" in algorithm:
        outer, inner = algorithm.split(":")
        opt = nlopt.opt(getattr(nlopt, outer), n)
        local = nlopt.opt(getattr(nlopt, inner), n)
        local.set_ftol_rel(ftol_rel)
        local.set_xtol_rel(xtol_rel)
        local.set_maxeval(maxeval)
        opt.set_local_optimizer(local)
    else:
        opt = nlopt.opt(getattr(nlopt, algorithm), n)
    opt.set_min_objective(objective)
    if lower is not None:
        opt.set_lower_bounds(np.asarray(lower, dtype=float))
    if upper is not None:
        opt.set_upper_bounds(np.asarray(upper, dtype=float))
    for c in inequalities:
        opt.add_inequality_constraint(wrap(c), constraint_tol)
    opt.set_ftol_rel(ftol_rel)
    opt.set_xtol_rel(xtol_rel)
    opt.set_maxeval(int(maxeval))
    lo = -np.inf * np.ones(n) if lower is None else np.asarray(lower, float)
    hi = np.inf * np.ones(n) if upper is None else np.asarray(upper, float)
    start = np.clip(x0, lo, hi)
    status = "unknown"
    try:
        opt.optimize(start)
        status = RESULT_NAMES.get(opt.last_optimize_result(), str(opt.last_optimize_result()))
    except nlopt.RoundoffLimited:
        status = "roundoff_limited"
    except nlopt.ForcedStop:
        status = "forced_stop"
    except (nlopt.runtime_error, nlopt.invalid_argument, RuntimeError, ValueError) as e:
        status = f"error: {type(e).__name__} {e}".strip()
        log.debug("NLopt %s stopped with %s; keeping the best x seen", algorithm, status)
    if not np.isfinite(best["f"]):  # nothing feasible was seen: return the start
        value, _ = fun(start)
        best.update(x=start, f=float(value))
    return Solution(x=best["x"], f=best["f"], status=status, nevals=best["n"])
