"""The entry points for a notebook: one call per question, a small frozen result back.

Each function is a thin layer over the library (named in its docstring) that checks its arguments,
turns a direction string and a design given as factor settings into what the library takes, and
returns a frozen dataclass of numpy arrays, floats and strings (statuses as names from
:data:`jaxworm.engine.observables.STATUS_NAMES`). Tables have ``to_frame()`` (a pandas DataFrame).

* :func:`simulate`: one operating point (design, load, frequency);
* :func:`evaluate_grid`: every load x frequency of one design;
* :func:`peak`: the peak of speed over drive frequency at each load, as the paper reports it;
* :func:`sweep_factor`: one design factor varied, peak over frequency at each value and load;
* :func:`gradient`: d (peak power density) / d each continuous design factor;
* :func:`optimize`: maximise power density over the continuous factors and the frequency.

A design is a :class:`jaxworm.Design` (one design: scalar fields) or factor settings on the
prototype, ``{"stack_length": 1.2, "tube_material": "TC4"}`` (:mod:`jaxworm.physics.factors`;
checked against every physical limit). ``direction`` is ``"push"`` or ``"pull"``; ``load_model``
(:func:`simulate`, :func:`evaluate_grid`, :func:`peak`) is ``"force"`` (a constant force, the default)
or ``"hung-mass"`` (the weight of a mass load / g hung at the load point). Bad input raises
``ValueError`` naming the argument. Speeds are in mm/s, everything else in SI units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import jax
import numpy as np

from jaxworm.engine import batch, observables, plans, timestep
from jaxworm.engine import peak as peak_search
from jaxworm.engine.batch import broadcast_design
from jaxworm.engine.peak import DEFAULT_GRID_HZ
from jaxworm.engine.plans import RunConfig
from jaxworm.physics import factors as fct
from jaxworm.physics.design import Design
from jaxworm.physics.model import DIRECTIONS, LOAD_MODELS, direction_weight, load_model_weight
from jaxworm.physics.prototype import PROTOTYPE
from jaxworm.studies.sweeps import budget
from jaxworm.studies.sweeps.budget import DEFAULT_MAX_RUN_STEPS

__all__ = [
    "Gradient",
    "Grid",
    "Optimum",
    "Peak",
    "Run",
    "Sweep",
    "evaluate_grid",
    "gradient",
    "optimize",
    "peak",
    "simulate",
    "sweep_factor",
]


# --- argument checks ------------------------------------------------------------------------------

def _direction(direction) -> str:
    if not isinstance(direction, str) or direction not in DIRECTIONS:
        raise ValueError(f"direction must be 'push' or 'pull', got {direction!r}")
    return direction


def _hung(load_model) -> float:
    if not isinstance(load_model, str) or load_model not in LOAD_MODELS:
        raise ValueError(f"load_model must be 'force' or 'hung-mass', got {load_model!r}")
    return load_model_weight(load_model)


def _settings(settings, name: str) -> tuple[dict, str | None]:
    """(continuous factors, material) of factor settings, checked against every physical limit."""
    if settings is None:
        return {}, None
    if not isinstance(settings, Mapping):
        raise ValueError(f"{name} must be a dict of factor settings such as {{'stack_length': 1.2}}, "
                         f"got {type(settings).__name__}")
    settings = dict(settings)
    material = settings.pop("tube_material", None)
    problems = fct.check_factors(settings, material)
    if problems:
        raise ValueError(f"{name}: " + "; ".join(problems))
    return {k: float(v) for k, v in settings.items()}, (None if material is None else str(material))


def _design(design, name: str = "design", load_N=None) -> Design:
    """One design from a Design (its fields finite) or factor settings on the prototype, refused when the
    model does not hold for it or it cannot be built at the largest of ``load_N`` (its binding limit
    named, :mod:`jaxworm.physics.limits`)."""
    if isinstance(design, Design):
        shapes = {np.shape(leaf) for leaf in jax.tree_util.tree_leaves(design)}
        if shapes != {()}:
            raise ValueError(f"{name} must be one design (scalar fields), got fields of shapes {sorted(shapes)}")
        bad = [f.name for f in dataclasses.fields(design) if not math.isfinite(float(getattr(design, f.name)))]
        if bad:
            raise ValueError(f"{name}: {', '.join(bad)} must be finite, got "
                             + ", ".join(f"{getattr(design, b)!r}" for b in bad))
        broken = [msg for msg, margin in fct.constraint_margins(design).items() if not float(margin) > 0.0]
        if broken:
            raise ValueError(f"{name}: " + "; ".join(broken))
        problem = fct.unbuildable_problem(design, load_N)
        if problem:
            raise ValueError(f"{name}: {problem}")
        return design
    if isinstance(design, Mapping):
        factors, material = _settings(design, name)
        d = fct.apply_factors(PROTOTYPE, factors, material)
        problem = fct.unbuildable_problem(d, load_N)
        if problem:
            raise ValueError(f"{name}: {problem}")
        return d
    raise ValueError(f"{name} must be a jaxworm.Design or a dict of factor settings, got {type(design).__name__}")


def _number(x, name: str, *, positive: bool) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not math.isfinite(v) or (v <= 0.0 if positive else v < 0.0):
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, got {x!r}")
    return v


def _number_list(xs, name: str) -> np.ndarray:
    """A non-empty 1-d float array (a scalar counts as one value), its values not yet checked."""
    try:
        arr = np.atleast_1d(np.asarray(xs, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {xs!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty list of numbers, got shape {arr.shape}")
    return arr


def _numbers(xs, name: str, *, positive: bool) -> np.ndarray:
    """A non-empty 1-d float array (a scalar counts as one value), every value checked."""
    arr = _number_list(xs, name)
    bad = ~np.isfinite(arr) | ((arr <= 0.0) if positive else (arr < 0.0))
    if np.any(bad):
        raise ValueError(f"{name} must be finite numbers {'> 0' if positive else '>= 0'}, got {arr[bad][0]:g}")
    return arr


def _loads(xs, name: str) -> np.ndarray:
    """A non-empty 1-d array of loads (N), each inside the model's load range
    (:func:`jaxworm.physics.factors.load_problems`)."""
    arr = _number_list(xs, name)
    problems = fct.load_problems(arr, name)
    if problems:
        raise ValueError("; ".join(problems))
    return arr


def _max_steps(x) -> float:
    return _number(x, "max_run_steps", positive=True)


def _check_length(name: str, steps: float, detail: str, max_run_steps: float) -> None:
    """Refuse a run of more than ``max_run_steps`` steps: a jitted run cannot be interrupted, so a
    mistyped frequency (0.001 Hz: a period of 6e8 steps) would hold a notebook for hours."""
    if steps > max_run_steps:
        raise ValueError(f"{name}: one run could take {steps:.3g} steps ({detail}), more than "
                         f"max_run_steps={max_run_steps:.3g}; ask for higher frequencies or pass a larger "
                         "max_run_steps")


def _check_runs(design: Design, direction: str, frequencies, config: RunConfig, name: str,
                max_run_steps: float) -> None:
    """The validity range (:func:`jaxworm.engine.timestep.valid_time_step`) and :func:`_check_length` of the
    runs of one design at ``frequencies``."""
    dt, _ = timestep.valid_time_step(design, direction, frequencies, config.dt_s, what=name)
    settle_s, periods = plans.run_periods(config)
    f = np.asarray(frequencies, float)
    steps = budget.run_steps(f, dt, settle_s=settle_s, periods=periods)
    worst = int(np.argmax(steps))
    _check_length(name, float(steps[worst]), f"at {f[worst]:g} Hz, dt {dt:.3g} s, "
                  f"{timestep.steps_per_period(f[worst], dt):.3g} steps a period", max_run_steps)


def _check_sweep(cases, loads, direction: str, grid, config: RunConfig, max_run_steps: float, base: Design) -> None:
    """The checks of :func:`_check_runs` for a sweep: the validity range for the fixed design ``base``, the
    longest run of any case (each at its own step and settling, :func:`jaxworm.studies.sweeps.budget.sweep_budget`)."""
    from jaxworm.studies.sweeps import sweep as sw

    timestep.valid_time_step(base, direction, grid, config.dt_s, what="grid_Hz")
    b = budget.sweep_budget("sweep", cases, loads, direction, grid, sw.DEFAULT_REFINE_POINTS, config,
                            sw.DEFAULT_SETTLING)
    _check_length("grid_Hz", b.longest_run_steps, b.detail, max_run_steps)


def _config(config, default: RunConfig) -> RunConfig:
    if config is None:
        return default
    if not isinstance(config, RunConfig):
        raise ValueError(f"config must be a jaxworm.RunConfig or None, got {type(config).__name__}")
    return config


def _frozen(x, dtype=float) -> np.ndarray:
    """A read-only copy (the results are values: a frozen dataclass holds arrays nobody can change)."""
    a = np.array(x, dtype=dtype)
    a.flags.writeable = False
    return a


def _names(codes) -> np.ndarray:
    codes = np.asarray(codes)
    return _frozen(np.reshape(observables.status_names(codes), codes.shape), dtype=str)


def _frame(columns: dict):
    import pandas as pd

    return pd.DataFrame({k: np.ravel(v) for k, v in columns.items()})


# --- one operating point, a grid, the peak over frequency -----------------------------------------

@dataclasses.dataclass(frozen=True)
class Run:
    """One operating point: steady speed, power, power density, mass and the run's status."""

    load_N: float
    frequency_Hz: float
    direction: str
    speed_mm_s: float
    power_W: float
    power_density_W_per_kg: float
    mass_kg: float
    status: str
    steadiness: float  # relative change of speed still to come (ok below the config's steady_tol, or peak_tol)
    dt_s: float  # the run's time step
    n_steps: int  # steps simulated


