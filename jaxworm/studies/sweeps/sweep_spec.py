"""Sweep definitions: a TOML file names the factor, its values, the loads and the direction.

Example (``jaxworm/studies/sweeps/specs/fig14b.toml``, found by the name ``fig14b``)::

    name = "fig14b"
    title = "Stack length (paper Fig. 14b)"
    factor = "stack_length"
    range = { start = 0.4, stop = 2.4, step = 0.2 }   # or: values = [0.5, 1.0, 1.5]
    loads_N = [300, 500, 700]
    direction = "push"                                  # optional, default push
    fixed = { stack_diameter = 1.1 }                    # optional: other factors held off 1.0
    material = "2A12"                                   # optional: the tube material held

    [frequencies]                                       # optional
    grid_Hz = [50, 63, 79, 100, 125, 157, 198, 250]     # or start/stop/step
    refine_points = 4

    envelope = "fixed"      # optional: "grow" or "fixed" (default for one factor: fixed, the paper's)
    unbuildable = "run"     # optional: "run" (mark) or "skip" designs that cannot be built

    [run]                                               # optional
    start = "steady"        # or "rest": start from rest and settle (see jaxworm.engine.plans)
    settle_s = 0.4          # least settling time (s) of a start from rest
    n_measure = 4
    peak_tol = 0.003        # steadiness asked of the run a point reports (steady_tol = 0.01 of the others)
    confirm = true          # check each peak with a run from a cold start at its frequency
    settle_taus = 5         # settle this many rotor-coupler time constants (0: settle_s for all)
    max_settle_s = 1.2

For ``factor = "tube_material"`` the values are material names. Every key is checked: a malformed
spec raises :class:`SpecError` naming the file and the key.

``envelope`` says how the housing follows resized parts (:func:`jaxworm.physics.factors.apply_factors`)
and ``unbuildable`` whether designs that cannot be built (:mod:`jaxworm.physics.limits`) are run and
marked or left out (status ``infeasible``). A one-factor spec defaults to the paper's fixed 49 mm
envelope with every design run and marked (the paper's figures: their tables and figures show which
designs would not fit or hold); a multi-factor spec to the growing envelope with designs that cannot
be built left out.

A *multi-factor* spec names several factors in a ``[factors]`` table instead of ``factor``; the grid
is their Cartesian product (the materials included), every design at every load (``jaxworm/studies/sweeps/specs/
grid9.toml``)::

    name = "grid2"
    loads_N = [500]
    [factors]
    stack_length = [0.8, 1.0, 1.2]                      # values
    thread_lead = { start = 0.8, stop = 1.2, num = 3 }  # or a range, as above
    tube_material = ["45_steel", "2A12"]                # material names

    [design]                                            # optional, default kind = "full"
    kind = "sobol"          # "full": the product; "subset": n designs of the product drawn without
    n = 64                  # replacement; "sobol" (scrambled, n a power of two) or "lhs": n points
    seed = 0                # over [min, max] of each factor's values, materials drawn evenly

``fixed``, ``material``, ``frequencies`` and ``run`` mean what they mean for one factor (a factor
of the grid may not also be fixed). Such a spec parses to a :class:`GridSpec`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS
from jaxworm.engine.plans import STARTS, RunConfig
from jaxworm.physics import factors as fct
from jaxworm.physics.model import DIRECTIONS

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as a package (a dependency there)
    import tomli as tomllib


class SpecError(ValueError):
    """A sweep definition that cannot be used; the message names the file and the key."""


_TOP_KEYS = {"name", "title", "factor", "values", "range", "loads_N", "direction", "fixed", "material",
             "frequencies", "run", "paper", "envelope", "unbuildable"}
_GRID_TOP_KEYS = {"name", "title", "factors", "design", "loads_N", "direction", "fixed", "material",
                  "frequencies", "run", "paper", "envelope", "unbuildable"}
#: What a spec does with designs that cannot be built: run them and mark them, or leave them out.
UNBUILDABLE = ("run", "skip")
_DESIGN_KEYS = {"kind", "n", "seed"}
#: How a multi-factor spec picks its designs (see the module docstring).
DESIGN_KINDS = ("full", "subset", "sobol", "lhs")
_FREQ_KEYS = {"grid_Hz", "start", "stop", "step", "refine_points"}
#: The ``[run]`` keys that are RunConfig fields, and all of them (with the settling rule's).
_CONFIG_KEYS = ("settle_s", "n_measure", "steady_tol", "peak_tol", "confirm", "start")
_RUN_KEYS = {*_CONFIG_KEYS, "settle_taus", "max_settle_s"}
_RANGE_KEYS = {"start", "stop", "step", "num"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpecSettings:
    """What every spec says beside its designs: its name, the loads, direction and held factors, and
    how its points are run (frequencies, ``[run]``)."""

    name: str
    title: str
    loads_N: tuple[float, ...]
    direction: str = "push"
    fixed: tuple[tuple[str, float], ...] = ()
    material: str | None = None
    grid_Hz: tuple[float, ...] | None = None
    refine_points: int | None = None
    run: tuple[tuple[str, float], ...] = ()
    paper: str = ""  # the paper's finding for this figure, for reports
    source: str = ""
    envelope: str = "grow"  # jaxworm.physics.factors.ENVELOPES
    unbuildable: str = "skip"  # one of UNBUILDABLE

    def run_config(self, default: RunConfig) -> RunConfig:
        """``default`` with this spec's ``[run]`` settings."""
        run = {k: v for k, v in self.run if k in _CONFIG_KEYS}
        return dataclasses.replace(default, **run) if run else default

    def settling(self):
        """The settling rule (:class:`jaxworm.studies.sweeps.sweep.Settling`); ``settle_taus = 0`` turns it off."""
        from .sweep import DEFAULT_SETTLING

        run = dict(self.run)
        changes = {}
        if "settle_taus" in run:
            if run["settle_taus"] == 0:
                return None
            changes["taus"] = run["settle_taus"]
        if "max_settle_s" in run:
            changes["max_s"] = run["max_settle_s"]
        return dataclasses.replace(DEFAULT_SETTLING, **changes) if changes else DEFAULT_SETTLING

    def plan(self, cases=None, *, config: RunConfig | None = None, settling="spec",
             chunk_points: int = DEFAULT_CHUNK_POINTS,
             envelope: str | None = None):
        """The :class:`~jaxworm.studies.sweeps.sweep.SweepPlan` of this spec's cases (or of ``cases`` under its
        settings): its loads, direction, frequencies, refinement, envelope (``envelope`` overrides it)
        and what it does with designs that cannot be built; ``config`` (default: the sweeps'
        :data:`~jaxworm.studies.sweeps.sweep.SWEEP_CONFIG` with the spec's ``[run]``) and ``settling`` (default:
        the spec's rule) as given."""
        from . import sweep as sw

        refine = sw.DEFAULT_REFINE_POINTS if self.refine_points is None else self.refine_points
        return sw.SweepPlan(tuple(self.cases() if cases is None else cases), self.loads_N, self.direction,
                            grid_Hz=self.grid_Hz or sw.DEFAULT_GRID_HZ, refine_points=refine,
                            config=self.run_config(sw.SWEEP_CONFIG) if config is None else config,
                            chunk_points=chunk_points, settling=self.settling() if settling == "spec" else settling,
                            envelope=self.envelope if envelope is None else envelope,
                            skip_unbuildable=self.unbuildable == "skip")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepSpec(SpecSettings):
    """A parsed sweep definition: one factor over its values."""

    factor: str
    values: tuple  # floats, or material names for tube_material

    def cases(self):
        """The sweep's :class:`~jaxworm.studies.sweeps.sweep.Case` list, in value order."""
        from .sweep import one_factor_cases

        return one_factor_cases(self.factor, self.values, dict(self.fixed), self.material)


