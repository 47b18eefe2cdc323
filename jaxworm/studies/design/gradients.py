"""Gradients of speed, power and power density in the design factors, any Design field and frequency.

The derivative is of the number jaxworm reports: the steady speed of a run driven to its periodic
state (:func:`jaxworm.engine.batch.run_points`, the runs of ``performance``, sweeps and every study).
It is taken by central differences with a relative step ``rel_step`` (default 1e-2), the 2k + 1 runs
of each point in one batched call of the one batcher: the slope of the speed-factor curves of the
paper's Figs. 11-15. A pathwise (automatic) derivative of the run is not that slope: the nuts chatter
on the stack face at the turn of each period, and for many designs that chatter is chaotic, so a
tangent grows without bound; where it is not, every contact onset and stick-slip switch inside the
window still makes the speed rough on a fine scale (``results/gradients/roughness.csv``: local slopes
scatter by +-100 % over a relative change of 1e-5). Stiff contact with a fixed step is the known case
where first-order gradients are biased (Suh et al., ICML 2022, "Do differentiable simulators give
better policy gradients?").

Hazards handled
---------------
* Steps per period: N = ceil(1 / (f dt_max)) is an integer. All 2k + 1 runs of a point take the step
  bound of the point's own design (its default step, or the configured cap), and the runs that move
  the frequency scale that bound with f so that N stays: a difference that let N jump would compare
  two step sizes. The centre run is then exactly the run ``performance`` makes at that frequency.
* Peak over frequency: the peak speed v*(x) = max_f v(x, f). By the envelope theorem
  dv*/dx = dv/dx at f = f*(x), since dv/df = 0 there, so :func:`peak_gradients` differentiates at the
  f* of :func:`jaxworm.engine.peak.peak_over_frequency` at fixed frequency and reports dv/df at f* as
  the check (its product with the search's resolution bounds the error);
  :mod:`jaxworm.studies.design.optimize` instead makes the frequency an optimisation variable.
* Failed runs: a difference is ``d_ok`` only where both of its runs are usable (status ``ok`` or
  ``not_steady``).
* The model's edge: where one side of a difference is a design outside the model (status
  ``infeasible``, never run: a motor curve that no longer falls, a thread no longer self-locking) and
  the centre is inside, the derivative is the one-sided difference of the centre and the other side
  (first order, and not ``d_ok``), so that a fit or a descent next to the edge keeps a direction.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxworm.engine import batch, observables, timestep
from jaxworm.engine.peak import DEFAULT_GRID_HZ, peak_over_frequency
from jaxworm.engine.plans import RunConfig
from jaxworm.physics.design import Design
from jaxworm.physics.factors import CONTINUOUS_FACTORS, DEFAULT_ENVELOPE, apply_factors
from jaxworm.physics.model import direction_weight
from jaxworm.physics.prototype import PROTOTYPE

#: Relative step of the central differences.
DEFAULT_REL_STEP = 1e-2
#: The peak search of a derivative (:func:`jaxworm.engine.peak.peak_over_frequency`'s ``tol``,
#: ``gain_tol`` and ``refine_points``): f* to 0.5 % and the peak to 1e-6 of itself. A sweep's search
#: (3 %, 2e-4) is too coarse here: an error d f in f* enters the derivative at f* as the cross
#: derivative times d f, and an error e in a peak enters a difference of peaks as e / 2h.
GRADIENT_SEARCH = {"tol": 0.005, "gain_tol": 1e-6, "refine_points": 20}
#: The derivatives on offer.
METHODS = ("fd",)
#: The library's default run (a module-level instance: RunConfig is frozen).
DEFAULT_CONFIG = RunConfig()


# --------------------------------------------------------------------------------------------------
# parameter maps: theta -> Design (frozen dataclasses, hashable, so jit specialises on them)


@dataclasses.dataclass(frozen=True)
class FactorMap:
    """theta = design factors (multipliers) ``names`` applied to the base design, the housing following
    the parts as ``envelope`` says (:func:`jaxworm.physics.factors.apply_factors`)."""

    names: tuple[str, ...] = CONTINUOUS_FACTORS
    envelope: str = DEFAULT_ENVELOPE

    def __call__(self, base: Design, theta) -> Design:
        return apply_factors(base, {n: theta[i] for i, n in enumerate(self.names)}, envelope=self.envelope)

    def values(self, factors: dict | None, n: int) -> np.ndarray:
        """(n, k) factor values from a dict of scalars or (n,) arrays (missing ones are 1.0)."""
        factors = factors or {}
        unknown = set(factors) - set(self.names)
        if unknown:
            raise ValueError(f"factor(s) {sorted(unknown)} are not among {self.names}")
        return np.stack([np.broadcast_to(np.asarray(factors.get(k, 1.0), float), (n,)) for k in self.names], 1)


ALL_FIELDS = tuple(f.name for f in dataclasses.fields(Design))


@dataclasses.dataclass(frozen=True)
class FieldMap:
    """theta = absolute values of the Design fields ``names``."""

    names: tuple[str, ...]

    def __post_init__(self):
        bad = [n for n in self.names if n not in ALL_FIELDS]
        if bad:
            raise ValueError(f"unknown Design field(s) {bad}; see jaxworm.physics.design.Design")

    def __call__(self, base: Design, theta) -> Design:
        return base.replace(**{n: theta[i] for i, n in enumerate(self.names)})

    def values(self, designs: Design, n: int) -> np.ndarray:
        return np.stack([np.broadcast_to(np.asarray(getattr(designs, k), float), (n,)) for k in self.names], 1)


@partial(jax.jit, static_argnames=("to_design",))
def _designs(base, theta, *, to_design):
    return jax.vmap(to_design)(base, theta)


def designs_at(base: Design, theta, *, to_design) -> Design:
    """The designs ``to_design(base[i], theta[i, :-1])`` of parameter vectors whose last column is the frequency."""
    theta = np.atleast_2d(np.asarray(theta, float))
    return batch.take(_designs(base, jnp.asarray(theta[:, :-1]), to_design=to_design), np.arange(theta.shape[0]))


def base_batch(base: Design | None, n: int, material: str | None = None) -> Design:
    """A batch of ``n`` designs from one design or a batch (the prototype when None), with the tube
    material replaced if given; every leaf comes back with shape (n,)."""
    b = PROTOTYPE if base is None else base
    if material is not None:
        b = apply_factors(b, None, material)  # scalars for the material's fields: broadcast below
    for leaf in jax.tree_util.tree_leaves(b):
        if np.ndim(leaf) > 1 or (np.ndim(leaf) == 1 and np.shape(leaf)[0] != n):
            raise ValueError(f"base designs have batch shape {np.shape(leaf)}, expected ({n},) or one design")
    return jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x, float), (n,)), b)


def step_bounds(designs: Design, push, config: RunConfig = DEFAULT_CONFIG) -> np.ndarray:
    """The step bound (s) each design's runs take: ``config.dt_s`` (checked against the design's critical
    step) or :data:`jaxworm.engine.timestep.SAFETY` times it."""
    crit = batch.critical_time_steps(designs, push)
    timestep.check_time_step(config.dt_s, crit)
    return np.asarray(timestep.step_bound(config.dt_cap_s, crit), float)


# --------------------------------------------------------------------------------------------------
# plain runs and their differences


def plain_values(base: Design, theta, push, load_N, *, to_design, config: RunConfig = DEFAULT_CONFIG,
                 dt_cap_s=None, batch_lanes: int = batch.DEFAULT_BATCH) -> dict:
    """Speed, mass, power density and status at parameter vectors: plain steady runs.

    ``base`` is a batch of ``n`` designs, ``theta`` (n, k+1) with the frequency last; ``dt_cap_s`` (n,)
    caps each run's step (:func:`jaxworm.engine.batch.run_points`). The keys of ``run_points``.
    """
    theta = np.atleast_2d(np.asarray(theta, float))
    n = theta.shape[0]
    load = np.broadcast_to(np.asarray(load_N, float), (n,))
    push = np.broadcast_to(np.asarray(push, float), (n,))
    designs = designs_at(base, theta, to_design=to_design)
    return batch.run_points(designs, push, load, theta[:, -1], config, batch=batch_lanes, dt_cap_s=dt_cap_s)


def _within_own_limits(base: Design, rows, caps, owner, push, *, to_design) -> np.ndarray:
    """The step caps of a difference's runs, each within its own run's critical step. Where a cap of a
    point passes its run's limit (a large step in the frequency or in a factor that stiffens the
    design), every cap of the point becomes 1 / (f N), N = ceil(1 / (f dt)) the larger of the point's
    own and the fewest steps that keep each of its runs within its limit: the runs still share N, and
    where N does not change they take the same steps as before. Other points keep their caps."""
    crit = batch.critical_time_steps(designs_at(batch.take(base, owner), rows, to_design=to_design), push[owner])
    freq = rows[:, -1]
    n_now = timestep.steps_per_period(freq, caps)
    n_safe = np.ceil(1.0 / (freq * crit * (1.0 - 1e-9)))  # the fewest steps a period within the limit
    out = caps.copy()
    for i in np.unique(owner):
        mine = owner == i
        if np.any(caps[mine] > crit[mine] * (1.0 - 1e-9)):
            # the caps themselves inside each limit too: a cap above it is refused even where the step
            # it gives (1 / (f N)) is not
            out[mine] = 1.0 / (freq[mine] * max(np.max(n_safe[mine]), np.max(n_now[mine])))
    return out


def central_differences(base: Design, theta, push, load_N, *, to_design, rel_step=DEFAULT_REL_STEP,
                        config: RunConfig = DEFAULT_CONFIG, columns=None) -> dict:
    """Central differences of speed, mass and power density in the columns of ``theta``.

    Column j moves to theta_j (1 +- h_j) (an absolute step h_j where theta_j is 0); the centre run
    is included, and every run of a point takes the centre design's step bound (held at the same
    steps per period where the frequency, the last column, moves), every cap kept within its own run's
    critical step, with more steps per period for all of a point's runs where needed
    (:func:`_within_own_limits`). Returns
    the centre values and ``d_speed``, ``d_mass``, ``d_power_density``, ``d_ok`` of shape (n, k+1) (NaN
    in columns not asked for; ``d_ok`` is False where either side failed to run cleanly; a side outside
    the model leaves the one-sided difference of the other, see the module docstring), ``dt_s`` (n,)
    and ``runs``.
    """
    theta = np.atleast_2d(np.asarray(theta, float))
    n, kk = theta.shape
    cols = list(range(kk)) if columns is None else list(columns)
    h = np.broadcast_to(np.asarray(rel_step, float), (kk,))
    load = np.broadcast_to(np.asarray(load_N, float), (n,))
    pw = np.broadcast_to(np.asarray(push, float), (n,))
    bound = step_bounds(designs_at(base, theta, to_design=to_design), pw, config)
    rows, caps, owner, steps = [], [], [], np.zeros((n, kk))
    for i in range(n):
        rows.append(theta[i])
        caps.append(bound[i])
        owner.append(i)
        for j in cols:
            step = h[j] * (abs(theta[i, j]) if theta[i, j] != 0.0 else 1.0)
            steps[i, j] = 2.0 * step
            for sgn in (1.0, -1.0):
                t = theta[i].copy()
                t[j] += sgn * step
                rows.append(t)
                caps.append(bound[i] * theta[i, -1] / t[-1])  # N = ceil(1 / (f dt_max)) stays
                owner.append(i)
    owner, rows, caps = np.array(owner), np.array(rows), np.array(caps)
    caps = _within_own_limits(base, rows, caps, owner, pw, to_design=to_design)
    res = plain_values(batch.take(base, owner), rows, pw[owner], load[owner], to_design=to_design,
                       config=config, dt_cap_s=caps)
    per = 1 + 2 * len(cols)
    out = {key: np.full((n, kk), np.nan) for key in ("d_speed", "d_mass", "d_power_density")}
    out["d_ok"] = np.zeros((n, kk), bool)
    centre = np.arange(n) * per
    for key in ("speed_m_per_s", "mass_kg", "power_density_W_per_kg", "status", "steadiness", "dt_s"):
        out[key] = res[key][centre]
    outside = res["status"] == observables.STATUS["infeasible"]
    for i in range(n):
        for c, j in enumerate(cols):
            r = i * per + 1 + 2 * c
            # a side outside the model (never run) leaves the one-sided difference of the other and the centre
            hi, lo, span = r, r + 1, steps[i, j]
            if outside[r] != outside[r + 1] and not outside[centre[i]]:
                hi, lo, span = (centre[i], r + 1, 0.5 * span) if outside[r] else (r, centre[i], 0.5 * span)
            for key, src in (("d_speed", "speed_m_per_s"), ("d_mass", "mass_kg"),
                             ("d_power_density", "power_density_W_per_kg")):
                out[key][i, j] = (res[src][hi] - res[src][lo]) / span
            out["d_ok"][i, j] = bool(np.all(observables.usable_status(res["status"][r:r + 2])))
    out["rel_step"] = h
    out["runs"] = len(rows)
    out["steps"] = int(np.sum(res["n_steps"]))
    return out


# --------------------------------------------------------------------------------------------------
# public API


def sensitivities(base: Design, theta, push, load_N, *, to_design, config: RunConfig = DEFAULT_CONFIG,
                  method: str = "fd", rel_step=DEFAULT_REL_STEP, columns=None) -> dict:
    """Speed, power, power density and their derivatives in ``theta`` at a batch of ``n`` points.

    ``base`` is a batch of designs (leaves of shape (n,)), ``theta`` an (n, k+1) array whose last
    column is the drive frequency (Hz), and ``to_design(base_i, theta_i[:-1])`` the design of a point.
    Returns numpy arrays: ``speed_m_per_s``, ``power_W``, ``mass_kg``, ``power_density_W_per_kg``,
    ``status``, ``steadiness``, ``load_N``, ``dt_s`` (n,) and ``d_speed``, ``d_power``, ``d_mass``,
    ``d_power_density``, ``d_ok`` (n, k+1), plus ``runs`` and ``method``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    theta = np.atleast_2d(np.asarray(theta, float))
    n = theta.shape[0]
    load = np.broadcast_to(np.asarray(load_N, float), (n,)).copy()
    push = np.broadcast_to(np.asarray(push, float), (n,)).copy()
    freq = theta[:, -1]
    if np.any(~(freq > 0)) or np.any(~np.isfinite(freq)) or np.any(~np.isfinite(load)) or np.any(load < 0):
        raise ValueError("frequencies must be finite and > 0 Hz, loads finite and >= 0 N")
    out = central_differences(base, theta, push, load, to_design=to_design, rel_step=rel_step, config=config,
                              columns=columns)
    out["power_W"] = load * out["speed_m_per_s"]
    out["d_power"] = load[:, None] * out["d_speed"]
    out["load_N"] = load
    out["method"] = method
    return out