def simulate(design=PROTOTYPE, *, load_N, frequency_Hz, direction: str = "push", config: RunConfig | None = None,
             max_run_steps: float = DEFAULT_MAX_RUN_STEPS, load_model: str = "force") -> Run:
    """One operating point (:func:`jaxworm.engine.batch.run_points`; ``config`` defaults to ``RunConfig()``).

    A frequency outside the model's validity range, or whose run could take more than
    ``max_run_steps`` integration steps, raises ``ValueError`` (as in every function here that takes
    frequencies).
    """
    load = _number(load_N, "load_N", positive=False)
    _loads(load, "load_N")
    d = _design(design, load_N=load)
    freq = _number(frequency_Hz, "frequency_Hz", positive=True)
    cfg = _config(config, RunConfig())
    w = direction_weight(_direction(direction))
    hung = _hung(load_model)
    _check_runs(d, direction, [freq], cfg, "frequency_Hz", _max_steps(max_run_steps))
    res = batch.run_points(broadcast_design(d, 1), [w], [load], [freq], cfg, hung=hung)
    return Run(load_N=load, frequency_Hz=freq, direction=direction, speed_mm_s=1e3 * float(res["speed_m_per_s"][0]),
               power_W=float(res["power_W"][0]), power_density_W_per_kg=float(res["power_density_W_per_kg"][0]),
               mass_kg=float(res["mass_kg"][0]), status=observables.STATUS_NAMES[int(res["status"][0])],
               steadiness=float(res["steadiness"][0]), dt_s=float(res["dt_s"][0]), n_steps=int(res["n_steps"][0]))


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """Every (load, frequency) of one design: arrays of shape (n_loads, n_frequencies)."""

    loads_N: np.ndarray
    frequencies_Hz: np.ndarray
    direction: str
    speed_mm_s: np.ndarray
    power_W: np.ndarray
    power_density_W_per_kg: np.ndarray
    mass_kg: np.ndarray
    status: np.ndarray  # names
    steadiness: np.ndarray
    dt_s: np.ndarray
    n_steps: np.ndarray

    def to_frame(self):
        """One row per (load, frequency)."""
        ll, ff = np.meshgrid(self.loads_N, self.frequencies_Hz, indexing="ij")
        return _frame({"load_N": ll, "frequency_Hz": ff, "direction": np.full(ll.shape, self.direction),
                       "speed_mm_s": self.speed_mm_s, "power_W": self.power_W,
                       "power_density_W_per_kg": self.power_density_W_per_kg, "mass_kg": self.mass_kg,
                       "status": self.status, "steadiness": self.steadiness, "dt_s": self.dt_s,
                       "n_steps": self.n_steps})


