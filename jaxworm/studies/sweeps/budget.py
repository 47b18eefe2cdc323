"""What a request will cost, before it starts.

Every run of the fixed-step engine costs about

    steps = (settling + measuring periods) x steps per period,
    steps per period = ceil(1 / (f dt)),   dt = the design's step (:mod:`jaxworm.engine.timestep`),

with the settling counted in periods of the drive frequency f (``settle_s * f``) and the measuring
window ``n_measure + 1`` periods (a time series: its ``cycles``). :func:`run_steps` is that estimate,
the one place it is written: the commands' estimators below only count runs and say at which
frequency, step and settling each runs (a sweep runs each point at its own design's step and
settling time). When the engine's run lengths change, :func:`run_steps` is what changes.

A :class:`Budget` is refused (:meth:`Budget.check`, one line saying what, how much and which option
raises the limit) when the steps in all exceed ``--max-steps`` (default :data:`DEFAULT_MAX_STEPS`,
about a quarter of an hour on two cores), when one run is longer than ``--max-run-steps`` (a single run is
serial: :data:`DEFAULT_MAX_RUN_STEPS` steps take several minutes) or when its memory exceeds
``--max-memory`` (default half of this machine's memory). Where the model holds (the frequency range,
the step) is the engine's rule, :mod:`jaxworm.engine.timestep`.
"""

from __future__ import annotations

import dataclasses
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxworm.engine import batch as engine
from jaxworm.engine import plans, timestep
from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS
from jaxworm.engine.plans import run_periods
from jaxworm.engine.timestep import MIN_STEPS_PER_PERIOD, steps_per_period
from jaxworm.physics import factors as fct
from jaxworm.physics.model import direction_weight

from . import sweep as sw
from .defaults import (  # the limits and rates the command line's help quotes
    CLIMB_STEP_SHARE,
    DEFAULT_MAX_RUN_STEPS,
    DEFAULT_MAX_STEPS,
    TWO_CORE_STEPS_PER_S,
)

#: Accelerated periods a steady start typically takes, for the estimate of a sweep's steps (the runs of
#: the nine-figure study: median 13, mean 15, 90th percentile 23; the longest a run may take is its
#: ``accel_periods``).
TYPICAL_ACCEL_PERIODS = 15
#: Bytes held per run in a kernel call (the derived model, the state, the period record and XLA's
#: temporaries, measured to within a factor two), and per recorded row of a time series.
LANE_BYTES = 16_384
ROW_BYTES = 8 * (29 + 2 * 11)
#: Bytes per step of a kernel whose run length is a Python int (``lax.scan`` over the step index).
SCAN_BYTES_PER_STEP = 4


class BudgetExceeded(ValueError):
    """A request above a limit; the message names the limit's option."""