#: Result columns of a multi-factor table, after one column per design factor (:data:`FACTOR_NAMES`).
GRID_RESULT_COLUMNS = ("load_N", "best_frequency_Hz", "speed_mm_s", "power_W", "mass_kg", "power_density_W_per_kg",
                       "status", "buildable", "binding_limit", "min_margin", "nearest_limit", "violated_limits")


@dataclasses.dataclass(frozen=True, kw_only=True)
class GridSpec(SpecSettings):
    """A parsed multi-factor spec: the product of several factors' values, or a sample of their ranges."""

    factors: tuple[tuple[str, tuple], ...]  # (factor, values) in FACTOR_NAMES order
    kind: str = "full"  # one of DESIGN_KINDS
    n: int | None = None  # designs of a subset or a sampled design
    seed: int = 0

    @property
    def full_size(self) -> int:
        """Designs in the full product of the factors' values."""
        return math.prod(len(v) for _, v in self.factors)

    @property
    def n_designs(self) -> int:
        return self.full_size if self.kind == "full" else int(self.n)

    def designs(self) -> dict[str, np.ndarray]:
        """Every design's nine factors: a dict of arrays of shape (n_designs,), FACTOR_NAMES order.

        Factors the spec does not vary hold their ``fixed`` value (1.0 if none) and the tube
        material ``material`` (the prototype's if none). The full product runs with the last named
        factor fastest; a subset is drawn without replacement and kept in product order.
        """
        names = [f for f, _ in self.factors]
        levels = [v for _, v in self.factors]
        n = self.n_designs
        picked: dict[str, np.ndarray] = {}
        if self.kind in ("full", "subset"):
            if self.kind == "full":
                flat = np.arange(self.full_size)
            else:
                flat = np.sort(np.random.default_rng(self.seed).choice(self.full_size, n, replace=False))
            idx = np.unravel_index(flat, [len(v) for v in levels]) if levels else ()
            for name, vals, i in zip(names, levels, idx, strict=True):
                picked[name] = np.asarray(vals, dtype=object if name == "tube_material" else float)[i]
        else:
            from .sampling import sample, unit_box

            varied = [k for k, v in enumerate(levels) if len(v) > 1]
            u = sample(self.kind, n, unit_box(len(varied)), self.seed)
            for name, vals in zip(names, levels, strict=True):
                picked[name] = np.full(n, vals[0], dtype=object if name == "tube_material" else float)
            for col, k in enumerate(varied):
                name, vals = names[k], levels[k]
                if name == "tube_material":  # equal strata of the unit interval, one per material
                    pick = np.minimum((u[:, col] * len(vals)).astype(int), len(vals) - 1)
                    picked[name] = np.asarray(vals, dtype=object)[pick]
                else:
                    lo, hi = min(vals), max(vals)
                    picked[name] = lo + u[:, col] * (hi - lo)
        fixed = dict(self.fixed)
        out = {}
        for name in fct.FACTOR_NAMES:
            if name in picked:
                out[name] = picked[name]
            elif name == "tube_material":
                out[name] = np.full(n, self.material or fct.DEFAULT_MATERIAL, dtype=object)
            else:
                out[name] = np.full(n, float(fixed.get(name, 1.0)))
        return out

    def cases(self) -> list:
        """One :class:`~jaxworm.studies.sweeps.sweep.Case` per design, in :meth:`designs` order."""
        from .sweep import Case

        d = self.designs()
        return [Case.of({k: d[k][i] for k in fct.CONTINUOUS_FACTORS}, str(d["tube_material"][i]), self.name, float(i))
                for i in range(self.n_designs)]

    def frame(self, result):
        """The result of running :meth:`cases` as a table: one row per (design, load), design outer;
        a column per factor, then :data:`GRID_RESULT_COLUMNS`."""
        import pandas as pd

        from .sweep import STATUS_NAMES

        nl = len(result.loads_N)
        d = self.designs()
        table = {k: np.repeat(v, nl) for k, v in d.items()}
        table["load_N"] = result.point_loads
        table["best_frequency_Hz"] = result.best_frequency_Hz
        table["speed_mm_s"] = 1e3 * result.speed_m_per_s
        table["power_W"] = result.power_W
        table["mass_kg"] = result.mass_kg
        table["power_density_W_per_kg"] = result.power_density_W_per_kg
        table["status"] = [STATUS_NAMES[int(c)] for c in result.status]
        table["buildable"] = np.asarray(result.buildable, bool)
        table["binding_limit"] = np.asarray(result.binding_limit, dtype=object).astype(str)
        table["min_margin"] = np.asarray(result.min_margin, float)
        table["nearest_limit"] = np.asarray(result.nearest_limit, dtype=object).astype(str)
        table["violated_limits"] = np.asarray(result.violated_limits, dtype=object).astype(str)
        frame = pd.DataFrame(table)
        frame["tube_material"] = frame["tube_material"].astype(str)
        return frame

    def to_dict(self) -> dict:
        """The spec as plain data (for provenance)."""
        out = dataclasses.asdict(self)
        out["factors"] = {k: list(v) for k, v in self.factors}
        return out