def evaluate_grid(design=PROTOTYPE, *, loads_N, frequencies_Hz, direction: str = "push",
                  config: RunConfig | None = None, max_run_steps: float = DEFAULT_MAX_RUN_STEPS,
                  load_model: str = "force") -> Grid:
    """Every load x frequency of one design, each its own run (:func:`jaxworm.engine.batch.run_points`)."""
    loads = _loads(loads_N, "loads_N")
    d = _design(design, load_N=loads)
    freqs = _numbers(frequencies_Hz, "frequencies_Hz", positive=True)
    cfg = _config(config, RunConfig())
    w = direction_weight(_direction(direction))
    hung = _hung(load_model)
    _check_runs(d, direction, freqs, cfg, "frequencies_Hz", _max_steps(max_run_steps))
    ll, ff = np.meshgrid(loads, freqs, indexing="ij")
    n = ll.size
    res = batch.run_points(broadcast_design(d, n), np.full(n, w), ll.ravel(), ff.ravel(), cfg, hung=hung)

    def shaped(key, scale=1.0, dtype=float):
        return _frozen(scale * np.reshape(res[key], ll.shape), dtype=dtype)

    return Grid(loads_N=_frozen(loads), frequencies_Hz=_frozen(freqs), direction=direction,
                speed_mm_s=shaped("speed_m_per_s", 1e3), power_W=shaped("power_W"),
                power_density_W_per_kg=shaped("power_density_W_per_kg"), mass_kg=shaped("mass_kg"),
                status=_names(np.reshape(res["status"], ll.shape)), steadiness=shaped("steadiness"),
                dt_s=shaped("dt_s"), n_steps=shaped("n_steps", dtype=np.int64))


