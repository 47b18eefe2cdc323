"""Sweep definitions: a TOML file names the factor, its values, the loads and the direction.

Example (``jaxworm/specs/fig14b.toml``, found by the name ``fig14b``)::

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

    [run]                                               # optional
    settle_s = 0.4          # least settling time (s)
    n_measure = 4
    settle_taus = 5         # settle this many rotor-coupler time constants (0: settle_s for all)
    max_settle_s = 1.2

For ``factor = "tube_material"`` the values are material names. Every key is checked: a malformed
spec raises :class:`SpecError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from . import factors as fct
from .model import DIRECTIONS
from .simulate import RunConfig

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    tomllib = None


class SpecError(ValueError):
    """A sweep definition that cannot be used; the message names the file and the key."""


_TOP_KEYS = {"name", "title", "factor", "values", "range", "loads_N", "direction", "fixed", "material",
             "frequencies", "run", "paper"}
_FREQ_KEYS = {"grid_Hz", "start", "stop", "step", "refine_points"}
_RUN_KEYS = {"settle_s", "n_measure", "steady_tol", "settle_taus", "max_settle_s"}
_RANGE_KEYS = {"start", "stop", "step", "num"}


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep definition."""

    name: str
    title: str
    factor: str
    values: tuple  # floats, or material names for tube_material
    loads_N: tuple[float, ...]
    direction: str = "push"
    fixed: tuple[tuple[str, float], ...] = ()
    material: str | None = None
    grid_Hz: tuple[float, ...] | None = None
    refine_points: int | None = None
    run: tuple[tuple[str, float], ...] = ()
    paper: str = ""  # the paper's finding for this figure, for reports
    source: str = ""

    def cases(self):
        """The sweep's :class:`~jaxworm.sweep.Case` list, in value order."""
        from .sweep import one_factor_cases

        return one_factor_cases(self.factor, self.values, dict(self.fixed), self.material)

    def run_config(self, default: RunConfig) -> RunConfig:
        """``default`` with this spec's ``[run]`` settings."""
        run = {k: v for k, v in self.run if k in ("settle_s", "n_measure", "steady_tol")}
        return dataclasses.replace(default, **run) if run else default

    def settling(self):
        """The settling rule (:class:`jaxworm.sweep.Settling`); ``settle_taus = 0`` turns it off."""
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
    if "step" in r:
        step = _number(src, f"{key}.step", r["step"], positive=True)
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
    else:
        num = r["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise _err(src, f"{key}.num", f"must be an integer >= 1, got {num!r}")
        count, step = num, (stop - start) / max(num - 1, 1)
    return tuple(round(start + step * i, 12) for i in range(count))


def parse_spec(data: dict, source: str = "<spec>") -> SweepSpec:
    """A :class:`SweepSpec` from the dict of a TOML file; :class:`SpecError` names any bad key."""
    src = source
    if not isinstance(data, dict):
        raise SpecError(f"{src}: a sweep spec is a TOML table")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise _err(src, unknown[0], f"unknown key; known keys: {', '.join(sorted(_TOP_KEYS))}")
    for req in ("factor", "loads_N"):
        if req not in data:
            raise _err(src, req, "missing")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\"):
        raise _err(src, "name", f"must be a plain non-empty string, got {name!r}")
    title = data.get("title", name)
    if not isinstance(title, str):
        raise _err(src, "title", f"must be a string, got {title!r}")
    paper = data.get("paper", "")
    if not isinstance(paper, str):
        raise _err(src, "paper", f"must be a string, got {paper!r}")
    factor = data["factor"]
    if factor not in fct.FACTOR_NAMES:
        raise _err(src, "factor", f"unknown design factor {factor!r}; known factors: {', '.join(fct.FACTOR_NAMES)}")
    if ("values" in data) == ("range" in data):
        raise _err(src, "values", "give exactly one of values and range")
    if factor == "tube_material":
        if "range" in data:
            raise _err(src, "range", "tube_material takes a list of material names in values")
        vals = data["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(src, "values", "must be a non-empty list of material names")
        for i, v in enumerate(vals):
            if v not in fct.MATERIAL_NAMES:
                raise _err(src, f"values[{i}]", f"unknown material {v!r}; known: {', '.join(fct.MATERIAL_NAMES)}")
        values = tuple(vals)
    elif "values" in data:
        values = _numbers(src, "values", data["values"])
    else:
        values = _range(src, "range", data["range"])
    loads = _numbers(src, "loads_N", data["loads_N"], nonneg=True)
    direction = data.get("direction", "push")
    if direction not in DIRECTIONS:
        raise _err(src, "direction", f"must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    fixed = {}
    if "fixed" in data:
        tab = _table(src, "fixed", data["fixed"], set(fct.CONTINUOUS_FACTORS))
        fixed = {k: _number(src, f"fixed.{k}", v, positive=True) for k, v in tab.items()}
        if factor in fixed:
            raise _err(src, f"fixed.{factor}", "is the swept factor")
    material = data.get("material")
    if material is not None:
        if factor == "tube_material":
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
            else:
                run[k] = _number(src, f"run.{k}", v, nonneg=True)
    return SweepSpec(name=name, title=title, factor=factor, values=values, loads_N=loads, direction=direction,
                     fixed=tuple(sorted(fixed.items())), material=material, grid_Hz=grid, refine_points=refine,
                     run=tuple(sorted(run.items())), paper=paper, source=source)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check one TOML sweep definition."""
    path = Path(path)
    if tomllib is None:  # pragma: no cover
        raise SpecError("reading TOML sweep specs needs Python >= 3.11 (tomllib)")
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(data, str(path))


#: The paper's figures in order, each a spec ``<name>.toml`` of :func:`default_spec_dir`.
PAPER_FIGURES = ("fig11", "fig12a", "fig12b", "fig12c", "fig13a", "fig13b", "fig14a", "fig14b", "fig15")


def default_spec_dir() -> Path:
    """The specs shipped with the package (``jaxworm/specs/``): the paper's figures and ``grid9``."""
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


def paper_specs(folder: str | Path | None = None) -> list[SweepSpec]:
    """The nine paper-figure specs, in figure order."""
    folder = default_spec_dir() if folder is None else Path(folder)
    missing = [n for n in PAPER_FIGURES if not (folder / f"{n}.toml").exists()]
    if missing:
        raise SpecError(f"{folder}: missing sweep specs {', '.join(missing)}")
    return [load_spec(folder / f"{n}.toml") for n in PAPER_FIGURES]