def machine_memory_bytes() -> float:
    """Physical memory of this machine (bytes); 8 GiB if it cannot be read."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 8.0 * 2**30


def default_max_memory_bytes() -> float:
    return 0.5 * machine_memory_bytes()


# --- the estimate ----------------------------------------------------------------------------------

def run_steps(frequency_Hz, dt_s, *, settle_s=0.0, periods) -> np.ndarray:
    """Integration steps of one run (element-wise): (settle_s f + periods) ceil(1 / (f dt)).

    ``settle_s`` (s) is the settling time, counted in periods of ``frequency_Hz``; ``periods`` the
    periods after it (``n_measure + 1`` for a speed, ``cycles`` for a time series).
    """
    f = np.asarray(frequency_Hz, float)
    # the engine settles for whole periods of the run's own frequency
    settle_periods = np.ceil(np.asarray(settle_s, float) * f - 1e-9)
    return (settle_periods + np.asarray(periods, float)) * steps_per_period(f, dt_s)


@dataclasses.dataclass(frozen=True)
class Budget:
    """The cost of one request: runs, simulated steps (all lanes of every kernel call) and memory."""

    what: str  # the command, for messages
    runs: int
    steps: float  # simulated steps in all (for a sweep: with every coarse frequency run, a bound)
    longest_run_steps: float
    memory_bytes: float
    detail: str = ""  # what sets the longest run, for messages
    at_least: bool = False  # a lower bound from the request's counts alone (:func:`size_budget`)
    expected_steps: float | None = None  # what the runs are expected to take, when less than ``steps``

    @property
    def expected_minutes(self) -> float:
        """About how long the runs take on two cores (:data:`TWO_CORE_STEPS_PER_S`)."""
        steps = self.steps if self.expected_steps is None else self.expected_steps
        return steps / TWO_CORE_STEPS_PER_S / 60

    def check(self, *, max_steps: float | None = None, max_run_steps: float | None = None,
              max_memory_bytes: float | None = None) -> Budget:
        """Raise :class:`BudgetExceeded` (one line) if a limit is exceeded; ``self`` otherwise."""
        max_steps = DEFAULT_MAX_STEPS if max_steps is None else max_steps
        max_run_steps = DEFAULT_MAX_RUN_STEPS if max_run_steps is None else max_run_steps
        max_mem = default_max_memory_bytes() if max_memory_bytes is None else max_memory_bytes
        detail = f" ({self.detail})" if self.detail else ""
        gib = self.memory_bytes / 2**30
        least = "at least " if self.at_least else ""
        limits = (  # (amount, its limit, what the message says), in the order they are checked
            (self.longest_run_steps, max_run_steps, lambda: (
                f"one run would take {least}{self.longest_run_steps:.3g} integration steps{detail}, more than "
                f"the limit of {max_run_steps:.3g}; shorten it (higher frequency, shorter settling, fewer cycles) "
                f"or raise the limit with --max-run-steps {_above(self.longest_run_steps)}")),
            (self.steps, max_steps, lambda: (
                f"{_count(self.runs)} run{'s' if self.runs != 1 else ''} would take {least}{self.steps:.3g} "
                f"integration steps in all, more than the limit of {max_steps:.3g} "
                f"(~{minutes_text(self.expected_minutes)} at "
                f"~{TWO_CORE_STEPS_PER_S:.2g} steps/s on two cores); ask for fewer or shorter runs or raise the "
                f"limit with --max-steps {_above(self.steps)}")),
            (self.memory_bytes, max_mem, lambda: (
                f"the run would need {least or 'about '}{gib:.3g} GiB of memory, more than the limit of "
                f"{max_mem / 2**30:.3g} "
                f"GiB; ask for less or raise the limit with --max-memory {_above(gib)}")),
        )
        for amount, limit, message in limits:
            if not math.isfinite(amount) or amount > limit:
                raise BudgetExceeded(message())
        return self


def minutes_text(minutes: float) -> str:
    """``34 min``, ``2.5 h`` or ``20 s``: a duration as a message quotes it."""
    if not math.isfinite(minutes):
        return "unbounded time"
    if minutes < 1:
        return f"{minutes * 60:.2g} s"
    if minutes < 120:
        return f"{minutes:.2g} min"
    return f"{minutes / 60:.2g} h"


def _count(n) -> str:
    """A count for a message: as it is up to a million, else in three significant digits."""
    return f"{n}" if n < 1e6 else f"{float(n):.3g}"


def _above(x: float) -> str:
    if not math.isfinite(x):
        return "N (the request is unbounded)"
    return f"{float(f'{x * 1.05:.2g}'):.3g}"


def kernel_calls(n_runs: int, chunk: int) -> tuple[int, int]:
    """(calls, lanes per call) of ``n_runs`` runs in calls of at most ``chunk`` lanes (the last padded)."""
    n_runs = int(n_runs)
    if n_runs <= 0:
        return 0, 0
    lanes = max(1, min(int(chunk), 1 << max(n_runs - 1, 0).bit_length()))
    return int(math.ceil(n_runs / lanes)), lanes


def batch_budget(what: str, n_runs: int, frequency_Hz: float, dt_s: float, *, settle_s: float, periods: float,
                 chunk: int = 256, rows: int = 0, scan: bool = True, detail: str | None = None) -> Budget:
    """Runs that each last as long as one run at ``frequency_Hz`` (a batch of :func:`jaxworm.engine.batch.run_points`,
    whose lanes all step to the run of its lowest frequency), in kernel calls of ``chunk`` lanes."""
    one = float(run_steps(frequency_Hz, dt_s, settle_s=settle_s, periods=periods))
    calls, lanes = kernel_calls(n_runs, chunk)
    memory = lanes * LANE_BYTES + rows * ROW_BYTES + (SCAN_BYTES_PER_STEP * one if scan else 0.0)
    if detail is None:
        detail = (f"{settle_s:g} s settling and {periods:g} periods at {frequency_Hz:g} Hz, "
                  f"{float(steps_per_period(frequency_Hz, dt_s)):.3g} steps per period of dt {dt_s:.3g} s")
    return Budget(what, int(n_runs), float(calls * lanes * one), one, float(memory), detail)


def combine(what: str, *parts: Budget) -> Budget:
    """Budgets of requests run one after another: steps add up, memory is the largest part's."""
    parts = [p for p in parts if p is not None and p.runs]
    if not parts:
        return Budget(what, 0, 0.0, 0.0, 0.0)
    longest = max(parts, key=lambda p: p.longest_run_steps)
    expected = float(sum(p.steps if p.expected_steps is None else p.expected_steps for p in parts))
    return Budget(what, sum(p.runs for p in parts), float(sum(p.steps for p in parts)), longest.longest_run_steps,
                  max(p.memory_bytes for p in parts), longest.detail, expected_steps=expected,
                  at_least=any(p.at_least for p in parts))