@dataclasses.dataclass(frozen=True, eq=False)
class Peak:
    """The peak of speed over drive frequency at each load: arrays of shape (n_loads,).

    Where no frequency gave a usable run (``ok`` or ``not_steady``), the speed and frequency are NaN
    and the status is the worst one seen.
    """

    loads_N: np.ndarray
    direction: str
    grid_Hz: np.ndarray  # the coarse grid searched (refined around its maximum)
    best_frequency_Hz: np.ndarray
    speed_mm_s: np.ndarray
    power_W: np.ndarray
    power_density_W_per_kg: np.ndarray
    mass_kg: np.ndarray
    status: np.ndarray  # names
    steadiness: np.ndarray

    def to_frame(self):
        """One row per load."""
        return _frame({"load_N": self.loads_N, "direction": np.full(self.loads_N.shape, self.direction),
                       "best_frequency_Hz": self.best_frequency_Hz, "speed_mm_s": self.speed_mm_s,
                       "power_W": self.power_W, "power_density_W_per_kg": self.power_density_W_per_kg,
                       "mass_kg": self.mass_kg, "status": self.status, "steadiness": self.steadiness})


def peak(design=PROTOTYPE, *, loads_N, direction: str = "push", grid_Hz=None, config: RunConfig | None = None,
         max_run_steps: float = DEFAULT_MAX_RUN_STEPS, load_model: str = "force") -> Peak:
    """Peak speed over frequency at each load (:func:`jaxworm.engine.peak.peak_over_frequency`).

    ``grid_Hz`` is the coarse frequency grid (default :data:`jaxworm.engine.peak.DEFAULT_GRID_HZ`).
    """
    loads = _loads(loads_N, "loads_N")
    d = _design(design, load_N=loads)
    grid = _numbers(DEFAULT_GRID_HZ if grid_Hz is None else grid_Hz, "grid_Hz", positive=True)
    cfg = _config(config, RunConfig())
    w = direction_weight(_direction(direction))
    hung = _hung(load_model)
    _check_runs(d, direction, grid, cfg, "grid_Hz", _max_steps(max_run_steps))
    n = loads.size
    res = peak_search.peak_over_frequency(broadcast_design(d, n), np.full(n, w), loads, grid, cfg, hung=hung)
    return Peak(loads_N=_frozen(loads), direction=direction, grid_Hz=_frozen(np.sort(grid)),
                best_frequency_Hz=_frozen(res["best_frequency_Hz"]), speed_mm_s=_frozen(1e3 * res["speed_m_per_s"]),
                power_W=_frozen(res["power_W"]), power_density_W_per_kg=_frozen(res["power_density_W_per_kg"]),
                mass_kg=_frozen(res["mass_kg"]), status=_names(res["status"]), steadiness=_frozen(res["steadiness"]))