def factor_gradients(load_N, frequency_Hz, factors: dict | None = None, *, material: str | None = None,
                     base: Design | None = None, direction: str = "push", names=CONTINUOUS_FACTORS,
                     config: RunConfig = DEFAULT_CONFIG, envelope: str = DEFAULT_ENVELOPE, **kw) -> dict:
    """Derivatives in the design factors ``names`` and the frequency at ``n`` points.

    ``load_N`` and ``frequency_Hz`` are (n,) arrays or scalars; ``factors`` maps factor names to (n,)
    arrays or scalars (missing ones are 1.0); ``material`` sets the housing tube of every point.
    Returns :func:`sensitivities`' dict plus ``names`` (the columns: the factors, then
    ``frequency_Hz``) and ``theta``.
    """
    load = np.atleast_1d(np.asarray(load_N, float))
    freq = np.atleast_1d(np.asarray(frequency_Hz, float))
    n = max([load.size, freq.size] + [np.size(v) for v in (factors or {}).values()])
    load, freq = np.broadcast_to(load, (n,)), np.broadcast_to(freq, (n,))
    fmap = FactorMap(tuple(names), envelope)
    b = base_batch(base, n, material)
    theta = np.concatenate([fmap.values(factors, n), freq[:, None]], 1)
    out = sensitivities(b, theta, direction_weight(direction), load, to_design=fmap, config=config, **kw)
    out["names"] = list(fmap.names) + ["frequency_Hz"]
    out["theta"] = theta
    return out