def scaled(budget: Budget, factor: float, what: str | None = None) -> Budget:
    """``budget`` repeated ``factor`` times (runs and steps scale, memory not)."""
    expected = None if budget.expected_steps is None else float(budget.expected_steps * factor)
    return dataclasses.replace(budget, what=what or budget.what, runs=int(round(budget.runs * factor)),
                               steps=float(budget.steps * factor), expected_steps=expected)


#: Bytes a design holds at the least while a study of it is planned and run (its case, factor row and
#: results), and bytes per (design, load) point (its results and chunk rows): what :func:`size_budget`
#: counts, well below what a sweep measured (about 2 kB a design).
DESIGN_BYTES = 1024
POINT_BYTES = 256
#: Bytes a planned run holds at the least (its frequency, step and results in the plan's arrays).
RUN_BYTES = 64


def size_budget(what: str, *, designs: float, loads: float = 1, runs_per_point: float, periods: float,
                detail: str = "") -> Budget:
    """The least a request of ``designs`` x ``loads`` points of ``runs_per_point`` runs each can cost,
    by arithmetic on the counts a user gave (nothing of that size is built): every run at least
    ``periods`` drive periods of :data:`MIN_STEPS_PER_PERIOD` steps, :data:`DESIGN_BYTES` per design,
    :data:`POINT_BYTES` per point and :data:`RUN_BYTES` per run. Checked before the designs are drawn
    or listed, so that a request of 1e12 samples, a spec of 7e8 designs or 1e8 refinement frequencies
    is refused at once, whichever limit is raised; the full estimate (:func:`sweep_estimate`) follows
    once the designs exist."""
    designs, loads, runs_per_point = float(designs), float(loads), float(runs_per_point)
    points = designs * loads
    one = float(periods) * MIN_STEPS_PER_PERIOD
    runs = points * runs_per_point
    memory = designs * DESIGN_BYTES + points * POINT_BYTES + runs * RUN_BYTES
    shown = detail or (f"{designs:.3g} designs x {loads:g} loads x {runs_per_point:g} runs of at least "
                       f"{periods:g} periods of {MIN_STEPS_PER_PERIOD} steps")
    return Budget(what, int(runs) if runs < 2**62 else 2**62, runs * one, one, memory, shown, at_least=True)