# --- a factor sweep -------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """One factor varied: the peak over frequency at each value and load, arrays (n_values, n_loads).

    Designs outside the model, and (unless ``sweep_factor(skip_unbuildable=False)``) designs that
    cannot be built, are not simulated: status ``infeasible``, NaN results. ``buildable``,
    ``binding_limit`` and ``min_margin`` say which can be built (:mod:`jaxworm.physics.limits`).
    """

    factor: str
    values: np.ndarray  # numbers, or material names for tube_material
    loads_N: np.ndarray
    direction: str
    best_frequency_Hz: np.ndarray
    speed_mm_s: np.ndarray
    power_W: np.ndarray
    power_density_W_per_kg: np.ndarray
    mass_kg: np.ndarray
    status: np.ndarray  # names
    steadiness: np.ndarray
    buildable: np.ndarray
    binding_limit: np.ndarray
    min_margin: np.ndarray

    def to_frame(self):
        """One row per (value, load), with the columns of ``jaxworm sweep``'s CSV."""
        from jaxworm.studies.sweeps.sweep import CSV_COLUMNS

        vv, ll = np.meshgrid(np.arange(self.values.size), self.loads_N, indexing="ij")
        cols = {"factor": np.full(vv.shape, self.factor), "factor_value": self.values[vv],
                "direction": np.full(vv.shape, self.direction), "load_N": ll,
                "best_frequency_Hz": self.best_frequency_Hz, "speed_mm_s": self.speed_mm_s, "power_W": self.power_W,
                "mass_kg": self.mass_kg, "power_density_W_per_kg": self.power_density_W_per_kg, "status": self.status,
                "buildable": self.buildable, "binding_limit": self.binding_limit, "min_margin": self.min_margin}
        frame = _frame(cols)
        frame["steadiness"] = np.ravel(self.steadiness)
        return frame[list(CSV_COLUMNS) + ["steadiness"]]


def sweep_factor(factor: str, values, *, loads_N, direction: str = "push", fixed: Mapping | None = None,
                 grid_Hz=None, config: RunConfig | None = None, workers: int = 1,
                 max_run_steps: float = DEFAULT_MAX_RUN_STEPS, envelope: str = fct.DEFAULT_ENVELOPE,
                 skip_unbuildable: bool = True) -> Sweep:
    """Vary one design factor over ``values`` with the others at ``fixed`` (factor settings; default the prototype's).

    :func:`jaxworm.studies.sweeps.sweep.one_factor_cases` and :func:`~jaxworm.studies.sweeps.sweep.run_sweep` with the
    sweeps' defaults (``config`` :data:`~jaxworm.studies.sweeps.sweep.SWEEP_CONFIG`, ``grid_Hz``
    :data:`~jaxworm.studies.sweeps.sweep.DEFAULT_GRID_HZ`, its settling rule, the growing ``envelope``, designs
    that cannot be built left out unless ``skip_unbuildable`` is False), in this process unless
    ``workers`` > 1.
    """
    from jaxworm.studies.sweeps import sweep as sw

    if factor not in fct.FACTOR_NAMES:
        raise ValueError(f"factor must be one of {', '.join(fct.FACTOR_NAMES)}, got {factor!r}")
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)) or len(values) == 0:
        raise ValueError(f"values must be a non-empty list, got {values!r}")
    if factor == "tube_material":
        bad = [v for v in values if v not in fct.MATERIAL_NAMES]
        if bad:
            raise ValueError(f"values: unknown tube material {bad[0]!r}; known: {', '.join(fct.MATERIAL_NAMES)}")
        vals = _frozen([str(v) for v in values], dtype=str)
    else:
        vals = _frozen(_numbers(values, "values", positive=True))
    fixed_factors, material = _settings(fixed, "fixed")
    if factor in fixed_factors or (factor == "tube_material" and material is not None):
        raise ValueError(f"fixed must not hold the swept factor {factor!r}")
    loads = _loads(loads_N, "loads_N")
    _direction(direction)
    grid = _numbers(sw.DEFAULT_GRID_HZ if grid_Hz is None else grid_Hz, "grid_Hz", positive=True)
    if grid.size < 2:
        raise ValueError("grid_Hz needs at least two frequencies")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    cfg = _config(config, sw.SWEEP_CONFIG)
    cases = sw.one_factor_cases(factor, list(vals), fixed_factors, material)
    _check_sweep(cases, loads, direction, grid, cfg, _max_steps(max_run_steps),
                 fct.apply_factors(PROTOTYPE, fixed_factors, material))
    fct.check_envelope(envelope)
    res = sw.run_sweep(cases, loads, direction, grid=grid, config=cfg, workers=workers, envelope=envelope,
                       skip_unbuildable=bool(skip_unbuildable))
    shape = (len(cases), loads.size)

    def shaped(x, scale=1.0):
        return _frozen(scale * np.reshape(x, shape))

    return Sweep(factor=factor, values=vals, loads_N=_frozen(loads), direction=direction,
                 best_frequency_Hz=shaped(res.best_frequency_Hz), speed_mm_s=shaped(res.speed_m_per_s, 1e3),
                 power_W=shaped(res.power_W), power_density_W_per_kg=shaped(res.power_density_W_per_kg),
                 mass_kg=shaped(res.mass_kg), status=_names(np.reshape(res.status, shape)),
                 steadiness=shaped(res.steadiness), buildable=_frozen(np.reshape(res.buildable, shape), dtype=bool),
                 binding_limit=_frozen(np.reshape(res.binding_limit, shape).astype(str), dtype=str),
                 min_margin=shaped(res.min_margin))


