"""Calibration by gradient: fit estimated ([est.]) Design fields to measured speed data.

Data: rows of (direction, load_N, frequency_Hz, speed_mm_s) -- speed-versus-frequency curves at a
few loads, or speed-versus-load curves at fixed frequencies. Model: the plain run of
:func:`jaxworm.engine.batch.run_points` at each row's operating point (not the peak over frequency: the
data say at which frequency they were taken).

Fit: Levenberg-Marquardt on the residuals r_i = v_model_i - v_data_i (mm/s) in the logarithms of the
parameters (every one is a positive scale; log space makes the steps relative and the Jacobian
columns comparable). (scipy.optimize.least_squares was tried and not kept: see the comment at
``_lm``.) The Jacobian is :mod:`jaxworm.studies.design.gradients`' central differences (one vmapped
batch of 2 p + 1 runs per data row per iteration; the smoothed slope, see that module). The report
gives the fitted values, their standard errors from s^2 (J^T J)^-1 and the correlation matrix --
identifiability is in the correlations -- and the residuals.

Default parameters (:data:`DEFAULT_PARAMETERS`): the HUSM operating torque and speed levels and the
bond-layer stiffness. Each moves the speed-frequency curves differently -- the speed level scales
how fast the nuts can follow (the high-frequency fall), the torque level sets the release load P1
and how the speed falls with load, the bond layers the stack's loaded stroke -- so together they are
identifiable from curves at two or more loads; the stroke-frequency slope and the contact adjustment
can be added (``params``) but correlate with them.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from jaxworm.engine.plans import RunConfig
from jaxworm.physics import factors as fct
from jaxworm.physics.design import Design
from jaxworm.physics.model import direction_weight

from ..sweeps.sampling import sample
from . import gradients as grd

DEFAULT_PARAMETERS = ("husm_free_speed_rpm", "bond_layer_stiffness_N_per_m")
DATA_COLUMNS = ("direction", "load_N", "frequency_Hz", "speed_mm_s")


@dataclasses.dataclass
class Data:
    """Measured operating points: arrays of one length."""

    direction: np.ndarray  # "push" / "pull"
    load_N: np.ndarray
    frequency_Hz: np.ndarray
    speed_mm_s: np.ndarray

    def __post_init__(self):
        n = len(self.load_N)
        for name in ("direction", "frequency_Hz", "speed_mm_s"):
            if len(getattr(self, name)) != n:
                raise ValueError("data columns must have one length")
        if n == 0:
            raise ValueError("no data rows")
        for d in self.direction:
            direction_weight(str(d))
        if np.any(~np.isfinite(self.load_N)) or np.any(self.load_N < 0):
            raise ValueError("load_N must be finite and >= 0")
        if np.any(~(self.frequency_Hz > 0)) or np.any(~np.isfinite(self.frequency_Hz)):
            raise ValueError("frequency_Hz must be finite and > 0")
        if np.any(~np.isfinite(self.speed_mm_s)):
            raise ValueError("speed_mm_s must be finite")

    @property
    def push(self) -> np.ndarray:
        return np.array([direction_weight(str(d)) for d in self.direction])


def read_data(path) -> Data:
    """Read a CSV with columns direction, load_N, frequency_Hz, speed_mm_s (a clear error otherwise)."""
    path = Path(path)
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in DATA_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; need {', '.join(DATA_COLUMNS)}")
        rows = list(reader)
    try:
        return Data(np.array([r["direction"].strip() for r in rows]), np.array([float(r["load_N"]) for r in rows]),
                    np.array([float(r["frequency_Hz"]) for r in rows]),
                    np.array([float(r["speed_mm_s"]) for r in rows]))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_data(path, data: Data) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(DATA_COLUMNS)
        for row in zip(data.direction, data.load_N, data.frequency_Hz, data.speed_mm_s):
            w.writerow([row[0], f"{row[1]:g}", f"{row[2]:g}", f"{row[3]:.6g}"])


def check_params(params: Sequence[str], design: Design) -> None:
    for p in params:
        if p not in grd.ALL_FIELDS:
            raise ValueError(f"unknown Design field {p!r}")
        if not float(getattr(design, p)) > 0:
            raise ValueError(f"{p} must be positive to be fitted in log space")


def model_speeds(design: Design, data: Data, config: RunConfig = grd.DEFAULT_CONFIG) -> np.ndarray:
    """Model speed (mm/s) at every data row (plain steady runs)."""
    n = len(data.load_N)
    base = grd.base_batch(design, n)
    theta = data.frequency_Hz[:, None]
    res = grd.plain_values(base, theta, data.push, data.load_N, to_design=grd.FieldMap(()), config=config)
    return 1e3 * res["speed_m_per_s"]


def synthetic_data(design: Design, loads_N, frequencies_Hz, *, direction: str = "push", noise_mm_s: float = 0.0,
                   noise_rel: float = 0.0, seed: int = 0, config: RunConfig = grd.DEFAULT_CONFIG) -> Data:
    """Data the model itself produces for ``design`` on a (load x frequency) grid, with optional noise."""
    ll, ff = np.meshgrid(np.asarray(loads_N, float), np.asarray(frequencies_Hz, float), indexing="ij")
    data = Data(np.full(ll.size, direction), ll.ravel(), ff.ravel(), np.zeros(ll.size))
    v = model_speeds(design, data, config)
    rng = np.random.default_rng(seed)
    v = v * (1.0 + noise_rel * rng.standard_normal(v.size)) + noise_mm_s * rng.standard_normal(v.size)
    return dataclasses.replace(data, speed_mm_s=v)


def fit(data: Data, *, params: Sequence[str] = DEFAULT_PARAMETERS, design: Design | None = None,
        start: Mapping[str, float] | None = None, config: RunConfig = grd.DEFAULT_CONFIG, iterations: int = 12,
        rel_step: float = grd.DEFAULT_REL_STEP, lower: float = 0.1, upper: float = 10.0, tol: float = 1e-4,
        screen: int = 0, screen_span: float = 2.0, starts: int = 1, seed: int = 0,
        log: Callable[[dict], None] | None = None) -> dict:
    """Levenberg-Marquardt fit of ``params`` (Design fields, in log space) to ``data``.

    ``design`` is the starting design (the prototype by default), ``start`` overrides some starting
    values; each parameter stays within [``lower``, ``upper``] times its starting value. The sum of
    squares can have more than one minimum (a speed peak moves past a data frequency as the motor
    parameters change), so ``screen`` > 0 first evaluates that many Latin-hypercube points within
    ``screen_span`` times the start either way (plain runs) and LM runs from the ``starts`` best
    points found (the start included); the lowest minimum wins. Returns the fitted values, standard
    errors, correlations, residuals, the iteration log of the winning start, every start's end (and why
    it ``stopped`` early, if it did: a point with no speed or no derivative, outside the model) and
    ``runs``, the simulated runs in all (screening, Jacobians and trial steps). ``at_bound`` names the
    parameters that end on a bound and ``dof`` is the rows less the parameters not on one: a
    parameter on a bound, and every parameter when ``dof`` is 0, gets no standard error (NaN). A starting
    design outside the model (:func:`jaxworm.physics.factors.check_factors`) is a ``ValueError`` naming
    its limits.
    """
    from jaxworm.physics.prototype import PROTOTYPE

    d0 = PROTOTYPE if design is None else design
    if start:
        d0 = d0.replace(**{k: float(v) for k, v in start.items()})
    params = tuple(params)
    check_params(params, d0)
    problems = fct.check_factors(None, base=d0, envelope="fixed")  # the start as given (no envelope regrown)
    if problems:
        raise ValueError("the starting design is outside the model: " + "; ".join(problems))
    if screen > 0 and not screen_span > 1.0:
        raise ValueError(f"screen_span must be > 1 (the box is start / span .. start x span), got {screen_span}")
    n, k = len(data.load_N), len(params)
    if n < k:
        raise ValueError(f"{n} data rows cannot determine {k} parameters")
    fmap = grd.FieldMap(params)
    base = grd.base_batch(d0, n)
    push = data.push
    p_start = np.array([float(getattr(d0, p)) for p in params])
    log_lo, log_hi = np.log(p_start * lower), np.log(p_start * upper)
    q = np.log(p_start)
    runs = 0

    def evaluate(qq, jac: bool):
        nonlocal runs
        runs += n * (2 * k + 1 if jac else 1)
        theta = np.concatenate([np.tile(np.exp(qq), (n, 1)), data.frequency_Hz[:, None]], 1)
        if jac:
            r = grd.central_differences(base, theta, push, data.load_N, to_design=fmap, rel_step=rel_step,
                                        config=config, columns=range(k))
            J = 1e3 * r["d_speed"][:, :k] * np.exp(qq)[None, :]  # mm/s per unit log parameter
        else:
            r = grd.plain_values(base, theta, push, data.load_N, to_design=fmap, config=config)
            J = None
        resid = 1e3 * r["speed_m_per_s"] - data.speed_mm_s
        return resid, J, r["status"]

    candidates = [q]
    screened = []
    if screen > 0:
        span = np.log(screen_span)
        qs = sample("lhs", screen, np.stack([q - span, q + span], 1), seed)
        theta = np.concatenate([np.repeat(np.exp(qs), n, axis=0), np.tile(data.frequency_Hz, screen)[:, None]], 1)
        r = grd.plain_values(grd.base_batch(d0, screen * n), theta, np.tile(push, screen),
                             np.tile(data.load_N, screen), to_design=fmap, config=config)
        runs += screen * n
        res_s = (1e3 * r["speed_m_per_s"]).reshape(screen, n) - data.speed_mm_s[None, :]
        costs = np.where(np.all(np.isfinite(res_s), 1), np.sum(res_s**2, 1), np.inf)
        order = np.argsort(costs)
        screened = [{"rms_mm_s": float(np.sqrt(costs[i] / n)), **dict(zip(params, np.exp(qs[i]).tolist()))}
                    for i in order[:max(starts, 1)]]
        candidates += [qs[i] for i in order[:max(starts - 1, 0)]]
    ends = []
    for c, q0 in enumerate(candidates):
        out = _lm(evaluate, q0, n, params, iterations, log_lo, log_hi, tol, log, c)
        ends.append(out)
    best = min(ends, key=lambda e: e["cost"])
    q, resid, J, status, history, cost = (best[key] for key in ("q", "resid", "J", "status", "history", "cost"))
    at_bound = _at_bounds(q, log_lo, log_hi, params)
    cov, dof = _covariance(J, cost, n, [p not in at_bound for p in params])
    se_log = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_log, se_log)
    values = np.exp(q)
    return {
        "params": list(params),
        "start": dict(zip(params, p_start.tolist())),
        "fitted": dict(zip(params, values.tolist())),
        "std_error_rel": dict(zip(params, se_log.tolist())),  # standard error of log(value) ~ relative
        "dof": dof,
        "at_bound": at_bound,
        "correlation": corr.tolist(),
        "rms_mm_s": float(np.sqrt(cost / n)),
        "residuals": [{"direction": str(d), "load_N": float(ld), "frequency_Hz": float(f), "speed_mm_s": float(v),
                       "model_mm_s": float(v + r), "residual_mm_s": float(r), "status": int(s)}
                      for d, ld, f, v, r, s in zip(data.direction, data.load_N, data.frequency_Hz, data.speed_mm_s,
                                                   resid, status)],
        "history": history,
        "screened": screened,
        "starts": [{"start": dict(zip(params, np.exp(e["q0"]).tolist())),
                    "end": dict(zip(params, np.exp(e["q"]).tolist())), "rms_mm_s": float(np.sqrt(e["cost"] / n)),
                    "stopped": e["stopped"]}
                   for e in ends],
        "runs": runs,
    }


def _at_bounds(q, log_lo, log_hi, params) -> dict:
    """{parameter: "lower" | "upper"} for each log parameter that ends on a bound (every step is clipped
    to the bounds, so a parameter the data push past one sits on it)."""
    tol = 1e-9 * np.maximum(1.0, np.abs(q))
    out = {}
    for p, qi, lo, hi, t in zip(params, q, log_lo, log_hi, tol):
        if qi <= lo + t:
            out[p] = "lower"
        elif qi >= hi - t:
            out[p] = "upper"
    return out


def _covariance(J, cost: float, n: int, free) -> tuple[np.ndarray, int]:
    """Covariance of the log parameters, (J_f^T J_f)^-1 s^2 over the ``free`` ones, and its degrees of freedom.

    A parameter held on a bound is not estimated there (the data would move it further; the local
    curvature says nothing of where it would end), so it gets no error and takes no degree of
    freedom; s^2 = cost / (n - free parameters) needs more rows than free parameters, else every
    error is undetermined (NaN) rather than the 0 an exact fit of too few rows would give.
    """
    k = J.shape[1]
    free = np.asarray(free, bool)
    dof = int(n - free.sum())
    cov = np.full((k, k), np.nan)
    if dof > 0 and free.any():
        Jf = J[:, free]
        try:
            inv = np.linalg.inv(Jf.T @ Jf)
        except np.linalg.LinAlgError:  # a parameter the data do not see
            return cov, dof
        cov[np.ix_(free, free)] = cost / dof * inv
    return cov, dof


def _cost(resid) -> float:
    """The sum of squares; inf where a row has no speed (a run outside the model: no usable point)."""
    c = float(resid @ resid)
    return c if np.isfinite(c) else math.inf


# Why this loop and not scipy.optimize.least_squares (trust-region reflective on the same bounds and
# Jacobian): runs of the model fail (statuses other than ok) in parts of parameter space. This loop
# rejects a step whose runs fail and raises lambda. In least_squares a failed run next to an accepted
# point puts a NaN into the finite-difference Jacobian, and it raises; with those entries zeroed its
# trust region collapses on the failed trial runs and it stops far above the residual this loop reaches.
def _lm(evaluate, q, n, params, iterations, log_lo, log_hi, tol, log, label):
    """Levenberg-Marquardt from ``q``: the end point, its residuals, Jacobian and history, and why it
    ``stopped`` early ("" where it converged or ran its iterations). A point whose residuals or
    derivatives are not all finite (a run, or a difference run, outside the model) ends the start there:
    a step from it would be no number."""
    q0 = q
    lam = 1e-2
    resid, J, status = evaluate(q, True)
    cost = _cost(resid)
    stopped = ""
    history = [{"start": label, "iteration": 0, **dict(zip(params, np.exp(q).tolist())),
                "rms_mm_s": float(np.sqrt(cost / n)), "lambda": lam}]
    if log:
        log(history[-1])
    for it in range(1, iterations + 1):
        if not np.isfinite(cost):
            stopped = "no speed at every row (a run outside the model)"
            break
        if not np.all(np.isfinite(J)):
            stopped = "no derivative at every row (a run of the differences outside the model)"
            break
        A = J.T @ J
        g = J.T @ resid
        accepted = False
        for _ in range(6):
            step = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
            q_new = np.clip(q + step, log_lo, log_hi)
            r_new, _, _ = evaluate(q_new, False)
            c_new = _cost(r_new)
            if c_new < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            break
        rel_change = float(np.max(np.abs(q_new - q)))
        q, lam = q_new, max(lam / 10.0, 1e-6)
        improvement = (cost - c_new) / max(cost, 1e-30)
        resid, J, status = evaluate(q, True)
        cost = _cost(resid)
        history.append({"start": label, "iteration": it, **dict(zip(params, np.exp(q).tolist())),
                        "rms_mm_s": float(np.sqrt(cost / n)), "lambda": lam})
        if log:
            log(history[-1])
        if rel_change < tol or improvement < 1e-6:
            break
    return {"q0": q0, "q": q, "resid": resid, "J": J, "status": status, "history": history, "cost": cost,
            "stopped": stopped}