def _err(src: str, key: str, msg: str) -> SpecError:
    return SpecError(f"{src}: {key}: {msg}")


def _number(src, key, x, *, positive=False, nonneg=False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise _err(src, key, f"must be a number, got {x!r}")
    x = float(x)
    if not math.isfinite(x) or (positive and x <= 0) or (nonneg and x < 0):
        cond = "> 0" if positive else ">= 0" if nonneg else "finite"
        raise _err(src, key, f"must be {cond}, got {x!r}")
    return x


def _numbers(src, key, xs, **kw) -> tuple[float, ...]:
    if not isinstance(xs, list) or not xs:
        raise _err(src, key, f"must be a non-empty list of numbers, got {xs!r}")
    return tuple(_number(src, f"{key}[{i}]", x, **kw) for i, x in enumerate(xs))


def _table(src, key, x, known: set[str]) -> dict:
    if not isinstance(x, dict):
        raise _err(src, key, f"must be a table, got {x!r}")
    unknown = sorted(set(x) - known)
    if unknown:
        raise _err(src, f"{key}.{unknown[0]}", f"unknown key; known keys: {', '.join(sorted(known))}")
    return x


def _range(src, key, r) -> tuple[float, ...]:
    r = _table(src, key, r, _RANGE_KEYS)
    for k in ("start", "stop"):
        if k not in r:
            raise _err(src, f"{key}.{k}", "missing")
    start = _number(src, f"{key}.start", r["start"])
    stop = _number(src, f"{key}.stop", r["stop"])
    if stop < start:
        raise _err(src, f"{key}.stop", f"must be >= start ({start:g}), got {stop:g}")
    if ("step" in r) == ("num" in r):
        raise _err(src, key, "give exactly one of step and num")
    from .defaults import MAX_LIST_VALUES

    if "step" in r:
        step = _number(src, f"{key}.step", r["step"], positive=True)
        span = math.floor((stop - start) / step + 1e-9) + 1  # a float: counted before anything is built
        if span > MAX_LIST_VALUES:
            raise _err(src, f"{key}.step", f"{step:g} from {start:g} to {stop:g} gives {span:.3g} values, more than "
                       f"{MAX_LIST_VALUES}; use a larger step")
        count = int(span)
    else:
        num = r["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise _err(src, f"{key}.num", f"must be an integer >= 1, got {num!r}")
        if num > MAX_LIST_VALUES:
            raise _err(src, f"{key}.num", f"{num:.3g} values, more than {MAX_LIST_VALUES}")
        count, step = num, (stop - start) / max(num - 1, 1)
    values = tuple(round(start + step * i, 12) for i in range(count))
    if len(set(values)) != len(values):
        raise _err(src, key, f"the step {step:g} is too small to tell the values apart at 12 digits")
    return values


def _once(src, key, values) -> tuple:
    """``values`` if each appears once (a repeated value would run, and report, every point twice)."""
    seen, twice = set(), []
    for v in values:
        if v in seen:
            twice.append(v)
        seen.add(v)
    if twice:
        shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in twice[:3])
        raise _err(src, key, f"lists {shown} more than once; give each value once")
    return tuple(values)


def _header(src, data, source) -> dict:
    """name, title and paper of a spec."""
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\"):
        raise _err(src, "name", f"must be a plain non-empty string, got {name!r}")
    title = data.get("title", name)
    if not isinstance(title, str):
        raise _err(src, "title", f"must be a string, got {title!r}")
    paper = data.get("paper", "")
    if not isinstance(paper, str):
        raise _err(src, "paper", f"must be a string, got {paper!r}")
    return {"name": name, "title": title, "paper": paper}


def _materials(src, key, vals) -> tuple[str, ...]:
    if not isinstance(vals, list) or not vals:
        raise _err(src, key, "must be a non-empty list of material names")
    for i, v in enumerate(vals):
        if v not in fct.MATERIAL_NAMES:
            raise _err(src, f"{key}[{i}]", f"unknown material {v!r}; known: {', '.join(fct.MATERIAL_NAMES)}")
    if len(set(vals)) != len(vals):
        raise _err(src, key, f"lists a material twice: {vals!r}")
    return tuple(vals)


def _operating(src, data, varied: set[str]) -> dict:
    """loads, direction, fixed factors, material, frequencies and run settings of a spec."""
    loads = _once(src, "loads_N", _numbers(src, "loads_N", data["loads_N"], nonneg=True))
    problems = fct.load_problems(loads)
    if problems:
        raise _err(src, "loads_N", "; ".join(problems))
    direction = data.get("direction", "push")
    if direction not in DIRECTIONS:
        raise _err(src, "direction", f"must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    fixed = {}
    if "fixed" in data:
        tab = _table(src, "fixed", data["fixed"], set(fct.CONTINUOUS_FACTORS))
        fixed = {k: _number(src, f"fixed.{k}", v, positive=True) for k, v in tab.items()}
        for factor in varied:
            if factor in fixed:
                raise _err(src, f"fixed.{factor}", "is the swept factor")
    material = data.get("material")
    if material is not None:
        if "tube_material" in varied:
            raise _err(src, "material", "is the swept factor")
        if material not in fct.MATERIAL_NAMES:
            raise _err(src, "material", f"unknown material {material!r}; known: {', '.join(fct.MATERIAL_NAMES)}")
    grid = refine = None
    if "frequencies" in data:
        fr = _table(src, "frequencies", data["frequencies"], _FREQ_KEYS)
        if "grid_Hz" in fr and any(k in fr for k in ("start", "stop", "step")):
            raise _err(src, "frequencies.grid_Hz", "give grid_Hz or start/stop/step, not both")
        if "grid_Hz" in fr:
            grid = _numbers(src, "frequencies.grid_Hz", fr["grid_Hz"], positive=True)
        elif any(k in fr for k in ("start", "stop", "step")):
            grid = _range(src, "frequencies", {k: fr[k] for k in ("start", "stop", "step") if k in fr})
            if grid[0] <= 0:
                raise _err(src, "frequencies.start", "must be > 0")
        if grid is not None:
            grid = _once(src, "frequencies.grid_Hz", grid)
        if grid is not None and len(grid) < 2:
            raise _err(src, "frequencies", "needs at least two frequencies")
        if "refine_points" in fr:
            refine = fr["refine_points"]
            if isinstance(refine, bool) or not isinstance(refine, int) or refine < 0:
                raise _err(src, "frequencies.refine_points", f"must be an integer >= 0, got {refine!r}")
    run = {}
    if "run" in data:
        tab = _table(src, "run", data["run"], _RUN_KEYS)
        for k, v in tab.items():
            if k == "n_measure":
                if isinstance(v, bool) or not isinstance(v, int) or v < 2 or v % 2:
                    raise _err(src, "run.n_measure", f"must be an even integer >= 2, got {v!r}")
                run[k] = v
            elif k == "confirm":
                if not isinstance(v, bool):
                    raise _err(src, "run.confirm", f"must be true or false, got {v!r}")
                run[k] = v
            elif k == "start":
                if v not in STARTS:
                    raise _err(src, "run.start", f"must be one of {', '.join(STARTS)}, got {v!r}")
                run[k] = v
            else:
                run[k] = _number(src, f"run.{k}", v, nonneg=True)
                if k in ("steady_tol", "peak_tol") and not run[k] > 0:
                    raise _err(src, f"run.{k}", f"must be > 0, got {v!r}")
    out = {"loads_N": loads, "direction": direction, "fixed": tuple(sorted(fixed.items())), "material": material,
           "grid_Hz": grid, "refine_points": refine, "run": tuple(sorted(run.items()))}
    if "envelope" in data:
        if data["envelope"] not in fct.ENVELOPES:
            raise _err(src, "envelope", f"must be one of {', '.join(fct.ENVELOPES)}, got {data['envelope']!r}")
        out["envelope"] = data["envelope"]
    if "unbuildable" in data:
        if data["unbuildable"] not in UNBUILDABLE:
            raise _err(src, "unbuildable", f"must be one of {', '.join(UNBUILDABLE)}, got {data['unbuildable']!r}")
        out["unbuildable"] = data["unbuildable"]
    return out


def _check_keys(src, data, known: set[str], required: tuple[str, ...]) -> None:
    unknown = sorted(set(data) - known)
    if unknown:
        raise _err(src, unknown[0], f"unknown key; known keys: {', '.join(sorted(known))}")
    for req in required:
        if req not in data:
            raise _err(src, req, "missing")


def parse_spec(data: dict, source: str = "<spec>") -> SweepSpec | GridSpec:
    """A :class:`SweepSpec` (or, with ``[factors]``, a :class:`GridSpec`) from the dict of a TOML file;
    :class:`SpecError` names any bad key."""
    src = source
    if not isinstance(data, dict):
        raise SpecError(f"{src}: a sweep spec is a TOML table")
    if "factors" in data:
        if "factor" in data:
            raise _err(src, "factors", "give factor (one factor) or factors (a grid), not both")
        return parse_grid_spec(data, source)
    _check_keys(src, data, _TOP_KEYS, ("factor", "loads_N"))
    head = _header(src, data, source)
    factor = data["factor"]
    if factor not in fct.FACTOR_NAMES:
        raise _err(src, "factor", f"unknown design factor {factor!r}; known factors: {', '.join(fct.FACTOR_NAMES)}")
    if ("values" in data) == ("range" in data):
        raise _err(src, "values", "give exactly one of values and range")
    if factor == "tube_material":
        if "range" in data:
            raise _err(src, "range", "tube_material takes a list of material names in values")
        values = _materials(src, "values", data["values"])
    elif "values" in data:
        values = _once(src, "values", _numbers(src, "values", data["values"]))
    else:
        values = _range(src, "range", data["range"])
    operating = {"envelope": "fixed", "unbuildable": "run", **_operating(src, data, {factor})}
    return SweepSpec(factor=factor, values=values, source=source, **head, **operating)


def parse_grid_spec(data: dict, source: str = "<spec>") -> GridSpec:
    """A :class:`GridSpec` from the dict of a multi-factor TOML spec; :class:`SpecError` names any bad key."""
    src = source
    _check_keys(src, data, _GRID_TOP_KEYS, ("factors", "loads_N"))
    head = _header(src, data, source)
    tab = data["factors"]
    if not isinstance(tab, dict) or not tab:
        raise _err(src, "factors", f"must be a non-empty table of factor = values, got {tab!r}")
    factors = {}
    for name in tab:  # in canonical order below; unknown names first
        if name not in fct.FACTOR_NAMES:
            raise _err(src, f"factors.{name}", f"unknown design factor; known factors: {', '.join(fct.FACTOR_NAMES)}")
    for name in [n for n in fct.FACTOR_NAMES if n in tab]:
        key, v = f"factors.{name}", tab[name]
        if name == "tube_material":
            factors[name] = _materials(src, key, v)
            continue
        if isinstance(v, dict):
            vals = _range(src, key, v)
        else:
            vals = _numbers(src, key, v, positive=True)
        for i, x in enumerate(vals):
            if x <= 0:
                raise _err(src, f"{key}[{i}]", f"must be a factor > 0, got {x:g}")
        if len(set(vals)) != len(vals):
            raise _err(src, key, f"lists a value twice: {list(vals)!r}")
        factors[name] = tuple(vals)
    kind, n, seed = "full", None, 0
    if "design" in data:
        d = _table(src, "design", data["design"], _DESIGN_KEYS)
        kind = d.get("kind", "full")
        if kind not in DESIGN_KINDS:
            raise _err(src, "design.kind", f"must be one of {', '.join(DESIGN_KINDS)}, got {kind!r}")
        if "seed" in d:
            seed = d["seed"]
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise _err(src, "design.seed", f"must be an integer >= 0, got {seed!r}")
        if kind == "full":
            if "n" in d:
                raise _err(src, "design.n", "a full grid takes every design; give n with kind subset, sobol or lhs")
        else:
            if "n" not in d:
                raise _err(src, "design.n", f"missing: kind {kind!r} needs the number of designs")
            n = d["n"]
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise _err(src, "design.n", f"must be an integer >= 1, got {n!r}")
            full = math.prod(len(v) for v in factors.values())
            if kind == "subset" and n > full:
                raise _err(src, "design.n", f"a subset of the {full} designs of the product cannot hold {n}")
            if kind == "sobol" and n & (n - 1):
                raise _err(src, "design.n", f"a Sobol' design needs a power of two (its balance), got {n}")
            if kind in ("sobol", "lhs") and not any(len(v) > 1 for v in factors.values()):
                raise _err(src, "factors", "a sampled design needs a factor with more than one value")
    return GridSpec(factors=tuple(factors.items()), kind=kind, n=n, seed=seed, source=source, **head,
                    **_operating(src, data, set(factors)))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check one TOML sweep definition."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise SpecError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}): "
                        "not a TOML sweep spec") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(data, str(path))


#: The paper's figures in order, each a spec ``<name>.toml`` of :func:`default_spec_dir`.
PAPER_FIGURES = ("fig11", "fig12a", "fig12b", "fig12c", "fig13a", "fig13b", "fig14a", "fig14b", "fig15")


def default_spec_dir() -> Path:
    """The specs shipped with the package (``jaxworm/studies/sweeps/specs/``): the paper's figures and ``grid9``."""
    return Path(__file__).resolve().parent / "specs"


def spec_names(folder: str | Path | None = None) -> list[str]:
    """Names of the specs in ``folder`` (default: the package's), sorted."""
    folder = default_spec_dir() if folder is None else Path(folder)
    return sorted(p.stem for p in folder.glob("*.toml"))


def find_spec(name_or_path: str | Path) -> Path:
    """The file of a spec given by path (``my.toml``) or by the name of a shipped one (``fig14b``).

    A path that exists wins; otherwise the name (with or without ``.toml``) is looked up among the
    package's specs. :class:`SpecError` lists the known names when neither is found.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    text = str(name_or_path)
    stem = text[:-5] if text.endswith(".toml") else text
    if "/" not in stem and "\\" not in stem:
        shipped = default_spec_dir() / f"{stem}.toml"
        if shipped.is_file():
            return shipped
    raise SpecError(f"no such sweep spec: {text} (not a file, nor one of the shipped specs: "
                    f"{', '.join(spec_names())})")


def study_plans(specs, plan_of=None) -> list[tuple]:
    """The specs grouped into one batched run per set of run settings they share (loads, direction,
    frequencies, run config, settling): ``(plan, members)`` pairs, each plan holding its members'
    cases in order. ``plan_of(spec)`` gives a spec's plan (default :meth:`SpecSettings.plan`); the
    paper's nine share every setting, so they make one run."""
    plan_of = (lambda spec: spec.plan()) if plan_of is None else plan_of
    groups: dict = {}
    for spec in specs:
        groups.setdefault(dataclasses.replace(plan_of(spec), cases=()), []).append(spec)
    return [(dataclasses.replace(settings, cases=tuple(c for spec in members for c in spec.cases())), members)
            for settings, members in groups.items()]


def paper_specs(folder: str | Path | None = None) -> list[SweepSpec]:
    """The nine paper-figure specs, in figure order."""
    folder = default_spec_dir() if folder is None else Path(folder)
    missing = [n for n in PAPER_FIGURES if not (folder / f"{n}.toml").exists()]
    if missing:
        raise SpecError(f"{folder}: missing sweep specs {', '.join(missing)}")
    return [load_spec(folder / f"{n}.toml") for n in PAPER_FIGURES]