# --- the gradient ---------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Gradient:
    """d (peak power density) / d each continuous design factor at each load.

    ``d_power_density`` has shape (n_loads, n_factors), in W/kg per unit of the factor (a multiplier
    on the prototype); ``d_ok`` is False where a difference's runs were not clean. By the envelope
    theorem the peak's gradient is taken at the peak frequency, where ``d_power_density_d_frequency``
    (W/kg/Hz) should be near zero.
    """

    factors: tuple[str, ...]
    factor_values: np.ndarray  # (n_factors,): the design's factor settings
    material: str
    loads_N: np.ndarray
    direction: str
    method: str
    best_frequency_Hz: np.ndarray
    power_density_W_per_kg: np.ndarray
    status: np.ndarray  # names
    d_power_density: np.ndarray
    d_power_density_d_frequency: np.ndarray
    d_ok: np.ndarray

    def to_frame(self):
        """One row per (load, factor)."""
        nl, nf = self.d_power_density.shape
        li, fi = np.meshgrid(np.arange(nl), np.arange(nf), indexing="ij")
        return _frame({"load_N": self.loads_N[li], "factor": np.asarray(self.factors)[fi],
                       "factor_value": self.factor_values[fi], "best_frequency_Hz": self.best_frequency_Hz[li],
                       "power_density_W_per_kg": self.power_density_W_per_kg[li],
                       "d_power_density_d_factor": self.d_power_density, "ok": self.d_ok,
                       "status": self.status[li]})


def gradient(design_settings: Mapping | None = None, *, load_N, direction: str = "push", grid_Hz=None,
             config: RunConfig | None = None, method: str = "fd", rel_step: float | None = None,
             max_run_steps: float = DEFAULT_MAX_RUN_STEPS) -> Gradient:
    """Gradient of the peak power density in the continuous factors
    (:func:`jaxworm.studies.design.gradients.peak_gradients`).

    ``design_settings`` are factor settings on the prototype (default: the prototype); ``load_N`` one load
    or several; ``grid_Hz`` the coarse grid of the peak search (default the gradients'
    :data:`jaxworm.engine.peak.DEFAULT_GRID_HZ`); ``method`` ``"fd"``: central differences of relative
    step ``rel_step`` of the steady runs at each load's peak frequency, the slope of the peak that
    :func:`peak` reports (:mod:`jaxworm.studies.design.gradients`).
    """
    from jaxworm.studies.design import gradients as grd

    factors, material = _settings(design_settings, "design_settings")
    loads = _loads(load_N, "load_N")
    _design(design_settings or {}, "design_settings", load_N=loads)  # refused when it cannot be built
    _direction(direction)
    grid = None if grid_Hz is None else _numbers(grid_Hz, "grid_Hz", positive=True)
    if method not in grd.METHODS:
        raise ValueError(f"method must be one of {grd.METHODS}, got {method!r}")
    kw = {}
    if rel_step is not None:
        if method != "fd":
            raise ValueError("rel_step is the step of method='fd'")
        kw["rel_step"] = _number(rel_step, "rel_step", positive=True)
        if kw["rel_step"] >= 0.5:
            raise ValueError(f"rel_step must be a relative step below 0.5, got {rel_step!r}")
    cfg = _config(config, grd.DEFAULT_CONFIG)
    _check_runs(fct.apply_factors(PROTOTYPE, factors, material), direction,
                DEFAULT_GRID_HZ if grid is None else grid, cfg, "grid_Hz", _max_steps(max_run_steps))
    res = grd.peak_gradients(loads, factors, material=material, direction=direction,
                             config=cfg, frequencies_Hz=grid, method=method, **kw)
    names = tuple(res["names"][:-1])
    return Gradient(factors=names, factor_values=_frozen(res["theta"][0, :-1]),
                    material=material or fct.DEFAULT_MATERIAL, loads_N=_frozen(loads), direction=direction,
                    method=method, best_frequency_Hz=_frozen(res["theta"][:, -1]),
                    power_density_W_per_kg=_frozen(res["power_density_W_per_kg"]), status=_names(res["status"]),
                    d_power_density=_frozen(res["d_power_density"][:, :-1]),
                    d_power_density_d_frequency=_frozen(res["d_power_density"][:, -1]),
                    d_ok=_frozen(res["d_ok"][:, :-1], dtype=bool))