def field_gradients(designs: Design | None, load_N, frequency_Hz, *, fields=ALL_FIELDS, direction: str = "push",
                    config: RunConfig = DEFAULT_CONFIG, **kw) -> dict:
    """Derivatives in Design fields (d/d field, in the field's unit) and the frequency at ``n`` points.

    ``designs`` is one design (the prototype when None) or a batch of ``n``.
    """
    load = np.atleast_1d(np.asarray(load_N, float))
    freq = np.atleast_1d(np.asarray(frequency_Hz, float))
    n = max(load.size, freq.size)
    load, freq = np.broadcast_to(load, (n,)), np.broadcast_to(freq, (n,))
    fmap = FieldMap(tuple(fields))
    b = base_batch(designs, n)
    theta = np.concatenate([fmap.values(b, n), freq[:, None]], 1)
    out = sensitivities(b, theta, direction_weight(direction), load, to_design=fmap, config=config, **kw)
    out["names"] = list(fmap.names) + ["frequency_Hz"]
    out["theta"] = theta
    return out


def peak_gradients(load_N, factors: dict | None = None, *, material: str | None = None, base: Design | None = None,
                   direction: str = "push", names=CONTINUOUS_FACTORS, config: RunConfig = DEFAULT_CONFIG,
                   frequencies_Hz=None, envelope: str = DEFAULT_ENVELOPE, search: dict | None = None, **kw) -> dict:
    """Peak power density over frequency at each load and its gradient in the design factors.

    f* comes from :func:`jaxworm.engine.peak.peak_over_frequency`; by the envelope theorem the gradient
    of the peak is the gradient at fixed f = f* (module docstring). The search is
    :data:`GRADIENT_SEARCH` unless ``search`` says otherwise; its runs after the first of each point
    start warm from the run before, while the centre run of the differences is a run of its own at f*
    (the run ``performance`` makes at that frequency), so the centre value and the search's peak agree
    to the warm start's error, not to the last bit. Adds ``peak`` (the search's result).
    """
    grid = np.asarray(DEFAULT_GRID_HZ if frequencies_Hz is None else frequencies_Hz, float)
    load = np.atleast_1d(np.asarray(load_N, float))
    n = load.size
    b = base_batch(base, n, material)
    fmap = FactorMap(tuple(names), envelope)
    designs = designs_at(b, np.concatenate([fmap.values(factors, n), np.ones((n, 1))], 1), to_design=fmap)
    push = direction_weight(direction)
    peak = peak_over_frequency(designs, push, load, grid, config, **(GRADIENT_SEARCH if search is None else search))
    none = ~np.isfinite(peak["best_frequency_Hz"])
    if none.any():
        what = ", ".join(f"{load[i]:g} N ({observables.STATUS_NAMES[int(peak['status'][i])]})"
                         for i in np.nonzero(none)[0])
        raise ValueError(f"no frequency of {', '.join(f'{f:g}' for f in grid)} Hz gave a usable run at {what}: "
                         "there is no peak to differentiate there (jaxworm.engine.observables.STATUS_MEANINGS)")
    out = factor_gradients(load, peak["best_frequency_Hz"], factors, base=b, direction=direction, names=names,
                           config=config, envelope=envelope, **kw)
    out["peak"] = peak
    return out