def value_problems(quantity: str, values) -> tuple[np.ndarray, str]:
    """The one range check of design-factor values and loads that every input passes: the tables and
    result files a command reads (:mod:`jaxworm.io.inputs`) and the ``--loads`` of the command line.

    ``quantity`` is a continuous factor's name (its value a multiplier on the prototype) or
    ``"load_N"``; returns a boolean array of the ``values`` outside the range and the rule they break
    (words that follow the value in a message). A factor must be finite and > 0 (0 divides by zero in
    the factor laws; a table may hold designs outside :data:`~jaxworm.physics.factors.FACTOR_RANGES`,
    which a sweep writes as ``infeasible``); a load finite and inside the model's load range
    :data:`~jaxworm.physics.factors.LOAD_RANGE_N`, the range ``--loads`` is held to. (Physical limits of
    whole designs are :func:`jaxworm.physics.factors.check_factors`' and a batched sweep's
    ``infeasible`` status.)
    """
    from jaxworm.physics import factors as fct

    v = np.asarray(values, dtype=float)
    if quantity == "load_N":
        lo, hi = fct.LOAD_RANGE_N
        return ~(np.isfinite(v) & (v >= lo) & (v <= hi)), f"must be finite and inside {lo:g}..{hi:g} N"
    if quantity in fct.CONTINUOUS_FACTORS:
        return ~(np.isfinite(v) & (v > 0.0)), "must be > 0 and finite (a factor on the prototype)"
    raise ValueError(f"no range is declared for {quantity!r}")


def input_domain():
    """What :mod:`jaxworm.io.inputs` knows of the model: the factors, materials, statuses and
    :func:`value_problems`."""
    from jaxworm.engine.observables import STATUS_NAMES
    from jaxworm.io.inputs import Domain
    from jaxworm.physics import factors as fct

    # uncertainty's runs.csv writes -1 for a design that was not simulated
    return Domain(tuple(fct.FACTOR_NAMES), tuple(fct.CONTINUOUS_FACTORS), tuple(fct.MATERIAL_NAMES),
                  tuple(STATUS_NAMES), value_problems, extra_codes=((-1, "infeasible"),))


# --- the commands' requests ------------------------------------------------------------------------

def simulate_budget(design, direction: str, frequency_Hz: float, cycles: int, samples_per_cycle: int,
                    dt_s: float | None = None) -> Budget:
    """``jaxworm simulate``: one run of ``cycles`` periods from rest, recorded ``samples_per_cycle``
    times a period (a whole number of steps between samples)."""
    dt, _ = timestep.model_time_step(design, direction, dt_s)
    n = float(steps_per_period(frequency_Hz, dt))
    every = math.ceil(n / samples_per_cycle)
    dt_used = 1.0 / (frequency_Hz * every * samples_per_cycle)
    steps = float(run_steps(frequency_Hz, dt_used, periods=cycles))
    rows = int(cycles) * int(samples_per_cycle)
    return Budget("simulate", 1, steps, steps, float(LANE_BYTES + rows * ROW_BYTES * 3),
                  f"{cycles} periods at {frequency_Hz:g} Hz, {steps / max(cycles, 1):.3g} steps per period of "
                  f"dt {dt_used:.3g} s")


#: Bytes a row of ``jaxworm simulate``'s CSV takes (11 columns of full-precision floats; measured: 204-207).
SIMULATE_ROW_TEXT_BYTES = 210


def simulate_table_bytes(cycles: int, samples_per_cycle: int) -> float:
    """About how large ``jaxworm simulate``'s CSV of ``cycles`` x ``samples_per_cycle`` rows is (bytes)."""
    return float(cycles) * float(samples_per_cycle) * SIMULATE_ROW_TEXT_BYTES


