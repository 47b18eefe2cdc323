"""Design to a requirement: the lightest (or shortest) buildable design that reaches a speed at a load.

A designer starts from a requirement -- move this load at this speed -- and wants the smallest actuator
that meets it::

    minimise   M(x)  (the total mass; or L(x), the length over both casings)
    over       x in [lo, hi] (the continuous design factors), one drive frequency per model
    subject to v(x, f; F) >= V              (the peak speed at the load F; with ``robust``, the smooth
                                             q-quantile of the speed over drawn models, each at its own
                                             frequency: jaxworm.studies.analyses.robust.statistic)
               every limit of jaxworm.physics.limits at F (the design can be built), and the settling
               margin of jaxworm.studies.design.optimize

for each tube material, by :func:`jaxworm.studies.analyses.robust.search` (Adam on the augmented Lagrangian,
the speed's derivatives central differences of the steady runs, every (design +- h, model) run in one
batch; the mass and length are exact jax derivatives). The start is the lightest design of a
Latin-hypercube screening that meets the requirement and can be built, or the fastest when none does.

The answer is verified as a designer would check it: the candidates the search found (lightest first)
are run again by a plain peak search over frequency at the load -- in the nominal model, and with
``robust`` in every drawn model (:func:`jaxworm.studies.analyses.robust.evaluate`, the q-quantile of the peak
speeds) -- and their limits evaluated as ``jaxworm check`` does; the first that reaches the speed and
can be built is the design. When none does, the result says why: the fastest verified design's speed,
or that none could be built.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

from jaxworm.physics import factors as fct
from jaxworm.physics.design import Design

from . import robust as rb

#: What a design can be made small in.
MINIMIZE = ("mass", "length")
#: Feasible iterates of each material's search verified by plain runs, lightest first.
VERIFY_CANDIDATES = 4


@functools.lru_cache(maxsize=8)
def _measure_fn(names: tuple[str, ...], envelope: str, what: str):
    """A jitted (value, gradient) of the mass (kg) or length (m) of the design of factors x on a base."""
    import jax

    from jaxworm.physics import geometry

    def g(base, x):
        d = fct.apply_factors(base, dict(zip(names, x)), envelope=envelope)
        return geometry.total_mass_kg(d) if what == "mass" else geometry.screw_length_m(d)

    return jax.jit(jax.value_and_grad(g, argnums=1))


def measure(base: Design, names, x, what: str = "mass",
            envelope: str = fct.DEFAULT_ENVELOPE) -> tuple[float, np.ndarray]:
    """The mass (kg) or length (m) of the design of factors ``x`` on ``base`` and its gradient in x."""
    import jax.numpy as jnp

    if what not in MINIMIZE:
        raise ValueError(f"minimise one of {', '.join(MINIMIZE)}, not {what!r}")
    value, grad = _measure_fn(tuple(names), envelope, what)(base, jnp.asarray(x, float))
    return float(value), np.asarray(grad)


@dataclasses.dataclass(frozen=True)
class Requirement:
    """Reach ``speed_mm_s`` at the problem's load, as small in ``minimize`` as can be built; with
    ``robust`` in the ``quantile`` of the drawn models (``statistic`` as
    :func:`jaxworm.studies.analyses.robust.statistic`)."""

    speed_mm_s: float
    minimize: str = "mass"
    robust: bool = False
    quantile: float = rb.DEFAULT_QUANTILE
    statistic: str = "quantile"

    def __post_init__(self):
        if not (math.isfinite(self.speed_mm_s) and self.speed_mm_s > 0):
            raise ValueError(f"the required speed must be a finite number > 0 mm/s, got {self.speed_mm_s}")
        if self.minimize not in MINIMIZE:
            raise ValueError(f"minimise one of {', '.join(MINIMIZE)}, not {self.minimize!r}")
        if not 0.0 < self.quantile < 1.0:
            raise ValueError(f"the quantile must lie strictly between 0 and 1, got {self.quantile}")
        if self.statistic not in rb.STATISTICS:
            raise ValueError(f"unknown statistic {self.statistic!r}; use one of {', '.join(rb.STATISTICS)}")


def speed_objective(req: Requirement, base: Design, names, envelope: str, weights) -> rb.Objective:
    """Minus the mass (or length) relative to ``base``'s, with the speed requirement as the constraint
    (V - v) / V <= 0, v the speed statistic over the models (one model: its speed)."""
    ref, _ = measure(base, names, np.ones(len(names)), req.minimize, envelope)
    w = np.asarray(weights, float)
    target = 1e-3 * req.speed_mm_s

    def fn(r, x):
        size, d_size = measure(base, names, x, req.minimize, envelope)
        v = np.nan_to_num(r["speed_m_per_s"], nan=0.0)
        dv = r["d_speed"]
        if w.size == 1:
            stat, a = float(v[0]), np.ones(1)
        else:
            stat, a = rb.statistic(v, w, req.quantile, req.statistic)
        g = (target - stat) / target
        return (-size / ref, -d_size / ref, np.zeros(v.size),
                [("speed", g, -(a @ dv[:, :-1]) / target, -(a * dv[:, -1]) / target)],
                {"speed_mm_s": 1e3 * stat, req.minimize: size})

    return rb.Objective(fn)


def screen(problem, req: Requirement, runs: int, *, seed: int = 0, base: Design | None = None) -> dict | None:
    """The start of a search: the smallest design of a Latin-hypercube screening of ``runs`` plain runs
    at (factors, frequency) in the nominal model that reaches the speed and can be built, else the
    fastest buildable one (None when no sample could be built)."""
    import jax
    import jax.numpy as jnp

    from jaxworm.engine.observables import usable_status
    from jaxworm.physics import limits
    from jaxworm.physics.model import direction_weight
    from jaxworm.physics.prototype import PROTOTYPE

    from ..design import gradients as grd
    from ..sweeps.sampling import sample, unit_box

    p = problem
    b0 = PROTOTYPE if base is None else base
    base_m = fct.apply_factors(b0, None, p.material) if p.material is not None else b0
    names = p.names
    fmap = grd.FactorMap(names, p.envelope)
    u = sample("lhs", runs, unit_box(len(names) + 1), seed)
    x = p.lo + u[:, :-1] * (p.hi - p.lo)
    lf = np.log(p.frequency_bounds_Hz)
    f = np.exp(lf[0] + u[:, -1] * (lf[1] - lf[0]))
    res = grd.plain_values(grd.base_batch(base_m, runs), np.concatenate([x, f[:, None]], 1),
                           direction_weight(p.direction), p.load_N, to_design=fmap, config=p.config)
    designs = jax.vmap(fmap)(grd.base_batch(base_m, runs), jnp.asarray(x))
    ok = np.array(limits.summary(designs, float(p.load_N))["buildable"], bool) & usable_status(res["status"])
    speed = np.where(ok, 1e3 * res["speed_m_per_s"], -np.inf)
    if not np.any(np.isfinite(speed)):
        return None
    sizes = np.array([measure(base_m, names, xi, req.minimize, p.envelope)[0] for xi in x])
    meets = np.isfinite(speed) & (speed >= req.speed_mm_s)
    i = int(np.argmin(np.where(meets, sizes, np.inf))) if meets.any() else int(np.argmax(speed))
    return {"factors": {n: float(v) for n, v in zip(names, x[i])}, "frequency_Hz": float(f[i]),
            "speed_mm_s": float(speed[i]), req.minimize: float(sizes[i]), "meets": bool(meets[i]), "runs": runs}


def verify(problem, req: Requirement, candidates: Sequence[dict], *, ensemble: rb.Ensemble | None = None,
           points=None, base: Design | None = None, config=None, grid_Hz=None) -> list[dict]:
    """Each candidate (``{"factors": ..., "material": ...}``) run by a plain peak search at the load in
    the nominal model (and with ``ensemble`` in every drawn model, its speeds' weighted ``quantile``
    under the likelihood of ``points`` when given, else of the ensemble's own conditioning runs) and
    its limits as ``jaxworm check`` gives them. Adds ``speed_mm_s`` (nominal), ``speed_statistic_mm_s``
    (the speed the requirement is judged by), ``mass_kg``, ``length_m``, ``buildable``,
    ``binding_limit``, ``min_margin`` and ``meets``."""
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ
    from jaxworm.physics import limits
    from jaxworm.physics.prototype import PROTOTYPE

    from . import uncertainty as unc

    b0 = PROTOTYPE if base is None else base
    grid = DEFAULT_GRID_HZ if grid_Hz is None else grid_Hz
    cands = [rb.Candidate.of(f"candidate {i + 1}", c["factors"], c.get("material")) for i, c in enumerate(candidates)]
    ens = ensemble if ensemble is not None else rb.Ensemble((), np.zeros((0, 0)), (), 0, False)
    ev = rb.evaluate(cands, problem.load_N, ens, config=config or problem.config, grid_Hz=grid,
                     envelope=problem.envelope, base=b0, points=points if ensemble is not None else ())
    weights = ev.weights("likelihood") if ensemble is not None else None
    out = []
    for i, (c, cand) in enumerate(zip(candidates, cands)):
        d = cand.design(b0, problem.envelope)
        rows = limits.table(d, float(problem.load_N))
        broken = sorted((r for r in rows if not r["holds"]), key=lambda r: r["margin"])
        nearest = min(rows, key=lambda r: r["margin"])
        v_nom = float(ev.nominal_speed_mm_s[i])
        stat = v_nom
        if weights is not None and weights.sum() > 0:
            v = np.nan_to_num(ev.speed_mm_s[i], nan=0.0)
            stat = float(unc.weighted_percentiles(v, weights, 100.0 * req.quantile)[0])
        base_m = fct.apply_factors(b0, None, c.get("material"))
        x = [float(c["factors"].get(n, 1.0)) for n in fct.CONTINUOUS_FACTORS]
        mass = measure(base_m, fct.CONTINUOUS_FACTORS, x, "mass", problem.envelope)[0]
        length = measure(base_m, fct.CONTINUOUS_FACTORS, x, "length", problem.envelope)[0]
        row = dict(c)
        row.update({"speed_mm_s": v_nom, "speed_statistic_mm_s": stat, "mass_kg": mass, "length_m": length,
                    "buildable": not broken, "binding_limit": broken[0]["name"] if broken else "",
                    "min_margin": float(nearest["margin"]), "nearest_limit": nearest["name"],
                    "meets": bool(np.isfinite(stat) and stat >= req.speed_mm_s and not broken)})
        out.append(row)
    return out


def design(problem, req: Requirement, *, materials: Sequence[str] | None = None, ensemble: rb.Ensemble | None = None,
           points=None, iterations: int = 30, screen_runs: int = 64, seed: int = 0, learning_rate: float = 0.15,
           base: Design | None = None, grid_Hz=None, verify_config=None,
           log: Callable[[dict], None] | None = None) -> dict:
    """The smallest design that meets ``req`` at ``problem``'s load (see the module docstring), for each
    of ``materials`` (default the problem's, else every one), verified by plain runs and the limits.

    With ``req.robust`` the speed is the statistic over ``ensemble``'s models under the likelihood
    weights of ``points`` (their measured points, from :func:`jaxworm.studies.analyses.robust.evaluate`). Returns
    ``design`` (the verified smallest design, or None), ``why`` (None, or why no design was found),
    ``per_material`` (each search's start, best iterate and verified candidates) and ``runs``.
    """
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ
    from jaxworm.physics.prototype import PROTOTYPE

    from . import uncertainty as unc

    b0 = PROTOTYPE if base is None else base
    grid = DEFAULT_GRID_HZ if grid_Hz is None else grid_Hz
    if req.robust:
        if ensemble is None or points is None:
            raise ValueError("a robust requirement needs the drawn models and their measured points")
        models = list(ensemble.models)
        weights = unc.likelihood_weights(points)
        if not weights.sum() > 0:
            raise ValueError("no drawn model reproduces the prototype's measurements: draw more models")
    else:
        models, weights = [b0], np.ones(1)
    mats = list(materials) if materials is not None else (
        [problem.material] if problem.material is not None else list(fct.MATERIAL_NAMES))
    per_material, runs, found = {}, 0, []
    for mat in mats:
        pm = dataclasses.replace(problem, material=mat)
        base_m = fct.apply_factors(b0, None, mat)
        start = screen(pm, req, screen_runs, seed=seed, base=b0) if screen_runs > 0 else None
        runs += screen_runs
        x0 = start["factors"] if start is not None else {}
        res = rb.search(pm, models, speed_objective(req, base_m, pm.names, pm.envelope, weights), x0,
                        iterations=iterations, learning_rate=learning_rate, grid_Hz=grid, base=b0,
                        log=(lambda row, mat=mat: log({"material": mat, **row})) if log else None)
        runs += res["runs"]
        picks = sorted(res["feasible"], key=lambda r: -r["value"])[:VERIFY_CANDIDATES]
        if start is not None and start["meets"]:
            picks.append({**start["factors"], "value": None})
        cands = [{"factors": {n: float(r[n]) for n in pm.names}, "material": mat} for r in picks]
        checked = verify(pm, req, cands, ensemble=ensemble if req.robust else None, points=points, base=b0,
                         config=verify_config, grid_Hz=grid) if cands else []
        key = "mass_kg" if req.minimize == "mass" else "length_m"
        good = sorted((c for c in checked if c["meets"]), key=lambda c: c[key])
        fastest = max((r["speed_mm_s"] for r in res["path"]), default=float("nan"))
        per_material[mat] = {"start": start, "best_iterate": res["best"], "verified": checked, "runs": res["runs"],
                             "iterations": len(res["path"]), "fastest_iterate_mm_s": fastest}
        if good:
            found.append(good[0])
    key = "mass_kg" if req.minimize == "mass" else "length_m"
    best = min(found, key=lambda c: c[key]) if found else None
    why = None
    if best is None:
        tried = [c for m in per_material.values() for c in m["verified"]]
        built = [c for c in tried if c["buildable"]]
        where = f" in the {100 * req.quantile:g} % quantile of the models" if req.robust else ""
        if not tried:
            fastest = max((m["fastest_iterate_mm_s"] for m in per_material.values()), default=float("nan"))
            why = (f"no iterate of the search could be built and reached {req.speed_mm_s:g} mm/s at "
                   f"{problem.load_N:g} N{where}; the fastest reached {fastest:.3g} mm/s")
        elif not built:
            limits_hit = ", ".join(sorted({c["binding_limit"] for c in tried}))
            why = f"no design the search found can be built ({limits_hit})"
        else:
            fastest = max(built, key=lambda c: np.nan_to_num(c["speed_statistic_mm_s"], nan=-1.0))
            why = (f"no buildable design the search found reaches {req.speed_mm_s:g} mm/s at {problem.load_N:g} N"
                   f"{where}; the fastest reaches {fastest['speed_statistic_mm_s']:.3g} mm/s")
    return {"design": best, "why": why, "per_material": per_material, "runs": runs,
            "requirement": dataclasses.asdict(req), "load_N": problem.load_N}
