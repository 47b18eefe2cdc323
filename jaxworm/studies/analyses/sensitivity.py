"""Multi-factor sampling of the design space and global (Sobol) sensitivity indices.

Beyond the paper's one-factor-at-a-time study: all eight continuous factors vary together.

* :func:`sample_factors` draws ``n`` designs on a Latin hypercube (:func:`jaxworm.studies.sweeps.sampling.sample`:
  every factor stratified into ``n`` equal bins, McKay et al. 1979), on the ranges of :data:`DEFAULT_BOUNDS`.
* :func:`saltelli_design` builds the matrices A, B and the n x d "A with column i from B" designs of
  Saltelli's scheme, A and B the two halves of one 2d-dimensional scrambled Sobol' sample (Saltelli
  et al. 2010, section 3; n a power of two), or two independent Latin hypercubes
  (``kind="lhs"``); :func:`sobol_indices` estimates the
  first-order index S_i (Saltelli et al. 2010, Eq. (b) of their Table 2) and the total index S_Ti
  (Jansen 1999) of any output, with bootstrap confidence intervals.

S_i is the share of the output's variance explained by factor i alone; S_Ti adds every interaction
with the others. Their sum over i exceeds 1 exactly by the interactions.

The study of the power density at several loads is a :class:`SensitivityPlan` run by :func:`run` (one
sweep of the N (d + 2) designs, :mod:`jaxworm.studies.sweeps.sweep`) or, from an earlier run's samples table,
analysed again by :func:`analyse`; both return a :class:`SensitivityResult`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS
from jaxworm.engine.observables import USABLE_STATUSES
from jaxworm.engine.plans import RunConfig
from jaxworm.physics.factors import CONTINUOUS_FACTORS

from ..sweeps.defaults import MIN_SOBOL_SAMPLES
from ..sweeps.defaults import SENSITIVITY_GRID_HZ as GRID_HZ
from ..sweeps.defaults import SENSITIVITY_LOADS_N as DEFAULT_LOADS_N
from ..sweeps.defaults import SENSITIVITY_REFINE_POINTS as REFINE_POINTS
from ..sweeps.defaults import SENSITIVITY_SAMPLES as DEFAULT_SAMPLES
from ..sweeps.sampling import check_sobol_count, sample
from ..sweeps.sweep import DEFAULT_SETTLING, STATUS_NAMES, SWEEP_CONFIG, Case, Settling, SweepPlan, run_plan

#: Sampling range of every factor (multiplication factors on the prototype): wide, inside the model's own
#: limits (:func:`jaxworm.physics.factors.feasible`) for any combination, and
#: where the sweep's runs settle (a coupler wire below ~0.75 x or a stator above ~1.2 x has a
#: rotor-coupler lag of seconds, see :class:`jaxworm.studies.sweeps.sweep.Settling`; their biased speeds would
#: dominate the variance). Narrower than the optimiser's search ranges
#: (:data:`jaxworm.studies.design.optimize.DEFAULT_BOUNDS`) on purpose: the optimiser keeps slow designs out
#: with a settling constraint, a variance estimate cannot. About half the samples cannot be built
#: (:mod:`jaxworm.physics.limits`; 288 of N = 64's 640): they are not run and count as no power, so the
#: indices are those of the power density a buildable design gives.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "coupler_wire_diameter": (0.8, 1.8),
    "housing_thickness": (0.5, 2.0),
    "nut_support_thickness": (0.6, 2.0),
    "nut_diameter": (0.8, 1.3),
    "thread_lead": (0.6, 1.6),
    "stack_diameter": (0.9, 1.3),
    "stack_length": (0.6, 1.8),
    "stator_diameter": (0.8, 1.2),
}


def sample_factors(n: int, bounds: dict | None = None, seed: int = 0) -> dict[str, np.ndarray]:
    """``n`` multi-factor designs on a Latin hypercube: a dict of factor arrays of shape (n,)."""
    bounds = DEFAULT_BOUNDS if bounds is None else bounds
    x = sample("lhs", n, list(bounds.values()), seed)
    return {name: x[:, j] for j, name in enumerate(bounds)}


def saltelli_design(n: int, bounds: dict | None = None, seed: int = 0,
                    kind: str = "sobol") -> tuple[np.ndarray, list[str]]:
    """The n (d + 2) factor rows of Saltelli's scheme, stacked [A; B; AB_1; ...; AB_d], and the names.

    ``kind="sobol"`` (default): A and B are the first and last d columns of one scrambled Sobol'
    sample of 2d dimensions (``n`` a power of two; ValueError naming the nearest otherwise), whose
    points fill the space more evenly than independent draws; ``kind="lhs"``: two independent Latin
    hypercubes from one generator.
    """
    bounds = DEFAULT_BOUNDS if bounds is None else bounds
    unknown = set(bounds) - set(CONTINUOUS_FACTORS)
    if unknown:
        raise ValueError(f"unknown factors in bounds: {', '.join(sorted(unknown))}")
    for name, (lo, hi) in bounds.items():
        if not (0.0 < lo < hi):
            raise ValueError(f"bounds of {name} must satisfy 0 < low < high, got ({lo}, {hi})")
    d = len(bounds)
    if kind == "sobol":
        ab = sample("sobol", n, list(bounds.values()) * 2, seed)
        a, b = ab[:, :d], ab[:, d:]
    elif kind == "lhs":
        rng = np.random.default_rng(seed)
        a = sample("lhs", n, list(bounds.values()), rng)  # two independent draws from one generator
        b = sample("lhs", n, list(bounds.values()), rng)
    else:
        raise ValueError(f"unknown kind of Saltelli design {kind!r}; use 'sobol' or 'lhs'")
    blocks = [a, b]
    for i in range(d):
        ab = a.copy()
        ab[:, i] = b[:, i]
        blocks.append(ab)
    return np.concatenate(blocks, axis=0), list(bounds)


def _indices(fa, fb, fab):
    both = np.concatenate([fa, fb])
    var = np.var(both, ddof=1)
    if not var > 0.0:  # a constant output: no share of its variance to assign, every index undefined
        nan = np.full(fab.shape[1], np.nan)
        return nan, nan
    # centred outputs: the same estimator in expectation, with far less variance when the output's
    # mean is large against its spread (Saltelli et al. 2010, section 3)
    c = np.mean(both)
    s1 = np.mean((fb - c)[:, None] * (fab - fa[:, None]), axis=0) / var
    st = 0.5 * np.mean((fa[:, None] - fab) ** 2, axis=0) / var
    return s1, st


def sobol_indices(y: np.ndarray, n: int, d: int, *, n_boot: int = 200, seed: int = 0) -> dict:
    """First-order and total Sobol indices of the outputs ``y`` of :func:`saltelli_design` rows.

    Returns arrays of shape (d,): ``S1``, ``ST`` and the half-widths ``S1_ci``, ``ST_ci`` of their
    95% bootstrap intervals (resampling the n base rows).
    """
    y = np.asarray(y, float)
    if y.shape != (n * (d + 2),):
        raise ValueError(f"expected {n * (d + 2)} outputs for n={n}, d={d}, got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("every output must be finite to estimate Sobol indices")
    fa, fb = y[:n], y[n:2 * n]
    fab = y[2 * n:].reshape(d, n).T
    s1, st = _indices(fa, fb, fab)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot):
        k = rng.integers(0, n, n)
        boots.append(np.stack(_indices(fa[k], fb[k], fab[k])))
    boots = np.asarray(boots)
    if np.all(np.isnan(boots)):
        half = np.full((2, d), np.nan)
    else:  # a resample of base rows whose outputs are all equal has no indices: the interval leaves it out
        lo, hi = np.nanpercentile(boots, [2.5, 97.5], axis=0)
        half = 0.5 * (hi - lo)
    return {"S1": s1, "ST": st, "S1_ci": half[0], "ST_ci": half[1]}


# --- the study: Sobol' indices of the power density at each load -------------------------------------



@dataclasses.dataclass(frozen=True)
class SensitivityPlan:
    """What the study samples and runs: Saltelli's N (d + 2) designs of :data:`DEFAULT_BOUNDS` (seeded by
    ``seed``, which also seeds the bootstrap), each at every load's peak over frequency."""

    samples: int = DEFAULT_SAMPLES  # base samples N
    loads_N: tuple[float, ...] = DEFAULT_LOADS_N
    grid_Hz: tuple[float, ...] = GRID_HZ
    refine_points: int = REFINE_POINTS
    config: RunConfig = SWEEP_CONFIG
    settling: Settling | None = DEFAULT_SETTLING
    seed: int = 0
    direction: str = "push"
    envelope: str = "grow"  # jaxworm.physics.factors.ENVELOPES; designs that cannot be built are not run

    def __post_init__(self):
        if self.samples < MIN_SOBOL_SAMPLES:
            raise ValueError(f"Sobol indices need at least {MIN_SOBOL_SAMPLES} base samples, got {self.samples}")
        check_sobol_count(self.samples, "the base samples, scrambled Sobol' points,")
        object.__setattr__(self, "loads_N", tuple(map(float, self.loads_N)))
        object.__setattr__(self, "grid_Hz", tuple(map(float, self.grid_Hz)))

    def design(self) -> tuple[np.ndarray, list[str]]:
        """The designs' factor rows (:func:`saltelli_design`) and the factors' names."""
        return saltelli_design(self.samples, seed=self.seed)

    def sweep_plan(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> SweepPlan:
        """The one sweep of every design at every load."""
        rows, names = self.design()
        cases = [Case.of(dict(zip(names, r, strict=True)), label="sample", value=float(i)) for i, r in enumerate(rows)]
        return SweepPlan(tuple(cases), self.loads_N, self.direction, grid_Hz=self.grid_Hz,
                         refine_points=self.refine_points, config=self.config, chunk_points=chunk_points,
                         settling=self.settling, envelope=self.envelope)

    def power_density_columns(self) -> list[str]:
        return [f"power_density_W_per_kg_{load:g}N" for load in self.loads_N]


@dataclasses.dataclass(frozen=True, eq=False)
class SensitivityResult:
    """The study's tables: ``samples`` (one row per design: its factors, and per load its power
    density, best frequency and status; its mass and limits: ``buildable``, ``binding_limit``,
    ``min_margin``; a design that cannot be built is not run, its power counted as none) and
    ``indices`` (per load and factor: S1, ST and the
    half-widths of their 95 % bootstrap intervals)."""

    plan: SensitivityPlan
    samples: object  # pandas.DataFrame
    indices: object  # pandas.DataFrame
    unusable: int  # (design, load) points without a usable run, counted as no power
    info: dict | None = None  # what the sweep did (jaxworm.studies.sweeps.sweep.run_plan), None when re-analysed

    @property
    def n_designs(self) -> int:
        return len(self.samples)

    def power_density(self) -> np.ndarray:
        """(designs, loads) power densities as analysed: a point without a usable run as 0 W/kg."""
        return _analysed_power(self.plan, self.samples)[0]

    def constant_loads(self) -> list[float]:
        """Loads at which every design gave the same power density (all 0 where nothing moves): no index
        is defined there."""
        power = self.power_density()
        return [float(load) for j, load in enumerate(self.plan.loads_N) if np.ptp(power[:, j]) == 0.0]

    def top(self, load_N: float, k: int = 3):
        """The ``k`` factors of the largest total index at ``load_N``, largest first."""
        sub = self.indices[self.indices["load_N"] == float(load_N)]
        return sub.sort_values("ST", ascending=False).head(k)


def read_samples(plan: SensitivityPlan, path, *, source: str | Path | None = None):
    """An earlier run's samples table (``samples.csv``, or its frame as read and checked by
    :func:`jaxworm.io.inputs.read_table`; ``source`` names it), checked to hold ``plan``'s designs and loads."""
    import pandas as pd

    rows, names = plan.design()
    if isinstance(path, pd.DataFrame):
        samples, path = path, source or "the samples table"
    else:
        try:
            samples = pd.read_csv(path)
        except (ValueError, pd.errors.ParserError) as exc:
            raise ValueError(f"{path} is not a samples table: {str(exc).splitlines()[0]}") from None
    missing = [c for c in list(names) + plan.power_density_columns() if c not in samples.columns]
    if missing:
        raise ValueError(f"{path} lacks the columns {', '.join(missing)}")
    if samples.shape[0] != rows.shape[0] or not np.allclose(samples[names].to_numpy(float), rows, rtol=1e-5):
        raise ValueError(f"{path} holds other designs than N = {plan.samples} base samples and seed {plan.seed} "
                         "give")
    return samples


def _analysed_power(plan: SensitivityPlan, samples) -> tuple[np.ndarray, np.ndarray]:
    """(designs, loads) power densities of ``samples`` with every point without a usable run as 0 W/kg,
    and where those points are: no finite power density, or (where the table has the load's
    ``status_<L>N`` column) a status other than
    :data:`jaxworm.engine.observables.USABLE_STATUSES` (a ``start_dependent`` or
    ``clearance`` point may carry the speed of its cold check)."""
    power = np.stack([samples[c].to_numpy(float) for c in plan.power_density_columns()], axis=1)
    bad = ~np.isfinite(power)
    for j, load in enumerate(plan.loads_N):
        col = f"status_{load:g}N"
        if col in samples.columns:
            bad[:, j] |= ~samples[col].isin(USABLE_STATUSES).to_numpy()
    return np.where(bad, 0.0, power), bad


def analyse(plan: SensitivityPlan, samples, *, n_boot: int = 200) -> SensitivityResult:
    """Sobol' indices of the power density at each load of ``samples`` (:func:`run`'s or
    :func:`read_samples`'s table); a point without a usable frequency (its status is in the table)
    counts as no power."""
    import pandas as pd

    _, names = plan.design()
    power, bad = _analysed_power(plan, samples)
    table = []
    for j, load in enumerate(plan.loads_N):
        idx = sobol_indices(power[:, j], plan.samples, len(names), n_boot=n_boot, seed=plan.seed)
        for i, name in enumerate(names):
            table.append({"load_N": float(load), "factor": name, "S1": idx["S1"][i], "S1_ci": idx["S1_ci"][i],
                          "ST": idx["ST"][i], "ST_ci": idx["ST_ci"][i]})
    return SensitivityResult(plan, samples, pd.DataFrame(table), int(bad.sum()))


def run(plan: SensitivityPlan, *, workers: int = 1, chunk_points: int = DEFAULT_CHUNK_POINTS,
        store: str | Path | None = None,
        keep_store: bool = False, executor=None, progress: Callable[[int, int], None] | None = None
        ) -> SensitivityResult:
    """Run ``plan``'s sweep (:func:`jaxworm.studies.sweeps.sweep.run_plan`, which says what ``store`` and the
    rest mean) and :func:`analyse` its samples."""
    import pandas as pd

    rows, names = plan.design()
    res = run_plan(plan.sweep_plan(chunk_points), workers=workers, store=store, keep_store=keep_store,
                   executor=executor, progress=progress)
    n, nl = rows.shape[0], len(plan.loads_N)
    samples = pd.DataFrame(rows, columns=names)
    for j, load in enumerate(plan.loads_N):
        samples[f"power_density_W_per_kg_{load:g}N"] = res.power_density_W_per_kg.reshape(n, nl)[:, j]
        samples[f"best_frequency_Hz_{load:g}N"] = res.best_frequency_Hz.reshape(n, nl)[:, j]
        samples[f"status_{load:g}N"] = [STATUS_NAMES[s] for s in res.status.reshape(n, nl)[:, j]]
    samples["mass_kg"] = res.mass_kg.reshape(n, nl)[:, 0]
    for col in ("buildable", "binding_limit", "min_margin"):  # the design's limits (jaxworm.physics.limits)
        samples[col] = getattr(res, col).reshape(n, nl)[:, 0]
    return dataclasses.replace(analyse(plan, samples), info=res.info)