# --- the optimiser --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Optimum:
    """The best feasible iterate of a gradient-based optimisation, and its path.

    ``found`` is False when no iterate was feasible (then the optimum's values are NaN). ``verified_*``
    is the plain peak over frequency (:func:`peak` with the optimisation's ``config``: each run its
    own, another code path than the optimiser's runs at given frequencies) of the optimum design at
    the load; NaN and None when not verified. ``converged`` says whether the best feasible iterate had
    stopped gaining over the path's last iterations (:func:`jaxworm.studies.design.optimize.convergence`):
    where it had not, the optimum lies further on, and more ``iterations`` reach it.
    """

    load_N: float
    material: str
    direction: str
    factors: tuple[str, ...]
    found: bool
    factor_values: np.ndarray  # (n_factors,)
    frequency_Hz: float
    power_density_W_per_kg: float
    mass_kg: float
    status: str
    runs: int  # simulated runs, screening included
    path_factor_values: np.ndarray  # (iterations, n_factors)
    path_frequency_Hz: np.ndarray
    path_power_density_W_per_kg: np.ndarray
    path_status: np.ndarray  # names
    path_feasible: np.ndarray
    verified_frequency_Hz: float
    verified_power_density_W_per_kg: float
    verified_status: str | None
    converged: bool  # the best iterate gained less than CONVERGED_GAIN over the last iterations
    convergence_gain: float  # that gain, relative (inf: too short a path to tell; NaN: nothing feasible)

    def settings(self) -> dict:
        """The optimum as factor settings (for :func:`simulate`, :func:`peak`, :func:`gradient`)."""
        return {**{n: float(v) for n, v in zip(self.factors, self.factor_values, strict=True)},
                "tube_material": self.material}

    def to_frame(self):
        """The path: one row per iteration."""
        cols = {"iteration": np.arange(self.path_frequency_Hz.size)}
        cols.update({n: self.path_factor_values[:, j] for j, n in enumerate(self.factors)})
        cols.update({"frequency_Hz": self.path_frequency_Hz, "power_density_W_per_kg": self.path_power_density_W_per_kg,
                     "status": self.path_status, "feasible": self.path_feasible})
        return _frame(cols)