def evaluate_budget(what: str, n_runs: int, lowest_frequency_Hz: float, dt_s: float, config,
                    chunk: int = 256) -> Budget:
    """Runs of :func:`jaxworm.engine.batch.run_points` (one run length for the batch: settling plus
    ``n_measure + 1`` periods of its lowest frequency)."""
    return batch_budget(what, n_runs, lowest_frequency_Hz, dt_s, settle_s=config.settle_s,
                        periods=config.n_measure, chunk=chunk)


@dataclasses.dataclass(frozen=True)
class SweepEstimate:
    """What a sweep will cost (:func:`sweep_estimate`): its :class:`Budget` and the counts its report shows."""

    budget: Budget
    designs: int  # cases asked for
    loads: int
    feasible_share: float  # of the sampled designs
    sampled_designs: int
    chunk_points: int = DEFAULT_CHUNK_POINTS

    @property
    def points(self) -> int:
        return self.designs * self.loads

    @property
    def table_bytes(self) -> int:
        """The result table: one row of ~16 columns per point."""
        return int(self.points * 16 * 8)

    @property
    def store_bytes(self) -> int:
        """The chunk store kept while the sweep runs."""
        return int(self.points * 6 * 8 + math.ceil(self.points / max(self.chunk_points, 1)) * 1024)

    def as_dict(self) -> dict:
        """The numbers as plain data (for a table's provenance)."""
        return {"designs": self.designs, "loads": self.loads, "points": self.points, "runs": self.budget.runs,
                "estimated_steps": self.budget.steps, "feasible_share": self.feasible_share,
                "table_bytes": self.table_bytes, "store_bytes": self.store_bytes,
                "sampled_designs": self.sampled_designs}

    def describe(self) -> str:
        """One line: designs, points, runs, steps and bytes."""
        mb = 1.0 / 2**20
        return (f"{self.designs} designs x {self.loads} loads = {self.points} points, {self.budget.runs} runs, "
                f"at most ~{self.budget.steps:.3g} integration steps (from {self.sampled_designs} designs; "
                f"~{minutes_text(self.budget.expected_minutes)} on two cores); "
                f"result table ~{self.table_bytes * mb:.1f} MiB, chunk store ~{self.store_bytes * mb:.1f} MiB")


