"""Gradient-based design: maximise power density over the continuous factors with optax.

The problem, for one tube material (a category: :func:`optimize_all` enumerates them)::

    maximise   PD(x, f) = F v(x, f; F) / M(x)            at the load F (500 N by default)
    over       x in [lo, hi] (the continuous design factors) and the drive frequency f
    subject to v(x, f_s; F_s) >= v_stall   (optional: stall load >= F_s, with its own frequency f_s)
               M(x) <= M_max               (optional: mass budget)
               every limit of jaxworm.physics.limits at the load: margin(x) > 0 (fits, strengths and
               where the model holds: the design can be built)
               K tau(x) <= T_settle        (the run settles: see below)

* Bounds by reparametrisation: x = lo + (hi - lo) sigmoid(z), f = exp(log f_lo + log(f_hi/f_lo)
  sigmoid(z_f)); Adam (optax) works on the unbounded z.
* The peak over frequency is handled by making f a variable: max over (x, f) of PD is the max over x
  of the peak PD, and at the optimum dPD/df = 0, the envelope condition. Speed against frequency can
  have more than one hill, so every ``outer_every`` iterations a coarse scan of ``START_GRID_POINTS``
  frequencies at the current design moves f to a grid point that is ``RESCAN_GAIN`` faster (runs
  counted in the budget). The stall constraint asks
  that *some* frequency f_s moves the screw at F_s, i.e. that the peak speed there is >= v_stall.
* Constraints by an augmented Lagrangian: the penalty (max(0, lambda + mu g)^2 - lambda^2) / (2 mu)
  for every g <= 0 (each scaled to O(1)); the multipliers are updated every ``outer_every``
  iterations, lambda <- max(0, lambda + mu g), and where the worst violation has not fallen to
  ``progress`` of its value at the update before (and is above ``tol``), the penalty grows,
  mu <- ``mu_growth`` mu (the classical rule: Bertsekas, *Constrained Optimization and Lagrange
  Multiplier Methods*, 1982, section 2.2; Nocedal and Wright, *Numerical Optimization*, 2006,
  section 17.3). With mu fixed, a constraint that the objective pulls against hard (a mass budget
  below the unconstrained optimum's mass) is met only once lambda has grown to the objective's slope,
  which at mu g per update can take longer than the run.
* Settled runs only. The slowest start-up mode is the rotor relaxing on its coupler,
  tau = (dT/domega) / k_c (:func:`jaxworm.engine.plans.coupler_time_constant`; 0.084 s for the
  prototype, ~ xi^-4 in the coupler wire, ~ Du^7.5 in the stator). A run from rest of T_settle
  (``config.settle_s``) settling measures a steady speed only if T_settle covers K = ``settle_taus``
  time constants (3, the rule by which sweeps flag a run ``not_steady``); the constraint keeps the
  optimiser's designs inside that range for either start (a steady start reaches its periodic state
  on its own, but a lag of seconds is also an actuator that takes seconds to come up to speed).
  Without it the optimiser finds a thin coupler wire and a large stator. Only an ``ok`` status counts
  as a feasible iterate or sweep sample.
* Gradients are :mod:`jaxworm.studies.design.gradients`' central differences of the steady runs (the slope of
  the speed that ``performance`` reports), one batch of runs per iteration.

The loop is an init/step pair in the style of optax: :func:`init` picks the start, :func:`step` advances a
frozen :class:`State` (the iterate, Adam's state, the multipliers and
the penalty, the best iterate so far, the path) by one iteration and returns a new one, and
:func:`optimize` is ``init`` and ``iterations`` steps. A state can be kept (it pickles) and stepped on.

Every iterate is logged (factors, frequency, objective, constraints, status). The result is the
best iterate that satisfies the constraints (within ``tol``), and :func:`verify` re-evaluates it by a
plain simulation -- the peak over frequency, without derivatives -- next to the prototype and next
to the best point of a Latin-hypercube sweep given the same number of simulated runs
(:func:`budget_sweep`). The verification is the peak search
(:func:`jaxworm.engine.peak.peak_over_frequency`), another code path than the optimiser's.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxworm.engine import observables, timestep
from jaxworm.engine.batch import design_costs
from jaxworm.engine.peak import DEFAULT_GRID_HZ, peak_over_frequency, usable
from jaxworm.engine.plans import RunConfig, Settling, coupler_time_constant, settle_times
from jaxworm.physics import factors as fct
from jaxworm.physics import limits
from jaxworm.physics.design import Design
from jaxworm.physics.model import derive, direction_weight
from jaxworm.physics.prototype import PROTOTYPE

from ..sweeps import budget as bd
from ..sweeps.sampling import sample, unit_box
from . import gradients as grd
from .performance import STALL_SPEED_M_PER_S  # the stall constraint's speed at its load

#: Search box of every factor (multiplication factors on the prototype): wide, inside the factors' model
#: ranges and the model's own limits (:func:`jaxworm.physics.factors.feasible`) for any combination (the
#: stator range keeps Du within the 30..70 mm of the paper's HUSM laws, the lead keeps the thread
#: self-locking). Not every design of the box can be built (the coupler wire's stress, the screw in the
#: stack's bore and the support plate's bending bind): the limits are the optimiser's constraints.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "coupler_wire_diameter": (0.6, 1.8),
    "housing_thickness": (0.5, 2.0),
    "nut_support_thickness": (0.5, 2.0),
    "nut_diameter": (0.8, 1.3),
    "thread_lead": (0.6, 1.6),
    "stack_diameter": (0.9, 1.3),
    "stack_length": (0.6, 1.8),
    "stator_diameter": (0.8, 1.5),
}
#: Drive frequency range (Hz) searched; it also fixes the run length (settling + window at f_lo).
DEFAULT_FREQUENCY_BOUNDS_HZ = (50.0, 300.0)
_SPEED_SCALE = 1e-3  # m/s: scales the stall constraint to O(1)
#: Rotor-coupler time constants the settling time must cover (jaxworm.studies.sweeps.sweep.Settling.flag_taus).
SETTLE_TAUS = 3.0
#: Settling of the plain verification: 6 time constants of each design, 0.4..1.2 s.
VERIFY_SETTLING = Settling(taus=6.0, max_s=1.2, flag_taus=SETTLE_TAUS)
#: Frequencies of the coarse scan that picks the starting frequency (and the rescans).
START_GRID_POINTS = 8
#: A rescan moves the frequency to a grid point whose speed beats the current one by this fraction.
RESCAN_GAIN = 0.02
#: Iterations of :func:`optimize` by default: the length of Adam's cosine-decay schedule. The schedule
#: has to be long enough for its last iterations, at the smallest steps, to gain nothing more; the
#: result's ``convergence`` (:func:`convergence`) says whether they did.
DEFAULT_ITERATIONS = 120
#: The last iterations over which the best feasible iterate's gain is measured (two multiplier updates
#: at the default ``outer_every``), and the relative gain below which the run counts as converged:
#: a third of the 0.3 % to which the peak search settles a design's power density, so a run that still
#: gains this much is still climbing by more than the verification can tell apart.
CONVERGENCE_WINDOW = 16
CONVERGED_GAIN = 1e-3

#: What the paper (section 6) concludes for each factor, for the comparison in the report.
PAPER_DIRECTIONS = {
    "coupler_wire_diameter": "larger",
    "housing_thickness": "thinner",
    "nut_diameter": "about 1.2",
    "stack_diameter": "about 1.1",
    "stator_diameter": "smaller",
    "tube_material": "2A12 aluminium",
}


@dataclasses.dataclass(frozen=True)
class Problem:
    """One design problem (see the module docstring); bounds as ``{factor: (lo, hi)}``."""

    load_N: float = 500.0
    material: str | None = None
    bounds: tuple[tuple[str, float, float], ...] = tuple((k, *v) for k, v in DEFAULT_BOUNDS.items())
    frequency_bounds_Hz: tuple[float, float] = DEFAULT_FREQUENCY_BOUNDS_HZ
    min_stall_load_N: float | None = None
    max_mass_kg: float | None = None
    direction: str = "push"
    config: RunConfig = grd.DEFAULT_CONFIG
    settle_taus: float = SETTLE_TAUS  # 0: no settling constraint (short test runs)
    envelope: str = fct.DEFAULT_ENVELOPE  # how the housing follows the parts (jaxworm.physics.factors.ENVELOPES)

    @staticmethod
    def make(bounds: Mapping[str, tuple[float, float]] | None = None, **kw) -> Problem:
        b = dict(DEFAULT_BOUNDS if bounds is None else bounds)
        for name, (lo, hi) in b.items():
            if name not in fct.CONTINUOUS_FACTORS:
                raise ValueError(f"unknown continuous factor {name!r}; known: {', '.join(fct.CONTINUOUS_FACTORS)}")
            if not (0.0 < lo < hi) or not np.isfinite(hi):
                raise ValueError(f"bounds of {name} must satisfy 0 < lo < hi, got {lo}:{hi}")
            problems = fct.range_problems({name: [lo, hi]})
            if problems:
                raise ValueError(f"bounds of {name}: " + "; ".join(problems))
        names = [n for n in fct.CONTINUOUS_FACTORS if n in b]
        return Problem(bounds=tuple((n, float(b[n][0]), float(b[n][1])) for n in names), **kw)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b[0] for b in self.bounds)

    @property
    def lo(self) -> np.ndarray:
        return np.array([b[1] for b in self.bounds])

    @property
    def hi(self) -> np.ndarray:
        return np.array([b[2] for b in self.bounds])

    def __post_init__(self):
        if not self.load_N > 0:
            raise ValueError("the load must be > 0 N")
        fct.check_loads([self.load_N] + ([] if self.min_stall_load_N is None else [self.min_stall_load_N]))
        f_lo, f_hi = self.frequency_bounds_Hz
        if not 0 < f_lo < f_hi:
            raise ValueError("frequency bounds must satisfy 0 < lo < hi")
        if self.material is not None:
            if self.material not in fct.MATERIAL_NAMES:
                raise ValueError(f"unknown tube material {self.material!r}; known: {', '.join(fct.MATERIAL_NAMES)}")
        if self.max_mass_kg is not None and not self.max_mass_kg > 0:
            raise ValueError("the mass budget must be > 0 kg")
        if self.min_stall_load_N is not None and not self.min_stall_load_N > 0:
            raise ValueError("the stall-load constraint must be > 0 N")
        if not self.settle_taus >= 0:
            raise ValueError("settle_taus must be >= 0")
        fct.check_envelope(self.envelope)
        if self.settle_taus > 0 and not self.config.settle_s > 0:
            raise ValueError("the settling constraint needs a settling time > 0 (or settle_taus = 0)")
        direction_weight(self.direction)


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def _logit(u):
    return np.log(u / (1.0 - u))


class _Vars:
    """z <-> (factors, frequencies) and the Jacobian of the map (diagonal)."""

    def __init__(self, p: Problem):
        self.lo, self.hi = p.lo, p.hi
        self.flo, self.fhi = (math.log(v) for v in p.frequency_bounds_Hz)
        self.k = len(p.names)
        self.nf = 2 if p.min_stall_load_N is not None else 1

    def x(self, z):
        s = _sigmoid(z[:self.k])
        return self.lo + (self.hi - self.lo) * s, (self.hi - self.lo) * s * (1 - s)

    def f(self, z):
        s = _sigmoid(z[self.k:])
        f = np.exp(self.flo + (self.fhi - self.flo) * s)
        return f, f * (self.fhi - self.flo) * s * (1 - s)

    def z0(self, x0, f0):
        u = np.clip((np.asarray(x0) - self.lo) / (self.hi - self.lo), 1e-3, 1 - 1e-3)
        uf = np.clip((np.log(f0) - self.flo) / (self.fhi - self.flo), 1e-3, 1 - 1e-3)
        return np.concatenate([_logit(u), _logit(np.broadcast_to(uf, (self.nf,)))])


@functools.lru_cache(maxsize=8)
def _margins_fn(names: tuple[str, ...], envelope: str):
    """A jitted (margins, Jacobian) in the factors ``names``: every limit of :mod:`jaxworm.physics.limits`
    at the load (fractions of their allowed values, all O(1)), and last the settling margin
    1 - K tau / T_settle."""

    def g(base, x, push, taus_per_s, load):
        d = fct.apply_factors(base, dict(zip(names, x)), envelope=envelope)
        phys = limits.margin_array(d, load)
        settle = 1.0 - taus_per_s * coupler_time_constant(derive(d, push))
        return jnp.concatenate([phys, settle[None]])

    return jax.jit(lambda base, x, push, k, load: (g(base, x, push, k, load),
                                                     jax.jacfwd(g, argnums=1)(base, x, push, k, load)))


def _limit_load(problem: Problem) -> float:
    """The operating load the limits are taken at: the largest the problem runs (its load, its stall load)."""
    return float(max(problem.load_N, problem.min_stall_load_N or 0.0))


def _taus_per_s(problem: Problem) -> float:
    """K / T_settle of the settling margin 1 - K tau / T_settle (0: no settling constraint)."""
    return problem.settle_taus / problem.config.settle_s if problem.settle_taus > 0 else 0.0


def _margins(base: Design, problem: Problem, x):
    """Margins (> 0 where a limit holds) and their Jacobian at factors ``x`` (see :func:`_margins_fn`)."""
    val, jac = _margins_fn(problem.names, problem.envelope)(base, jnp.asarray(x, float),
                                                            direction_weight(problem.direction), _taus_per_s(problem),
                                                            _limit_load(problem))
    return np.asarray(val), np.asarray(jac)


def _al_term(g, lam, mu):
    """Augmented-Lagrangian penalty of g <= 0 and its derivative in g."""
    t = np.maximum(0.0, lam + mu * g)
    return (t**2 - lam**2) / (2 * mu), t


@dataclasses.dataclass(frozen=True)
class Options:
    """Settings of the optimisation loop (see :func:`optimize`); fixed for a whole run."""

    iterations: int = DEFAULT_ITERATIONS  # the length of Adam's cosine-decay schedule and of optimize's loop
    learning_rate: float = 0.15
    outer_every: int = 8  # iterations between multiplier updates (and frequency rescans)
    rescan: bool = True
    tol: float = 1e-3  # constraint violation still counted as feasible
    rel_step: float = grd.DEFAULT_REL_STEP
    progress: float = 0.25  # the worst violation must fall to this share between updates, else mu grows
    mu_growth: float = 10.0
    mu_max: float = 1e4

    def __post_init__(self):
        if self.iterations < 0 or self.outer_every < 1:
            raise ValueError("iterations must be >= 0 and outer_every >= 1")
        if not 0.0 < self.progress < 1.0 or not self.mu_growth >= 1.0 or not self.mu_max > 0:
            raise ValueError("progress must lie in (0, 1), mu_growth be >= 1 and mu_max > 0")
        if not self.learning_rate > 0 or not self.rel_step > 0:
            raise ValueError("the learning rate and the difference step must be > 0")


@dataclasses.dataclass(frozen=True)
class State:
    """Everything one iteration hands to the next (:func:`init` makes it, :func:`step` advances it).

    The iterate is ``z``, the unbounded variables (factors, then one frequency per load: see
    :class:`_Vars`); ``adam`` is optax's state for it. The augmented Lagrangian carries its
    multipliers (``lam_user`` for the stall and mass constraints in that order, ``lam_phys`` for the
    physical and settling margins), the penalty ``mu`` and ``violation``, the worst constraint
    violation at the last multiplier update (inf before the first). ``pd_scale`` (the first iterate's power
    density, which scales the objective to O(1)) is None until the first step. ``base`` is fixed by
    :func:`init`. A state is plain data: it pickles, and stepping a copy continues exactly.
    """

    options: Options
    base: Design  # the base design with the problem's tube material
    z: np.ndarray
    adam: optax.OptState
    lam_user: np.ndarray
    lam_phys: np.ndarray
    mu: float
    pd_scale: float | None = None
    iteration: int = 0
    runs: int = 0  # simulated runs so far, the screening and frequency scans included
    best: dict | None = None  # the best feasible iterate so far (a row of the path)
    path: tuple[dict, ...] = ()  # one row per iteration
    jumps: tuple[dict, ...] = ()  # frequency rescans that moved a frequency
    violation: float = math.inf  # the worst violation at the last multiplier update
    start: Mapping = dataclasses.field(default_factory=dict)  # how the start was chosen


@functools.lru_cache(maxsize=32)
def _adam(learning_rate: float, iterations: int) -> optax.GradientTransformation:
    """Adam on a cosine-decay schedule (the same transformation for every state of one run)."""
    return optax.adam(optax.cosine_decay_schedule(learning_rate, max(iterations, 1), alpha=0.1))


def _loads(p: Problem) -> list[float]:
    return [p.load_N] + ([p.min_stall_load_N] if p.min_stall_load_N is not None else [])


def _frequency_grid(p: Problem) -> np.ndarray:
    return np.geomspace(*p.frequency_bounds_Hz, START_GRID_POINTS)


def _scan(p: Problem, base_m: Design, x, freqs) -> np.ndarray:
    """Speeds (loads x frequencies; ``freqs`` one row per load) of design x by plain runs."""
    loads = _loads(p)
    freqs = np.broadcast_to(np.asarray(freqs, float), (len(loads), np.shape(freqs)[-1]))
    th = np.array([np.r_[x, fq] for row in freqs for fq in row])
    ld = np.repeat(loads, freqs.shape[1])
    r0 = grd.plain_values(grd.base_batch(base_m, th.shape[0]), th, direction_weight(p.direction), ld,
                          to_design=grd.FactorMap(p.names, p.envelope), config=p.config)
    return usable(r0["speed_m_per_s"], r0["status"]).reshape(freqs.shape)


def init(problem: Problem, x0: Mapping[str, float] | None = None, *, f0=None, base: Design | None = None,
         screen: int = 0, seed: int = 0, mu: float = 10.0, options: Options | None = None) -> State:
    """The state before the first iteration: the start point, the run's step and length, Adam's state.

    The start is ``x0`` (factor values, default the base design's 1.0) at ``f0`` (one frequency, or
    one per load; default the best of a coarse scan of ``START_GRID_POINTS`` frequencies), or, with
    ``screen`` > 0, the best point of a Latin-hypercube screening of that many runs (:func:`budget_sweep`
    seeded with ``seed``). Runs of the screening and the scan count in ``runs``.
    """

    p = problem
    options = Options() if options is None else options
    if not mu > 0:
        raise ValueError("the penalty mu must be > 0")
    names = p.names
    b0 = PROTOTYPE if base is None else base
    base_m = fct.apply_factors(b0, None, p.material) if p.material is not None else b0
    var = _Vars(p)
    x_init = np.array([(x0 or {}).get(n, 1.0) for n in names])
    runs = 0
    start = {"kind": "given" if x0 else "base design"}
    if screen > 0:
        sc = budget_sweep(p, screen, seed=seed, base=b0)
        runs += sc["runs"]
        if sc["best"] is not None:
            x_init = np.array([sc["best"][n] for n in names])
            f0 = [sc["best"]["frequency_Hz"]] + ([sc["best"]["stall_frequency_Hz"]] if var.nf > 1 else [])
            start = {"kind": "screening", "runs": sc["runs"], **sc["best"]}
    x_init = np.clip(x_init, p.lo + 1e-3 * (p.hi - p.lo), p.hi - 1e-3 * (p.hi - p.lo))
    if f0 is None:
        # start at the best of a coarse geometric frequency grid
        grid = _frequency_grid(p)
        sp = _scan(p, base_m, x_init, grid)
        runs += sp.size
        f_start = grid[np.argmax(sp, axis=1)]
    else:
        f_start = np.broadcast_to(np.asarray(f0, float), (var.nf,))
    z = var.z0(x_init, f_start)
    n_user = (p.min_stall_load_N is not None) + (p.max_mass_kg is not None)
    n_phys = _margins(base_m, p, x_init)[0].size
    return State(options=options, base=base_m, z=z,
                 adam=_adam(options.learning_rate, options.iterations).init(jnp.asarray(z)),
                 lam_user=np.zeros(n_user), lam_phys=np.zeros(n_phys), mu=float(mu), runs=runs, start=start)


def step(problem: Problem, state: State) -> State:
    """One iteration: evaluate the iterate with its derivatives, log it, take one Adam step on the
    augmented Lagrangian, and every ``outer_every`` iterations update the multipliers and rescan
    the frequencies. Returns a new state (``state`` is not changed); ``path[-1]`` is the row of the
    iterate just evaluated."""
    p, s, o = problem, state, state.options
    var = _Vars(p)
    if s.z.shape != (var.k + var.nf,):
        raise ValueError(f"the state holds {s.z.size} variables, the problem {var.k + var.nf}: another problem's state")
    names, loads, mu, it = p.names, _loads(p), s.mu, s.iteration
    z = np.array(s.z)
    lam_user, lam_phys = s.lam_user, s.lam_phys
    runs = s.runs
    x, dx_dz = var.x(z)
    f, df_dz = var.f(z)
    theta = np.stack([np.r_[x, f[i]] for i in range(len(loads))])
    t0 = time.perf_counter()
    r = grd.sensitivities(grd.base_batch(s.base, len(loads)), theta, direction_weight(p.direction), np.array(loads),
                          to_design=grd.FactorMap(names, p.envelope), config=p.config, method="fd",
                          rel_step=o.rel_step)
    runs += int(r["runs"])
    pd, dpd = float(r["power_density_W_per_kg"][0]), r["d_power_density"][0]
    ok = bool(observables.STATUS_NAMES[int(r["status"][0])] in ("ok", "not_steady")) and np.isfinite(pd)
    pd_scale = max(abs(pd), 1e-3) if s.pd_scale is None else s.pd_scale
    # objective (minimised) and its gradient in z
    grad_x = -dpd[:-1] / pd_scale
    grad_f = np.zeros(var.nf)
    grad_f[0] = -dpd[-1] / pd_scale
    obj = -pd / pd_scale
    cons = {}
    gi = 0
    if p.min_stall_load_N is not None:
        v_s, dv_s = float(r["speed_m_per_s"][1]), r["d_speed"][1]
        g = (STALL_SPEED_M_PER_S - v_s) / _SPEED_SCALE
        pen, t = _al_term(g, lam_user[gi], mu)
        obj += pen
        grad_x += t * (-dv_s[:-1] / _SPEED_SCALE)
        grad_f[1] += t * (-dv_s[-1] / _SPEED_SCALE)
        cons["stall_speed_m_per_s"] = v_s
        cons["g_stall"] = g
        gi += 1
    mass, dmass = float(r["mass_kg"][0]), r["d_mass"][0]
    if p.max_mass_kg is not None:
        g = (mass - p.max_mass_kg) / p.max_mass_kg
        pen, t = _al_term(g, lam_user[gi], mu)
        obj += pen
        grad_x += t * dmass[:-1] / p.max_mass_kg
        cons["g_mass"] = g
        gi += 1
    marg, jac = _margins(s.base, p, x)
    pen, t = _al_term(-marg, lam_phys, mu)
    obj += float(np.sum(pen))
    grad_x += -(t @ jac)
    grad_z = np.concatenate([grad_x * dx_dz, grad_f * df_dz])
    user_g = [cons[k] for k in ("g_stall", "g_mass") if k in cons]
    status = observables.STATUS_NAMES[int(r["status"][0])]
    feasible = status == "ok" and np.isfinite(pd) and all(g <= o.tol for g in user_g) and bool(np.all(marg > 0))
    row = {"iteration": it, **{n: float(v) for n, v in zip(names, x)}, "frequency_Hz": float(f[0]),
           "power_density_W_per_kg": pd, "mass_kg": mass, "objective": float(obj),
           "time_constant_margin": float(marg[-1]), "status": status, "feasible": feasible,
           "grad_norm": float(np.linalg.norm(grad_z)), "mu": float(mu), "seconds": time.perf_counter() - t0,
           **cons}
    if p.min_stall_load_N is not None:
        row["stall_frequency_Hz"] = float(f[1])
    best = s.best
    if feasible and (best is None or pd > best["power_density_W_per_kg"]):
        best = dict(row)
    if not ok or not np.all(np.isfinite(grad_z)):
        # a failed run: go back to the best point and take smaller steps from there
        if best is not None:
            z = var.z0([best[n] for n in names], [best["frequency_Hz"]] + (
                [best["stall_frequency_Hz"]] if "stall_frequency_Hz" in best else []))
        grad_z = np.zeros_like(grad_z)
    upd, adam = _adam(o.learning_rate, o.iterations).update(jnp.asarray(grad_z), s.adam, jnp.asarray(z))
    z = np.array(optax.apply_updates(jnp.asarray(z), upd))
    jumps = list(s.jumps)
    violation = s.violation
    if (it + 1) % o.outer_every == 0:
        gs = np.array(user_g) if user_g else np.zeros(0)
        lam_user, lam_phys, mu, violation = multiplier_update(lam_user, lam_phys, gs, marg, mu, s.violation, o)
        if o.rescan and it + 1 < o.iterations:
            # speed against frequency can have more than one hill, and the gradient climbs the
            # nearest: rescan the coarse grid at the new design and jump to a clearly better one
            grid = _frequency_grid(p)
            x_new, _ = var.x(z)
            f_now, _ = var.f(z)
            sp = _scan(p, s.base, x_new,
                       np.concatenate([np.tile(grid, (var.nf, 1)), f_now[:, None]], axis=1))
            runs += sp.size
            for i in range(var.nf):
                j, now = int(np.argmax(sp[i, :-1])), sp[i, -1]
                if sp[i, j] > (1.0 + RESCAN_GAIN) * max(now, 0.0) and np.isfinite(sp[i, j]):
                    z[var.k + i] = var.z0(x_new, grid[j])[var.k]
                    jumps.append({"after_iteration": it, "load_N": loads[i], "from_Hz": float(f_now[i]),
                                  "to_Hz": float(grid[j]), "speed_gain": float(sp[i, j] / max(now, 1e-12))})
    return dataclasses.replace(s, z=z, adam=adam, lam_user=lam_user, lam_phys=lam_phys, mu=mu, violation=violation,
                               pd_scale=pd_scale, iteration=it + 1, runs=runs, best=best, path=(*s.path, row),
                               jumps=tuple(jumps))


def convergence(path, window: int = CONVERGENCE_WINDOW) -> dict:
    """Whether an optimisation's path has stopped gaining: the relative gain of its best feasible iterate
    over its last ``window`` iterations.

    ``gain`` is (best of the whole path - best before the last ``window`` rows) / the latter; ``inf``
    where no iterate before them was feasible (or the path is no longer than ``window``: too short to
    tell), NaN where none is feasible at all. ``converged`` is ``gain <= CONVERGED_GAIN``.
    """
    if window < 1:
        raise ValueError(f"the window must be >= 1 iteration, got {window}")

    def best(rows):
        pds = [r["power_density_W_per_kg"] for r in rows if r["feasible"] and np.isfinite(r["power_density_W_per_kg"])]
        return max(pds) if pds else None

    now, before = best(path), best(path[:-window]) if len(path) > window else None
    if now is None:
        gain = math.nan
    elif before is None or not before > 0:
        gain = math.inf
    else:
        gain = (now - before) / before
    return {"window": int(window), "gain": float(gain), "converged": bool(gain <= CONVERGED_GAIN)}


def result(problem: Problem, state: State) -> dict:
    """What :func:`optimize` returns, from a state: the path, the best iterate, the counts, the settings,
    and whether the path had stopped gaining (:func:`convergence`)."""
    o = state.options
    return {"problem": problem_dict(problem), "path": list(state.path), "best": state.best, "runs": state.runs,
            "frequency_jumps": list(state.jumps), "convergence": convergence(list(state.path)),
            "iterations": o.iterations, "learning_rate": o.learning_rate, "rel_step": o.rel_step,
            "penalty": {"mu_first": state.path[0]["mu"] if state.path else state.mu, "mu_last": state.mu,
                        "mu_growth": o.mu_growth, "progress": o.progress},
            "start": dict(state.start)}


def optimize(problem: Problem, *, iterations: int = DEFAULT_ITERATIONS, learning_rate: float = 0.15, mu: float = 10.0,
             outer_every: int = 8, rescan: bool = True, tol: float = 1e-3, x0: Mapping[str, float] | None = None,
             f0: float | None = None,
             base: Design | None = None, rel_step: float = grd.DEFAULT_REL_STEP, screen: int = 0, seed: int = 0,
             mu_growth: float = Options.mu_growth, log: Callable[[dict], None] | None = None) -> dict:
    """Run the optimisation (see the module docstring) and return the path and the best iterate.

    :func:`init`, then ``iterations`` times :func:`step`. Every iteration costs one batch of
    ``2 (k+1) + 1`` runs per point (one point, two with the stall constraint). The start is ``x0``
    (default the base design) at ``f0`` (default the best of a coarse frequency scan), or, with
    ``screen`` > 0, the best of a Latin-hypercube screening of that many runs (seeded with
    ``seed``): the landscape has more than one hill, and a local method started at the prototype
    climbs the nearest. ``log`` gets every iteration's row as it is made. Returns ``path`` (one dict
    per iteration), ``best`` (the best feasible iterate or None), ``runs`` (simulated runs in all,
    screening included), ``convergence`` (whether the best iterate still gained over the last
    iterations: a run that did stopped short of its optimum, and more ``iterations`` go further),
    ``start`` and the problem's settings (:func:`result`). ``mu`` is the first penalty, ``mu_growth``
    its growth where the constraints stall (1: a fixed penalty; :class:`Options`).
    """
    options = Options(iterations=iterations, learning_rate=learning_rate, outer_every=outer_every, rescan=rescan,
                      tol=tol, rel_step=rel_step, mu_growth=mu_growth)
    state = init(problem, x0, f0=f0, base=base, screen=screen, seed=seed, mu=mu, options=options)
    for _ in range(iterations):
        state = step(problem, state)
        if log is not None:
            log(state.path[-1])
    return result(problem, state)


def problem_dict(p: Problem) -> dict:
    return {"load_N": p.load_N, "material": p.material or fct.DEFAULT_MATERIAL,
            "bounds": {n: [lo, hi] for n, lo, hi in p.bounds}, "frequency_bounds_Hz": list(p.frequency_bounds_Hz),
            "min_stall_load_N": p.min_stall_load_N, "max_mass_kg": p.max_mass_kg, "direction": p.direction,
            "settle_taus": p.settle_taus, "envelope": p.envelope, "safety_factor": limits.SAFETY_FACTOR,
            "config": dataclasses.asdict(p.config)}


# --------------------------------------------------------------------------------------------------
# verification and the same-budget sweep


def verify(points: list[dict], problem: Problem, *, base: Design | None = None, frequencies_Hz=None) -> list[dict]:
    """Plain (undifferentiated) peak power density over frequency of designs given as factor dicts.

    Each point is ``{"factors": {...}, "material": name or None}``; adds ``peak_frequency_Hz``,
    ``power_density_W_per_kg``, ``speed_mm_s``, ``mass_kg``, ``status``, ``settle_s``, the design's
    limits at the problem's loads (``buildable``, ``binding_limit``, ``min_margin``, ``nearest_limit``:
    :mod:`jaxworm.physics.limits`, as ``jaxworm check`` gives them) and, with a stall constraint, the
    peak speed at the stall load. Every design runs at its own step and, with the settling constraint
    on, for its own ``VERIFY_SETTLING`` time (:func:`jaxworm.engine.peak.peak_over_frequency`).
    """

    b0 = PROTOTYPE if base is None else base
    grid = np.asarray(DEFAULT_GRID_HZ if frequencies_Hz is None else frequencies_Hz, float)
    loads = [problem.load_N] + ([problem.min_stall_load_N] if problem.min_stall_load_N is not None else [])
    designs, load = [], []
    for pt in points:
        d = fct.apply_factors(b0, pt["factors"], pt.get("material"), problem.envelope)
        for ld in loads:
            designs.append(d)
            load.append(ld)
    batch = jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.array(xs, float)), *designs)
    w = np.full(len(load), direction_weight(problem.direction))
    settling = VERIFY_SETTLING if problem.settle_taus > 0 else None
    res = peak_over_frequency(batch, w, np.array(load), grid, problem.config, refine_points=4, settling=settling)
    _, tau = design_costs(batch, jnp.asarray(w))
    settle_s = np.asarray(settle_times(tau, problem.config.settle_s, settling)[0])
    lim = limits.describe(batch, load_N=_limit_load(problem))
    out = []
    for i, pt in enumerate(points):
        j = i * len(loads)
        row = dict(pt)
        row.update({"buildable": bool(lim["buildable"][j]), "binding_limit": str(lim["binding_limit"][j]),
                    "min_margin": float(lim["min_margin"][j]), "nearest_limit": str(lim["nearest_limit"][j])})
        speed, mass = float(res["speed_m_per_s"][j]), float(res["mass_kg"][j])
        row.update({"peak_frequency_Hz": float(res["best_frequency_Hz"][j]),
                    "power_density_W_per_kg": problem.load_N * speed / mass,
                    "speed_mm_s": 1e3 * speed, "mass_kg": mass,
                    "status": observables.STATUS_NAMES[int(res["status"][j])],
                    "time_constant_s": float(tau[j]), "settle_s": float(settle_s[j])})
        if len(loads) > 1:
            row["stall_load_speed_mm_s"] = 1e3 * float(res["speed_m_per_s"][j + 1])
            row["stall_constraint_met"] = bool(res["speed_m_per_s"][j + 1] >= STALL_SPEED_M_PER_S)
        out.append(row)
    return out


def budget_sweep(problem: Problem, runs: int, *, seed: int = 0, base: Design | None = None) -> dict:
    """The best of a Latin-hypercube sweep of ``runs`` simulated runs over (factors, frequency).

    Each sample is one plain run at (x, f) at the problem's load (and, with the stall constraint, a
    second run at (x, f_s) at the stall load, which counts in the budget), the optimiser's runs. Only
    samples with an ``ok`` status, inside every physical limit and (with
    ``settle_taus``) settled count, as for the optimiser. Returns the best of them and the counts.
    """

    p = problem
    b0 = PROTOTYPE if base is None else base
    base_m = fct.apply_factors(b0, None, p.material) if p.material is not None else b0
    names = p.names
    fmap = grd.FactorMap(names, p.envelope)
    stall = p.min_stall_load_N is not None
    per = 2 if stall else 1
    n = max(1, runs // per)
    u = sample("lhs", n, unit_box(len(names) + per), seed)
    x = p.lo + u[:, :len(names)] * (p.hi - p.lo)
    lf = np.log(p.frequency_bounds_Hz)
    f = np.exp(lf[0] + u[:, len(names):] * (lf[1] - lf[0]))
    w = direction_weight(p.direction)
    theta = np.concatenate([x, f[:, :1]], 1)
    res = grd.plain_values(grd.base_batch(base_m, n), theta, w, p.load_N, to_design=fmap, config=p.config)
    score = np.where((res["status"] == observables.STATUS["ok"]) & np.isfinite(res["power_density_W_per_kg"]),
                     res["power_density_W_per_kg"], -np.inf)
    if stall:
        th2 = np.concatenate([x, f[:, 1:2]], 1)
        r2 = grd.plain_values(grd.base_batch(base_m, n), th2, w, p.min_stall_load_N, to_design=fmap,
                              config=p.config)
        score = np.where(r2["speed_m_per_s"] >= STALL_SPEED_M_PER_S, score, -np.inf)
    if p.max_mass_kg is not None:
        score = np.where(res["mass_kg"] <= p.max_mass_kg, score, -np.inf)
    sampled = jax.vmap(fmap)(grd.base_batch(base_m, n), jnp.asarray(x))
    feas = np.asarray(limits.summary(sampled, _limit_load(p))["buildable"])  # the optimiser's limits
    if p.settle_taus > 0:  # the optimiser's settling margin
        _, tau = design_costs(sampled, jnp.full(n, w))
        feas = feas & (1.0 - _taus_per_s(p) * np.asarray(tau) > 0.0)
    score = np.where(feas, score, -np.inf)
    i = int(np.argmax(score))
    best = None
    if np.isfinite(score[i]):
        best = {**{nm: float(v) for nm, v in zip(names, x[i])}, "frequency_Hz": float(f[i, 0]),
                "power_density_W_per_kg": float(score[i])}
        if stall:
            best["stall_frequency_Hz"] = float(f[i, 1])
    return {"samples": n, "runs": n * per, "best": best, "feasible_samples": int(np.sum(np.isfinite(score)))}


def optimize_all(problem: Problem, materials=None, *, sweep_factors=(1,), seed: int = 0,
                 log: Callable[[dict], None] | None = None, done: Mapping[str, dict] | None = None,
                 on_material: Callable[[str, dict], None] | None = None, **kw) -> dict:
    """Optimise for every tube material, sweep the same budget, and verify all by plain simulation.

    ``materials`` defaults to the problem's material if set, else every known one. ``sweep_factors``
    gives the sweep budgets as multiples of the optimiser's runs. ``done`` holds materials already
    optimised and swept (an interrupted run's ``on_material`` output), which are not run again;
    ``on_material(name, result)`` is called as each material finishes. Returns a dict ready for JSON.
    """
    mats = list(materials) if materials is not None else (
        [problem.material] if problem.material is not None else list(fct.MATERIAL_NAMES))
    per_material = {}
    for mat in mats:
        if done and mat in done:
            per_material[mat] = done[mat]
            continue
        pm = dataclasses.replace(problem, material=mat)
        t = time.perf_counter()
        res = optimize(pm, log=(lambda row, mat=mat: log({"material": mat, **row})) if log else None,
                       seed=seed + 1000, **kw)  # the screening draws other samples than the baseline
        res["seconds"] = time.perf_counter() - t
        res["sweeps"] = []
        for mult in sweep_factors:
            t = time.perf_counter()
            sw = budget_sweep(pm, int(res["runs"] * mult), seed=seed)
            sw["budget_multiple"] = mult
            sw["seconds"] = time.perf_counter() - t
            res["sweeps"].append(sw)
        per_material[mat] = res
        if on_material is not None:
            on_material(mat, res)
    # plain verification: the prototype, every material's optimum and every sweep's best
    pts = [{"label": "prototype", "factors": {}, "material": None}]
    for mat, res in per_material.items():
        if res["best"] is not None:
            pts.append({"label": f"optimum {mat}", "factors": {n: res["best"][n] for n in problem.names},
                        "material": mat, "optimizer_frequency_Hz": res["best"]["frequency_Hz"],
                        "optimizer_power_density_W_per_kg": res["best"]["power_density_W_per_kg"]})
        for sw in res["sweeps"]:
            if sw["best"] is not None:
                pts.append({"label": f"sweep x{sw['budget_multiple']:g} {mat}",
                            "factors": {n: sw["best"][n] for n in problem.names}, "material": mat,
                            "sweep_power_density_W_per_kg": sw["best"]["power_density_W_per_kg"]})
    verified = verify(pts, problem)
    opt_rows = [v for v in verified if v["label"].startswith("optimum") and v["buildable"]]
    # a verified optimum must also be steady there; the others are reported but not chosen
    opt_rows = [v for v in opt_rows if v["status"] == "ok"] or opt_rows
    best_opt = max(opt_rows, key=lambda v: v["power_density_W_per_kg"]) if opt_rows else None
    return {"problem": problem_dict(problem), "materials": per_material, "verified": verified,
            "optimum": best_opt, "reading": reading(best_opt) if best_opt else None}


def reading(opt: dict) -> list[str]:
    """What the optimum's factors say, next to the paper's conclusions (section 6)."""
    lines = []
    for name in fct.CONTINUOUS_FACTORS:
        if name not in opt["factors"]:
            continue
        x = opt["factors"][name]
        move = "kept at" if abs(x - 1.0) < 0.03 else ("raised to" if x > 1 else "lowered to")
        paper = PAPER_DIRECTIONS.get(name)
        lines.append(f"{name}: {move} {x:.3g}" + (f" (paper: {paper})" if paper else " (paper: no conclusion)"))
    mat = opt.get("material") or fct.DEFAULT_MATERIAL
    lines.append(f"tube_material: {mat} (paper: {PAPER_DIRECTIONS['tube_material']})")
    return lines


# --------------------------------------------------------------------------------------------------
# the pieces other design problems share (jaxworm.studies.analyses.robust, jaxworm.studies.analyses.requirement)


def limit_margins(base: Design, problem: Problem, x) -> tuple[np.ndarray, np.ndarray]:
    """Every limit's margin of :mod:`jaxworm.physics.limits` at the problem's largest load and, last,
    the settling margin, at factors ``x`` on ``base`` (> 0 where a limit holds), with their Jacobian in x."""
    return _margins(base, problem, x)


def scenario_margins(bases: Design, problem: Problem, x) -> tuple[np.ndarray, np.ndarray]:
    """Every limit's smallest margin over a batch of models ``bases`` (leaves of shape (M,)) at factors
    ``x``, with its Jacobian in x (the row of the model where each is smallest): the limits of
    :func:`limit_margins` taken in every model at once, one compiled call."""
    fn = _margins_fn(problem.names, problem.envelope)
    val, jac = jax.vmap(fn, in_axes=(0, None, None, None, None))(
        bases, jnp.asarray(x, float), direction_weight(problem.direction), _taus_per_s(problem), _limit_load(problem))
    val, jac = np.asarray(val), np.asarray(jac)
    worst = np.argmin(val, axis=0)
    cols = np.arange(val.shape[1])
    return val[worst, cols], jac[worst, cols]


def worst_violation(user_g, margins) -> float:
    """The largest violation among constraints g <= 0 and margins >= 0 (0 where every one holds)."""
    return float(np.max(np.concatenate([np.ravel(user_g), -np.ravel(np.asarray(margins, float)), [0.0]])))


def grown_penalty(mu: float, violation: float, previous: float, options: Options = Options()) -> float:
    """The penalty after a multiplier update: ``mu`` times ``options.mu_growth`` (at most ``mu_max``) where the
    worst violation is above ``options.tol`` and has not fallen to ``options.progress`` of ``previous``
    (its value at the update before; inf at the first), else ``mu``."""
    if violation > max(options.tol, options.progress * previous):
        return min(mu * options.mu_growth, max(options.mu_max, mu))
    return mu


def multiplier_update(lam_user, lam_phys, user_g, margins, mu: float, previous: float,
                      options: Options = Options()):
    """One outer update of the augmented Lagrangian: the multipliers of the constraints g <= 0 and of the
    margins >= 0, lambda <- max(0, lambda + mu g), then the penalty (:func:`grown_penalty`, against
    ``previous``, the worst violation at the update before). Returns ``(lam_user, lam_phys, mu,
    violation)``, the last the worst violation now."""
    lam_user = np.maximum(0.0, lam_user + mu * np.asarray(user_g, float))
    lam_phys = np.maximum(0.0, lam_phys + mu * (-np.asarray(margins, float)))
    violation = worst_violation(user_g, margins)
    return lam_user, lam_phys, grown_penalty(mu, violation, previous, options), violation


def penalty(g, lam, mu):
    """The augmented-Lagrangian penalty of g <= 0 at multiplier ``lam`` and penalty ``mu``, and its
    derivative in g (the optimiser's)."""
    return _al_term(g, lam, mu)


def adam(learning_rate: float, iterations: int) -> optax.GradientTransformation:
    """The optimiser's Adam on its cosine-decay schedule over ``iterations``."""
    return _adam(learning_rate, iterations)


def optimize_budget(problem, *, iterations: int, screen: int, sweep_factors, materials=None) -> bd.Budget:
    """The cost of ``jaxworm optimize`` (:func:`optimize_all`; :mod:`jaxworm.studies.sweeps.budget`): per
    material a screening of ``screen`` runs, a starting scan, ``iterations`` difference gradients of
    ``2 (k + 1) + 1`` runs per load and the rescans, then the same-budget Latin-hypercube sweeps; every run
    as long as one at the lowest frequency of the search at the stiffest corner's step. Then the plain
    verification."""
    p = problem
    mats = list(materials) if materials is not None else ([p.material] if p.material else list(fct.MATERIAL_NAMES))
    n_loads = 1 + (p.min_stall_load_N is not None)
    k = len(p.names)
    dts = []
    for corner in (p.lo, p.hi):
        d = fct.apply_factors(PROTOTYPE, dict(zip(p.names, corner)), mats[0])
        dts.append(timestep.model_time_step(d, p.direction, p.config.dt_s)[0])
    dt = min(dts)
    f_lo = float(p.frequency_bounds_Hz[0])
    grid_points = START_GRID_POINTS * n_loads
    per_material = (screen + grid_points + iterations * (2 * (k + 1) + 1) * n_loads
                    + (iterations // 8) * grid_points)
    runs = per_material * (1.0 + float(sum(sweep_factors))) * len(mats)
    main = bd.batch_budget("optimize", int(runs), f_lo, dt, settle_s=p.config.settle_s, periods=p.config.n_measure + 1,
                        chunk=64)
    verify_runs = (len(mats) + 2) * n_loads * (len(DEFAULT_GRID_HZ) + 4)
    verify = bd.batch_budget("optimize", verify_runs, float(min(DEFAULT_GRID_HZ)), dt,
                          settle_s=max(VERIFY_SETTLING.max_s, p.config.settle_s), periods=p.config.n_measure + 1,
                          chunk=128, scan=False)
    return bd.combine("optimize", main, verify)