def optimize(*, load_N, material: str | None = None, bounds: Mapping | None = None, iterations: int = 20,
             direction: str = "push", learning_rate: float = 0.15, screen: int = 0, seed: int = 0,
             config: RunConfig | None = None, settle_taus: float | None = None, min_stall_load_N: float | None = None,
             max_mass_kg: float | None = None, verify: bool = True) -> Optimum:
    """Maximise power density at ``load_N`` over the factors in ``bounds`` and the frequency, for one tube material.

    :class:`jaxworm.studies.design.optimize.Problem` and :func:`jaxworm.studies.design.optimize.optimize`. ``bounds``
    maps factors to ``(lo, hi)`` (default every continuous factor, ``DEFAULT_BOUNDS``); ``material``
    defaults to the prototype's. Cheaper than ``jaxworm optimize``: one material, 20 iterations from
    the prototype (``screen`` > 0 starts from the best of a Latin-hypercube screening of that many
    runs), no same-budget sweep; ``verify`` re-runs the optimum with :func:`peak`. Twenty iterations
    are a look, not an optimum: :attr:`Optimum.converged` says whether the path had stopped gaining.
    """
    from jaxworm.studies.design import optimize as opt

    load = _number(load_N, "load_N", positive=True)
    _loads(load, "load_N")
    if material is not None and material not in fct.MATERIAL_NAMES:
        raise ValueError(f"material must be one of {', '.join(fct.MATERIAL_NAMES)}, got {material!r}")
    if bounds is not None:
        if not isinstance(bounds, Mapping) or not bounds:
            raise ValueError(f"bounds must be a non-empty dict {{factor: (lo, hi)}}, got {bounds!r}")
        for name, b in bounds.items():
            if name not in fct.CONTINUOUS_FACTORS:
                raise ValueError(f"bounds: unknown continuous factor {name!r}; known: "
                                 f"{', '.join(fct.CONTINUOUS_FACTORS)}")
            try:
                lo, hi = (float(v) for v in b)
            except (TypeError, ValueError):
                raise ValueError(f"bounds of {name} must be a pair (lo, hi), got {b!r}") from None
            if not (0.0 < lo < hi < math.inf):
                raise ValueError(f"bounds of {name} must satisfy 0 < lo < hi, got {b!r}")
    for name, v in (("iterations", iterations), ("screen", screen), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (name == "iterations"):
            raise ValueError(f"{name} must be an integer >= {int(name == 'iterations')}, got {v!r}")
    _direction(direction)
    lr = _number(learning_rate, "learning_rate", positive=True)
    kw = {}
    if settle_taus is not None:
        kw["settle_taus"] = _number(settle_taus, "settle_taus", positive=False)
    if min_stall_load_N is not None:
        kw["min_stall_load_N"] = _number(min_stall_load_N, "min_stall_load_N", positive=True)
    if max_mass_kg is not None:
        kw["max_mass_kg"] = _number(max_mass_kg, "max_mass_kg", positive=True)
    cfg = _config(config, RunConfig())
    problem = opt.Problem.make(None if bounds is None else {k: tuple(v) for k, v in bounds.items()}, load_N=load,
                               material=material, direction=direction, config=cfg, **kw)
    res = opt.optimize(problem, iterations=int(iterations), learning_rate=lr, screen=int(screen), seed=int(seed))
    names = problem.names
    path = res["path"]
    best = res["best"]
    nan = float("nan")
    mat = material or fct.DEFAULT_MATERIAL
    values = np.array([best[n] for n in names]) if best else np.full(len(names), nan)
    v_f, v_pd, v_status = nan, nan, None
    if best and verify:
        check = peak({**dict(zip(names, values, strict=True)), "tube_material": mat}, loads_N=[load],
                     direction=direction, config=cfg)
        v_f, v_pd = float(check.best_frequency_Hz[0]), float(check.power_density_W_per_kg[0])
        v_status = str(check.status[0])
    return Optimum(
        load_N=load, material=mat, direction=direction, factors=names, found=best is not None,
        factor_values=_frozen(values), frequency_Hz=best["frequency_Hz"] if best else nan,
        power_density_W_per_kg=best["power_density_W_per_kg"] if best else nan,
        mass_kg=best["mass_kg"] if best else nan, status=best["status"] if best else path[-1]["status"],
        runs=int(res["runs"]), path_factor_values=_frozen([[row[n] for n in names] for row in path]),
        path_frequency_Hz=_frozen([row["frequency_Hz"] for row in path]),
        path_power_density_W_per_kg=_frozen([row["power_density_W_per_kg"] for row in path]),
        path_status=_frozen([row["status"] for row in path], dtype=str),
        path_feasible=_frozen([row["feasible"] for row in path], dtype=bool),
        verified_frequency_Hz=v_f, verified_power_density_W_per_kg=v_pd, verified_status=v_status,
        converged=bool(res["convergence"]["converged"]), convergence_gain=float(res["convergence"]["gain"]))