def peak_differences(load_N, factors: dict | None = None, *, material: str | None = None,
                     base: Design | None = None, direction: str = "push", names=CONTINUOUS_FACTORS,
                     config: RunConfig = DEFAULT_CONFIG, rel_step: float = DEFAULT_REL_STEP,
                     frequencies_Hz=None, envelope: str = DEFAULT_ENVELOPE, search: dict | None = None) -> dict:
    """Central differences of the peak power density itself: the peak search run again at every
    design x (1 +- h) e_j, as ``performance --set`` would (the check of :func:`peak_gradients`, which
    differentiates at fixed f* instead).

    ``search``: the peak search's ``tol``, ``gain_tol`` and ``refine_points``
    (:func:`jaxworm.engine.peak.peak_over_frequency`); each peak is found only to its tolerance, an
    error of up to ~``gain_tol`` times the peak in each difference's two values, so a check of a
    derivative asks for a search far tighter than a sweep's (:data:`GRADIENT_SEARCH`).

    Returns ``d_power_density`` (n_loads, k) in W/kg per unit factor, ``peak_power_density_W_per_kg``
    (n_loads, k, 2: plus and minus), ``d_ok`` and ``runs``.
    """
    grid = np.asarray(DEFAULT_GRID_HZ if frequencies_Hz is None else frequencies_Hz, float)
    load = np.atleast_1d(np.asarray(load_N, float))
    fmap = FactorMap(tuple(names), envelope)
    k = len(fmap.names)
    x = fmap.values(factors, 1)[0]
    rows, step = [], np.zeros(k)
    for j in range(k):
        step[j] = rel_step * (abs(x[j]) if x[j] != 0.0 else 1.0)
        for sgn in (1.0, -1.0):
            t = x.copy()
            t[j] += sgn * step[j]
            rows.append(t)
    n = len(rows) * load.size
    theta = np.concatenate([np.repeat(np.array(rows), load.size, axis=0), np.ones((n, 1))], 1)
    designs = designs_at(base_batch(base, n, material), theta, to_design=fmap)
    res = peak_over_frequency(designs, direction_weight(direction), np.tile(load, len(rows)), grid, config,
                              **(GRADIENT_SEARCH if search is None else search))
    pd = res["power_density_W_per_kg"].reshape(k, 2, load.size).transpose(2, 0, 1)
    ok = observables.usable_status(res["status"]).reshape(k, 2, load.size).transpose(2, 0, 1).all(axis=2)
    return {"d_power_density": (pd[:, :, 0] - pd[:, :, 1]) / (2.0 * step[None, :]),
            "peak_power_density_W_per_kg": pd, "d_ok": ok, "names": list(fmap.names), "rel_step": rel_step,
            "runs": int(np.sum(res["runs"])), "steps": int(np.sum(res["steps"]))}