def sweep_estimate(what: str, cases, loads_N, direction: str, grid_Hz, refine_points: int, config, settling, *,
                   base=None, sample: int = 512, chunk_points: int = DEFAULT_CHUNK_POINTS, envelope: str = "grow",
                   skip_unbuildable: bool = True) -> SweepEstimate:
    """Runs of :func:`jaxworm.studies.sweeps.sweep.run_sweep`: every (feasible design, load) point at each coarse
    frequency and ``refine_points`` more near its best, each at its own design's step and settling
    time. The peak search's climb runs at most every coarse frequency (it leaves out those far from a
    point's peak), so this bounds its coarse runs from above. Designs are sampled evenly (``sample`` of
    them) when there are more; a design is run as the sweep runs it (``envelope``; with
    ``skip_unbuildable`` only when it can be built, inside its factors' ranges)."""
    from jaxworm.physics import limits

    cases = list(cases)
    n_loads = int(np.size(loads_N))
    grid = np.sort(np.asarray(grid_Hz, float))

    def estimate(b: Budget, share: float = 0.0, sampled: int = 0) -> SweepEstimate:
        return SweepEstimate(b, len(cases), n_loads, share, sampled, chunk_points)

    if not cases or n_loads == 0 or grid.size == 0:
        return estimate(Budget(what, 0, 0.0, 0.0, 0.0))
    pick = np.unique(np.linspace(0, len(cases) - 1, min(sample, len(cases))).round().astype(int))
    picked = [cases[i] for i in pick]
    designs = sw.case_designs(picked, base, envelope)
    lim = limits.describe(jax.tree_util.tree_map(jnp.asarray, designs),
                          [fct.range_margins(dict(c.factors)) for c in picked])
    ok = lim["valid"] & (lim["buildable"] if skip_unbuildable else True)
    if not ok.any():
        return estimate(Budget(what, 0, 0.0, 0.0, 0.0), 0.0, int(pick.size))
    w = direction_weight(direction)
    feas = np.flatnonzero(ok)
    crit, tau = (np.asarray(x, float) for x in engine.design_costs(engine.take(designs, feas), np.full(feas.size, w)))
    dt = timestep.SAFETY * crit
    if config.dt_s is not None:
        dt = np.minimum(dt, config.dt_s)
    # the refinement and the cold check of the best (``config.check_runs``) lie inside the grid: their
    # runs cost about what the grid's middle costs
    freqs = np.concatenate([grid, np.full(int(refine_points) + config.check_runs, grid[len(grid) // 2])])
    if config.start == "steady":  # whole periods of the run's own frequency: typically, and at most
        most = run_periods(config)[1]
        typical = most - config.accel_periods + min(TYPICAL_ACCEL_PERIODS, config.accel_periods)
        per_run = run_steps(freqs[None, :], dt[:, None], periods=typical)
        longest = run_steps(freqs[None, :], dt[:, None], periods=most)
        worst = np.unravel_index(np.argmax(longest), longest.shape)
        detail = (f"at most {most:g} periods of a steady start at {freqs[worst[1]]:g} Hz "
                  f"with dt {dt[worst[0]]:.3g} s")
    else:
        settle = np.asarray(plans.settle_times(tau, config.settle_s, settling)[0], float)
        per_run = longest = run_steps(freqs[None, :], dt[:, None], settle_s=settle[:, None], periods=config.n_measure)
        worst = np.unravel_index(np.argmax(per_run), per_run.shape)
        detail = (f"{settle[worst[0]]:.3g} s settling and {config.n_measure} periods at {freqs[worst[1]]:g} Hz "
                  f"with dt {dt[worst[0]]:.3g} s")
    feasible_share = feas.size / pick.size
    points = len(cases) * n_loads * feasible_share
    steps = float(points * np.mean(per_run.sum(axis=1)))
    memory = float(sw.DEFAULT_BATCH * LANE_BYTES + len(cases) * 8 * 160 + len(cases) * n_loads * 8 * 24)
    b = Budget(what, int(round(points * freqs.size)), steps, float(longest.max()), memory, detail,
               expected_steps=steps * CLIMB_STEP_SHARE)
    return estimate(b, float(feasible_share), int(pick.size))


def plan_estimate(plan, what: str = "sweep") -> SweepEstimate:
    """What a :class:`~jaxworm.studies.sweeps.sweep.SweepPlan` will cost (:func:`sweep_estimate`), before it runs."""
    return sweep_estimate(what, plan.cases, plan.loads_N, plan.direction, plan.grid_Hz, plan.refine_points,
                          plan.config, plan.settling, base=plan.base, chunk_points=plan.chunk_points,
                          envelope=plan.envelope, skip_unbuildable=plan.skip_unbuildable)


def plan_budget(plan, what: str = "sweep") -> Budget:
    """The :class:`Budget` of :func:`plan_estimate`."""
    return plan_estimate(plan, what).budget


def sweep_budget(what: str, cases, loads_N, direction: str, grid_Hz, refine_points: int, config, settling, *,
                 base=None, sample: int = 512) -> Budget:
    """The :class:`Budget` of :func:`sweep_estimate`."""
    return sweep_estimate(what, cases, loads_N, direction, grid_Hz, refine_points, config, settling, base=base,
                          sample=sample).budget


def calibrate_budget(n_rows: int, lowest_frequency_Hz: float, dt_s: float, config, *, n_params: int, iterations: int,
                     screen: int, starts: int) -> Budget:
    """``jaxworm calibrate``: every data row is a run; the screening runs them at ``screen`` points and
    each of ``starts`` Levenberg-Marquardt runs at ``n_params + 1`` points per iteration."""
    evaluations = screen + starts * (iterations + 1) * (n_params + 1)
    return evaluate_budget("calibrate", int(n_rows * evaluations), lowest_frequency_Hz, dt_s, config)
