"""Batched design-space sweeps: the peak speed over frequency of many (design, load) points.

A sweep is a list of :class:`Case` (a set of design factors, :mod:`jaxworm.physics.factors`) crossed with
loads and a direction. Every point's speed is the peak over drive frequency, as in the paper
(section 4), found by the one peak search of :func:`jaxworm.engine.peak.peak_over_frequency` (a coarse
frequency grid, then ``refine_points`` frequencies inside the grid cells either side of the coarse
maximum), with the same runs, start and status codes as every other command.

How the work is laid out:

* every run is its own (its design's step, its own plan in periods of its own frequency: see
  :mod:`jaxworm.engine.batch`); the step count is traced, so one compilation serves every chunk, whatever
  its designs, and a run's result depends on its own design and operating point only;
* the points are ordered by their runs' cost and dealt, longest first, to chunks of at most
  ``chunk_points`` points (:data:`DEFAULT_CHUNK_POINTS`: one kernel call), at least one chunk a worker, so that the
  chunks cost about the same and no worker idles while another computes two; each point's whole peak
  search runs in one lane of the engine's queue, and each kernel call gives ``batch`` lanes
  (:data:`DEFAULT_BATCH`, 64 on a CPU) a queue of up to ``QUEUE_LANES * batch`` points
  (:func:`jaxworm.engine.batch.run_items`), so memory stays bounded and each lane works through
  several points;
* each chunk is a pure task, :func:`jaxworm.parallel.workers.compute_chunk` of the sweep's
  :class:`~jaxworm.parallel.workers.ChunkPlan` and the chunk's index; the tasks go to ``workers`` processes,
  each pinned to one core with one jax device (see :class:`WorkerPool` for why processes rather
  than devices of one process; the workers compile while the parent prepares the sweep), or to a
  Dask cluster (:mod:`jaxworm.parallel.executors`), with the same results;
* every finished chunk is written to a store folder by its worker as it completes; run again with the same
  inputs, a sweep takes the finished chunks from there and computes only the rest
  (:class:`ChunkStore`), so a killed sweep loses at most the chunks in flight.

Designs outside the model (:func:`jaxworm.physics.factors.feasible`, or a factor outside its range) are
never simulated, and by default neither are designs that cannot be built (every limit of
:mod:`jaxworm.physics.limits`, each design at its own load case): their rows carry the status
``infeasible`` and NaN results. Every row carries ``buildable``, ``binding_limit`` ("" when buildable)
and ``min_margin``. A plan's ``envelope`` says how the housing follows resized parts
(:func:`jaxworm.physics.factors.apply_factors`: ``grow`` by default); ``skip_unbuildable=False``
runs designs that cannot be built and only marks them (the paper's one-factor figures, which keep the
paper's fixed envelope).

:func:`run_designs` runs explicit points (designs[i], loads_N[i]) -- any designs, not factor cases
on one base -- through the same layout, chunks, workers and store (a :class:`DesignPlan`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxworm.engine import batch as engine
from jaxworm.engine import observables, peak, plans, timestep, xla_flags
from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS
from jaxworm.engine.plans import RunConfig
from jaxworm.io.store import ChunkStore
from jaxworm.parallel.workers import ChunkPlan, WorkerPool, available_cores  # noqa: F401  (re-exported)
from jaxworm.physics import factors as fct
from jaxworm.physics import geometry, limits
from jaxworm.physics.design import Design
from jaxworm.physics.model import direction_weight

#: Status names of a sweep row: the package's one table (``infeasible``: never simulated).
STATUS_NAMES = observables.STATUS_NAMES
STATUS = observables.STATUS

#: The peak search's frequency grid and refinement (:mod:`jaxworm.engine.peak`).
DEFAULT_GRID_HZ = peak.DEFAULT_GRID_HZ
DEFAULT_REFINE_POINTS = peak.DEFAULT_REFINE_POINTS
#: Run settings of sweeps: a steady start (:mod:`jaxworm.engine.plans`; from rest: at least 0.4 s of
#: settling, more for designs with a slow rotor-coupler lag, see :class:`Settling`) and speed over 4
#: whole periods. A run is ``ok`` when its speed would move by less than 1 % with more settling, and the
#: run a point reports (any run that may be its search's best) when by less than 0.3 %, the accuracy
#: the peak search is held to: gaps between the best designs are as small as 1 %.
SWEEP_CONFIG = RunConfig(settle_s=0.4, n_measure=4, peak_tol=0.003, confirm=True)
#: Lanes per kernel call (:data:`jaxworm.engine.batch.DEFAULT_BATCH`).
DEFAULT_BATCH = engine.DEFAULT_BATCH


@dataclasses.dataclass(frozen=True)
class Case:
    """One design of a sweep: factors on the base design and a tube material (None = the base's)."""

    factors: tuple[tuple[str, float], ...] = ()
    material: str | None = None
    label: str = ""  # the swept factor's name, for tables
    value: float | str = 1.0  # the swept factor's value, for tables

    @staticmethod
    def of(factors: dict | None = None, material: str | None = None, label: str = "", value=1.0) -> Case:
        items = tuple(sorted((k, float(v)) for k, v in (factors or {}).items() if float(v) != 1.0))
        return Case(items, material, label, value)

    def key(self) -> tuple:
        """What makes two cases the same design (labels aside)."""
        return (self.factors, self.material or fct.DEFAULT_MATERIAL)


def one_factor_cases(factor: str, values: Sequence, fixed: dict | None = None,
                     material: str | None = None) -> list[Case]:
    """Cases that vary ``factor`` over ``values`` with every other factor held (at ``fixed``)."""
    fixed = dict(fixed or {})
    cases = []
    for v in values:
        if factor == "tube_material":
            cases.append(Case.of(fixed, str(v), factor, str(v)))
        else:
            cases.append(Case.of({**fixed, factor: float(v)}, material, factor, float(v)))
    return cases


# --- designs ---------------------------------------------------------------------------------------

def case_designs(cases: Sequence[Case], base: Design | None = None,
                 envelope: str | Sequence[str] = fct.DEFAULT_ENVELOPE) -> Design:
    """A batch of designs (leaves of shape (len(cases),)), one per case, with ``envelope`` (one for all, or
    one per case: the designs of tables made with different envelopes)."""
    from jaxworm.physics.prototype import PROTOTYPE

    base = PROTOTYPE if base is None else base
    n = len(cases)
    envelopes = [envelope] * n if isinstance(envelope, str) else list(envelope)
    if len(envelopes) != n:
        raise ValueError(f"{len(envelopes)} envelopes for {n} cases")
    for env in set(envelopes):
        fct.check_envelope(env)
    # each case's scaled fields as fct.apply_factors computes them (Python floats, case by case), then the
    # envelope of every growing case at once: grow_envelope only adds, multiplies and takes maxima, one
    # operation at a time, so the batch is the cases' own designs bit for bit (tests/test_sweep.py)
    leaves = {f.name: np.full(n, float(getattr(base, f.name))) for f in dataclasses.fields(Design)}
    grow = np.zeros(n, bool)
    for i, (case, env) in enumerate(zip(cases, envelopes, strict=True)):
        changes, scaled = fct.factor_changes(base, dict(case.factors), case.material)
        for name, value in changes.items():
            leaves[name][i] = float(value)
        grow[i] = env == "grow" and scaled
    if np.any(grow):
        idx = np.flatnonzero(grow)
        grown = geometry.grow_envelope(base, Design(**{k: v[idx] for k, v in leaves.items()}))
        for f in dataclasses.fields(Design):
            leaves[f.name][idx] = np.asarray(getattr(grown, f.name), float)
    return Design(**leaves)


def _design_leaves(d: Design) -> dict:
    return {f.name: np.asarray(getattr(d, f.name), float) for f in dataclasses.fields(Design)}


def _fingerprint(obj) -> str:
    h = hashlib.sha256()

    def feed(x):
        if isinstance(x, dict):
            for k in sorted(x):
                h.update(str(k).encode())
                feed(x[k])
        elif isinstance(x, (list, tuple)):
            h.update(b"[")
            for v in x:
                feed(v)
            h.update(b"]")
        elif isinstance(x, np.ndarray):
            h.update(str(x.dtype).encode() + str(x.shape).encode())
            h.update(np.ascontiguousarray(x).tobytes())
        else:
            h.update(repr(x).encode())

    feed(obj)
    return h.hexdigest()[:20]


# --- batched runs, each at its own time step and settling time ---------------------------------

Settling = plans.Settling
DEFAULT_SETTLING = plans.DEFAULT_SETTLING
coupler_time_constant = plans.coupler_time_constant


# --- the sweep -------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class SweepResult:
    """Results of a sweep, one entry per (case, load) point, cases outer and loads inner."""

    cases: list[Case]
    loads_N: np.ndarray
    direction: str
    best_frequency_Hz: np.ndarray
    speed_m_per_s: np.ndarray
    mass_kg: np.ndarray
    status: np.ndarray  # codes into STATUS_NAMES
    steadiness: np.ndarray
    info: dict
    buildable: np.ndarray | None = None  # per point: every limit holds (jaxworm.physics.limits)
    binding_limit: np.ndarray | None = None  # per point: the limit of the smallest margin, "" when buildable
    min_margin: np.ndarray | None = None  # per point: the smallest margin (>= 0 when buildable)
    violated_limits: np.ndarray | None = None  # per point: every limit that fails, ";"-joined
    nearest_limit: np.ndarray | None = None  # per point: the limit of the smallest margin, buildable or not

    @property
    def power_W(self):
        return self.point_loads * self.speed_m_per_s

    @property
    def power_density_W_per_kg(self):
        return self.power_W / self.mass_kg

    @property
    def point_loads(self):
        return np.tile(self.loads_N, len(self.cases))

    def rows(self) -> list[dict]:
        """One dict per point with the columns of the sweep CSV (speed in mm/s, status a name)."""
        out = []
        nl = self.loads_N.size
        pw, pd = self.power_W, self.power_density_W_per_kg
        for i, case in enumerate(self.cases):
            for j, load in enumerate(self.loads_N):
                k = i * nl + j
                out.append({
                    "factor": case.label,
                    "factor_value": case.value,
                    "direction": self.direction,
                    "load_N": float(load),
                    "best_frequency_Hz": float(self.best_frequency_Hz[k]),
                    "speed_mm_s": float(1e3 * self.speed_m_per_s[k]),
                    "power_W": float(pw[k]),
                    "mass_kg": float(self.mass_kg[k]),
                    "power_density_W_per_kg": float(pd[k]),
                    "status": STATUS_NAMES[int(self.status[k])],
                    "buildable": bool(self.buildable[k]),
                    "binding_limit": str(self.binding_limit[k]),
                    "min_margin": float(self.min_margin[k]),
                })
        return out


#: The columns a design's limits add to every sweep table (:mod:`jaxworm.physics.limits`).
LIMIT_COLUMNS = ("buildable", "binding_limit", "min_margin")
CSV_COLUMNS = ("factor", "factor_value", "direction", "load_N", "best_frequency_Hz", "speed_mm_s", "power_W",
               "mass_kg", "power_density_W_per_kg", "status", *LIMIT_COLUMNS)


class _RunSettings:
    """What every plan of peak searches has: a direction, a coarse grid, a refinement, run settings
    and how its work is cut (``chunk_points``, ``batch``); shared by :class:`SweepPlan` and
    :class:`DesignPlan`."""

    @property
    def push(self) -> float:
        """The direction's weight (:func:`jaxworm.physics.model.direction_weight`)."""
        return float(direction_weight(self.direction))

    @property
    def runs_per_point(self) -> int:
        return len(self.grid_Hz) + self.refine_points + self.config.check_runs

    def on_platform(self, platform: str):
        """The plan for workers on ``platform``: on a GPU, kernel calls of the GPU's batch
        (:data:`jaxworm.parallel.workers.KERNEL_BATCH`) and chunks that fill its lanes (a point a lane)."""
        if platform != "gpu":
            return self
        from jaxworm.parallel.workers import KERNEL_BATCH

        batch = max(self.batch, KERNEL_BATCH["gpu"])
        chunk = max(self.chunk_points, batch)
        return dataclasses.replace(self, batch=batch, chunk_points=chunk)

    def _check_settings(self) -> None:
        """Check the direction, grid and refinement, and normalise them (the grid sorted)."""
        direction_weight(self.direction)  # raises for an unknown direction
        grid = np.sort(np.asarray(self.grid_Hz, float))
        if grid.size < 2 or np.any(grid <= 0) or np.any(~np.isfinite(grid)):
            raise ValueError("the frequency grid needs at least two frequencies > 0 Hz")
        if self.refine_points < 0:
            raise ValueError("refine_points must be >= 0")
        object.__setattr__(self, "grid_Hz", tuple(map(float, grid)))
        object.__setattr__(self, "refine_points", int(self.refine_points))


def _checked_loads(loads_N, *, allow_empty: bool = False) -> np.ndarray:
    """Loads inside the model's load range (:func:`jaxworm.physics.factors.check_loads`)."""
    loads = np.atleast_1d(np.asarray(loads_N, float))
    if loads.size == 0 and not allow_empty:
        raise ValueError("no loads given")
    return fct.check_loads(loads, "loads_N") if loads.size else loads


@dataclasses.dataclass(frozen=True)
class SweepPlan(_RunSettings):
    """What a sweep computes and how its work is cut, checked and normalised when made.

    ``cases`` crossed with ``loads_N`` (cases outer) in ``direction``; each point's peak over the
    coarse frequencies ``grid_Hz`` and ``refine_points`` more (:func:`jaxworm.engine.peak.peak_over_frequency`),
    every run by ``config`` from ``base`` (None: the prototype) with the settling rule ``settling``;
    points cut into chunks of ``chunk_points``, runs into kernel calls of ``batch``. ``envelope`` says
    how the housing follows the cases' parts (:data:`jaxworm.physics.factors.ENVELOPES`);
    ``skip_unbuildable`` leaves designs that cannot be built out of the runs (else they are run and
    marked). Where the work runs (workers, executor, store) is not part of the plan: it does not change
    the results (the number of workers changes only how the points are cut into chunks, at least one a
    worker, so a store of finished chunks is resumed with the same number of workers).
    """

    cases: tuple[Case, ...]
    loads_N: tuple[float, ...]
    direction: str = "push"
    grid_Hz: tuple[float, ...] = DEFAULT_GRID_HZ
    refine_points: int = DEFAULT_REFINE_POINTS
    config: RunConfig = SWEEP_CONFIG
    base: Design | None = None
    chunk_points: int = DEFAULT_CHUNK_POINTS
    batch: int = DEFAULT_BATCH
    settling: Settling | None = DEFAULT_SETTLING
    envelope: str = fct.DEFAULT_ENVELOPE
    skip_unbuildable: bool = True

    def __post_init__(self):
        loads = _checked_loads(self.loads_N)
        self._check_settings()
        fct.check_envelope(self.envelope)
        cases = tuple(self.cases)
        for case in cases:
            problems = fct.input_problems(dict(case.factors), case.material)
            if problems:
                raise ValueError(f"{case.label}={case.value}: " + "; ".join(problems))
        object.__setattr__(self, "cases", cases)
        object.__setattr__(self, "loads_N", tuple(map(float, loads)))


def run_sweep(cases: Sequence[Case], loads_N, direction: str = "push", *, grid=DEFAULT_GRID_HZ,
              refine_points: int = DEFAULT_REFINE_POINTS, config: RunConfig = SWEEP_CONFIG,
              base: Design | None = None, chunk_points: int = DEFAULT_CHUNK_POINTS, batch: int = DEFAULT_BATCH,
              workers: int = 1, store: str | Path | None = None, keep_store: bool = False,
              progress: Callable[[int, int], None] | None = None,
              stop_after: int | None = None, settling: Settling | None = DEFAULT_SETTLING,
              executor=None, envelope: str = fct.DEFAULT_ENVELOPE, skip_unbuildable: bool = True) -> SweepResult:
    """Peak speed over frequency of every (case, load) point: :func:`run_plan` of the :class:`SweepPlan`
    these arguments make."""
    plan = SweepPlan(tuple(cases), loads_N, direction, grid, refine_points, config, base, chunk_points, batch, settling,
                     envelope, skip_unbuildable)
    return run_plan(plan, workers=workers, store=store, keep_store=keep_store, progress=progress,
                    stop_after=stop_after, executor=executor)


def run_plan(plan: SweepPlan, *, workers: int = 1, store: str | Path | None = None, keep_store: bool = False,
             progress: Callable[[int, int], None] | None = None, stop_after: int | None = None,
             executor=None) -> SweepResult:
    """Run ``plan``; see the module docstring.

    ``executor`` says where chunks run (:mod:`jaxworm.parallel.executors`): "local" (the default: ``workers``
    > 1 runs chunks in that many pinned processes, 1 runs them here), "dask" (a ``LocalCluster`` of
    ``workers`` processes), an :class:`~jaxworm.parallel.executors.ExecutorSpec` (a Dask scheduler's
    address), or an executor already started (left open). On GPU workers the plan takes the GPU's
    kernel batch (:meth:`SweepPlan.on_platform`). ``store`` (a folder) keeps finished chunks so that a
    killed sweep resumes; it is removed when the sweep completes unless ``keep_store``. ``progress(done,
    total)`` is called with the chunks finished. ``stop_after`` stops (raising ``KeyboardInterrupt``)
    once that many chunks have been computed in this call, as an interruption would.
    """
    plan, layout, results, stats, used = _execute(plan, _Layout.of, workers=workers, store=store,
                                                  keep_store=keep_store, progress=progress, stop_after=stop_after,
                                                  executor=executor)
    return layout.result(plan, results, stats, workers=used)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignPlan(_RunSettings):
    """The peak over frequency of explicit points (designs[i], loads_N[i]), laid out as a sweep's.

    ``designs`` is a batch of :class:`~jaxworm.physics.design.Design` (leaves of shape (n,), or a
    sequence of single designs) and ``loads_N`` one load per point; every other field means what it
    means in :class:`SweepPlan` (``skip_unbuildable`` is off by default: explicit designs are the
    caller's choice, and their limits are reported). Identical designs, and identical (design, load)
    points, are run once.
    """

    designs: Design
    loads_N: np.ndarray
    direction: str = "push"
    grid_Hz: tuple[float, ...] = DEFAULT_GRID_HZ
    refine_points: int = DEFAULT_REFINE_POINTS
    config: RunConfig = SWEEP_CONFIG
    chunk_points: int = DEFAULT_CHUNK_POINTS
    batch: int = DEFAULT_BATCH
    settling: Settling | None = DEFAULT_SETTLING
    skip_unbuildable: bool = False

    def __post_init__(self):
        loads = _checked_loads(self.loads_N, allow_empty=True)
        self._check_settings()
        designs = self.designs
        if not isinstance(designs, Design):
            designs = list(designs)
            if designs:
                designs = jax.tree_util.tree_map(lambda *xs: np.asarray(xs, float), *designs)
            else:
                designs = Design(**{f.name: np.empty(0) for f in dataclasses.fields(Design)})
        leaves = _design_leaves(designs)
        if any(v.ndim > 1 for v in leaves.values()):
            raise ValueError("designs must be single designs or a batch of shape (n,)")
        try:
            leaves = {k: np.array(np.broadcast_to(v, loads.shape), float) for k, v in leaves.items()}
        except ValueError:
            raise ValueError(f"{len(loads)} loads for designs of another length") from None
        object.__setattr__(self, "designs", Design(**leaves))
        object.__setattr__(self, "loads_N", loads)


def run_designs(designs, loads_N, direction: str = "push", *, grid=DEFAULT_GRID_HZ,
                refine_points: int = DEFAULT_REFINE_POINTS, config: RunConfig = SWEEP_CONFIG,
                chunk_points: int = DEFAULT_CHUNK_POINTS, batch: int = DEFAULT_BATCH,
                settling: Settling | None = DEFAULT_SETTLING,
                workers: int = 1, store: str | Path | None = None, keep_store: bool = False,
                progress: Callable[[int, int], None] | None = None, stop_after: int | None = None,
                executor=None, skip_unbuildable: bool = False) -> dict:
    """Peak speed over frequency of every point (designs[i], loads_N[i]) in ``direction``.

    The points of a :class:`DesignPlan` run as a sweep's (:func:`run_plan`: ordered by cost, in chunks
    of ``chunk_points`` points and kernel calls of ``batch`` runs, on ``executor`` / ``workers``,
    finished chunks kept in ``store`` for a rerun to resume, ``progress(done, total)`` in chunks,
    ``stop_after`` chunks). Each run is its own, so the numbers equal those of
    :func:`jaxworm.engine.peak.peak_over_frequency` on the same points with the same kernel batch, to
    the last bit, however the points are cut into chunks and wherever they run (XLA compiles a kernel
    call for its shape: another batch size, such as a GPU worker's, may round differently in the last
    bits). Returns numpy arrays of shape (n,): ``best_frequency_Hz``, ``speed_m_per_s``,
    ``steadiness``, ``status``, ``mass_kg`` (the engine's), ``power_W``, ``power_density_W_per_kg``,
    ``load_N`` and ``steps`` (simulated for the point), the design's ``buildable``, ``binding_limit``
    and ``min_margin`` (:mod:`jaxworm.physics.limits`); and ``info``, a dict of what the run did (as
    a sweep's: ``simulated_steps`` in this run, ``table_steps`` for every point whether computed now or
    resumed, ``chunks_computed``, ``chunks_resumed``, ``workers``, ``wall_s``, ...).
    Infeasible designs (:func:`jaxworm.physics.factors.feasible`; with ``skip_unbuildable`` also those
    that cannot be built) are not simulated: status ``infeasible``, NaN results, no steps.
    """
    plan = DesignPlan(designs, loads_N, direction, grid, refine_points, config, chunk_points, batch, settling,
                      skip_unbuildable)
    plan, layout, results, stats, used = _execute(plan, _Layout.of_designs, workers=workers, store=store,
                                                  keep_store=keep_store, progress=progress, stop_after=stop_after,
                                                  executor=executor)
    cols = layout.point_columns(results)
    cols.update(layout.point_limits())
    out = {k: v[layout.input_point] for k, v in cols.items()}
    out["load_N"] = plan.loads_N
    out["power_W"] = plan.loads_N * out["speed_m_per_s"]
    out["power_density_W_per_kg"] = out["power_W"] / out["mass_kg"]
    out["info"] = layout.info(plan, results, stats, workers=used)
    return out


def _execute(plan, layout_of, *, workers, store, keep_store, progress, stop_after, executor):
    """Lay out ``plan`` (``layout_of(plan, workers)``) and compute its chunks: (plan as run, layout, the chunks'
    results, stats, workers used)."""
    from jaxworm.parallel.executors import make_executor

    t_start = time.perf_counter()
    # start the workers first: they import jax and compile while we prepare
    pool, owned = make_executor(executor, workers, warm=(plan.config.n_measure, plan.batch, plan.push))
    try:
        plan = plan.on_platform(pool.platform)
        layout = layout_of(plan, pool.size)
        chunk_plan = layout.chunk_plan(plan)
        chunk_store = ChunkStore(store, chunk_plan.fingerprint, layout.n_chunks) if store is not None else None
        results, stats = _compute(pool, chunk_plan, layout, chunk_store, progress, stop_after)
        if chunk_store is not None and not keep_store:
            chunk_store.remove()
        stats["wall_s"] = time.perf_counter() - t_start
        return plan, layout, results, stats, pool.size if stats["todo"] else 1
    finally:
        if owned:
            pool.close()


def dealt_order(n: int, chunk: int) -> np.ndarray:
    """The order that deals ``n`` items, ranked by cost, to chunks of ``chunk`` (the last one the rest) in
    turn: position ``k * chunk + j`` of the result holds the rank of chunk k's j-th item, so consecutive
    chunks of it each hold every chunk-count-th rank and cost about the same."""
    if n == 0:
        return np.zeros(0, int)
    k = -(-n // chunk)
    last = n - (k - 1) * chunk
    rank = np.arange(n)
    # the first k * last ranks go round all k chunks, the rest round the k - 1 full ones
    head = rank < k * last
    r2 = rank - k * last
    c = np.where(head, rank % k, r2 % max(k - 1, 1))
    j = np.where(head, rank // k, last + r2 // max(k - 1, 1))
    order = np.empty(n, int)
    order[c * chunk + j] = rank
    return order


@dataclasses.dataclass(frozen=True, eq=False)
class _Layout:
    """How a plan's points are laid out: unique designs, the feasible points in run order, the chunks."""

    designs: Design  # the unique designs (numpy leaves)
    feasible: np.ndarray  # per unique design: it is run
    buildable: np.ndarray  # per unique design: every limit holds
    binding_limit: np.ndarray  # per unique design: the limit of the smallest margin ("" when buildable)
    min_margin: np.ndarray  # per unique design
    violated_limits: np.ndarray  # per unique design: every limit that fails, ";"-joined
    nearest_limit: np.ndarray  # per unique design: the limit of the smallest margin
    critical_dt_s: np.ndarray  # per unique design (NaN where infeasible)
    point_design: np.ndarray  # per unique (design, load) point
    point_load_N: np.ndarray
    run_idx: np.ndarray  # the feasible points, longest runs first
    chunk_points: int
    batch: int
    case_to_design: np.ndarray | None = None  # a sweep's case -> unique design
    input_point: np.ndarray | None = None  # a design plan's point -> unique point

    @property
    def n_chunks(self) -> int:
        return int(math.ceil(self.run_idx.size / self.chunk_points))

    @staticmethod
    def of(plan: SweepPlan, workers: int = 1) -> _Layout:
        """The layout of a sweep: its unique designs crossed with its loads (designs outer)."""
        unique: dict[tuple, int] = {}
        case_to_design = [unique.setdefault(case.key(), len(unique)) for case in plan.cases]
        uniq_cases: list = [None] * len(unique)
        for case, di in zip(plan.cases, case_to_design, strict=True):
            uniq_cases[di] = uniq_cases[di] or case
        loads = np.asarray(plan.loads_N)
        nd, nl = len(uniq_cases), loads.size
        designs = case_designs(uniq_cases, plan.base, plan.envelope)
        # a case outside the factors' model ranges is not run either (fct.FACTOR_RANGES): its range is
        # its binding limit
        ranges = [fct.range_margins(dict(case.factors)) for case in uniq_cases]
        return _Layout.from_points(plan, designs, np.repeat(np.arange(nd), nl), np.tile(loads, nd),
                                   extra_margins=ranges, case_to_design=np.asarray(case_to_design), workers=workers)

    @staticmethod
    def of_designs(plan: DesignPlan, workers: int = 1) -> _Layout:
        """The layout of explicit points: identical designs, and identical (design, load) points, once."""
        rows = np.stack([getattr(plan.designs, f.name) for f in dataclasses.fields(Design)], axis=1)
        by_design: dict[bytes, int] = {}
        first: list[int] = []  # each unique design's first point
        by_point: dict[tuple, int] = {}
        input_point = np.empty(plan.loads_N.size, int)
        for i, (row, load) in enumerate(zip(rows, plan.loads_N, strict=True)):
            d = by_design.setdefault(row.tobytes(), len(by_design))
            if d == len(first):
                first.append(i)
            input_point[i] = by_point.setdefault((d, float(load)), len(by_point))
        point_design = np.array([d for d, _ in by_point], int)
        point_load = np.array([f for _, f in by_point], float)
        designs = engine.take(plan.designs, np.array(first, int))
        return _Layout.from_points(plan, designs, point_design, point_load, input_point=input_point, workers=workers)

    @staticmethod
    def from_points(plan, designs: Design, point_design: np.ndarray, point_load_N: np.ndarray, *,
                    extra_margins: list[dict] | None = None, workers: int = 1, **links) -> _Layout:
        """Points (designs[point_design[i]], point_load_N[i]) ordered by cost and cut into chunks for
        ``workers`` workers, by the run settings of ``plan``; designs outside the model (and, with
        ``plan.skip_unbuildable``, those that cannot be built) are left out of the runs. ``extra_margins``
        (one ``{name: margin}`` per design, e.g. its factors' ranges) are limits that count as the model's."""
        lim = limits.describe(jax.tree_util.tree_map(jnp.asarray, designs), extra_margins)
        ok = lim["valid"] & (lim["buildable"] if plan.skip_unbuildable else True)
        nd, n = ok.size, point_design.size

        # points in order of the steps their runs take, longest first: a kernel call lasts as long as its
        # longest run, so similar designs share chunks, and the longest chunks start first
        feas = np.flatnonzero(ok)
        crit, cost = np.full(nd, np.nan), np.zeros(nd)
        if feas.size:
            c, tau = (np.asarray(x) for x in engine.design_costs(engine.take(designs, feas),
                                                                 np.full(feas.size, plan.push)))
            crit[feas] = c
            settle = np.asarray(plans.settle_times(tau, plan.config.settle_s, plan.settling)[0])
            grid = plan.grid_Hz
            cost[feas] = (settle + (plan.config.n_measure + 1.0) / grid[len(grid) // 2]) / c
        key = -np.round(cost[point_design] / max(cost.max(initial=0.0), 1e-300), 3)
        run_idx = np.array([i for i in np.lexsort((np.arange(n), key)) if ok[point_design[i]]], int)

        # chunks of at most ``plan.chunk_points`` points, at least one a worker (none idles while another
        # computes two), and of about one cost: the points, longest first, are dealt to the chunks in turn
        n_run = run_idx.size
        n_chunks = min(max(-(-n_run // max(int(plan.chunk_points), 1)), int(workers)), max(n_run, 1))
        chunk_points = max(1, -(-n_run // n_chunks))
        run_idx = run_idx[dealt_order(n_run, chunk_points)]
        # a small sweep gets small kernel calls (it pays for its own compilation anyway); their size follows
        # from the sweep, not from its cut for the workers, which would change the compiled vector width
        # and so the last bits of the results
        runs = max(1, min(int(plan.chunk_points), n_run)) * max(len(plan.grid_Hz), plan.refine_points)
        batch = plan.batch if runs >= plan.batch else 1 << max(runs - 1, 0).bit_length()
        return _Layout(designs, ok, lim["buildable"], lim["binding_limit"], lim["min_margin"], lim["violated_limits"],
                       lim["nearest_limit"], crit, point_design, point_load_N, run_idx, chunk_points, batch, **links)

    def chunk_plan(self, plan) -> ChunkPlan:
        """What every worker needs to compute any chunk (points in run order, padded per chunk), stamped
        with a fingerprint of everything that makes its results."""
        grid = np.asarray(plan.grid_Hz)
        config = dataclasses.asdict(plan.config)
        settling = None if plan.settling is None else dataclasses.asdict(plan.settling)
        points, loads = self.point_design[self.run_idx], self.point_load_N[self.run_idx]
        flags = xla_flags.without_device_count(os.environ.get("XLA_FLAGS", ""))  # the workers compile alike
        fp = _fingerprint({
            "designs": _design_leaves(engine.take(self.designs, points)), "load": loads, "push": plan.push,
            "grid": grid, "refine": plan.refine_points, "config": config, "chunk_points": self.chunk_points,
            "batch": self.batch, "version": engine.RESULTS_VERSION, "settling": settling, "xla_flags": flags,
        })
        return ChunkPlan(designs=_design_leaves(self.designs), point_design=points, point_load_N=loads,
                         push=plan.push, grid_Hz=grid, config=config, refine_points=plan.refine_points,
                         batch=self.batch, settling=plan.settling, chunk_points=self.chunk_points,
                         n_chunks=self.n_chunks, fingerprint=fp, xla_flags=flags)

    def point_columns(self, results: dict) -> dict:
        """The chunks' results on the unique points (infeasible points: NaN, status infeasible, no steps)."""
        n_pts = self.point_design.size
        out = {
            "best_frequency_Hz": np.full(n_pts, np.nan), "speed_m_per_s": np.full(n_pts, np.nan),
            "steadiness": np.full(n_pts, np.nan), "status": np.full(n_pts, STATUS["infeasible"]),
            "mass_kg": np.full(n_pts, np.nan), "steps": np.zeros(n_pts, np.int64),
        }
        for i in range(self.n_chunks):
            idx = self.run_idx[i * self.chunk_points:(i + 1) * self.chunk_points]
            for k in out:
                out[k][idx] = results[i][k][:idx.size]
        out["status"] = out["status"].astype(int)
        return out

    def table_steps(self, results: dict) -> int:
        """Steps simulated for every point of the table, in this run or in the chunks it resumed."""
        cp = self.chunk_points
        return int(sum(np.sum(results[i]["steps"][:self.run_idx[i * cp:(i + 1) * cp].size]) for i in results))
    def point_limits(self) -> dict:
        """Every unique point's design limits: ``buildable``, ``binding_limit``, ``min_margin``,
        ``violated_limits``, ``nearest_limit``."""
        return {"buildable": self.buildable[self.point_design], "binding_limit": self.binding_limit[self.point_design],
                "min_margin": self.min_margin[self.point_design],
                "violated_limits": self.violated_limits[self.point_design],
                "nearest_limit": self.nearest_limit[self.point_design]}

    def info(self, plan, results: dict, stats: dict, *, workers: int) -> dict:
        """What the run did: chunks computed and resumed, points, designs, steps, time steps, times."""
        crit = self.critical_dt_s[self.feasible]
        return {
            "n_chunks": self.n_chunks, "chunks_resumed": len(results) - stats["computed"],
            "chunks_computed": stats["computed"], "workers": workers, "points": int(self.run_idx.size),
            "chunk_workers": stats["chunk_workers"], "designs": int(self.feasible.size),
            "feasible_designs": int(crit.size), "buildable_designs": int(np.sum(self.buildable)),
            "runs_per_point": plan.runs_per_point,
            "simulated_steps": stats["steps"], "table_steps": self.table_steps(results),
            "min_dt_s": float(timestep.SAFETY * np.min(crit)) if crit.size else float("nan"),
            "max_dt_s": float(timestep.SAFETY * np.max(crit)) if crit.size else float("nan"),
            "compute_s": stats["compute_s"], "wall_s": stats["wall_s"], "chunk_seconds": stats["chunk_seconds"],
        }

    def result(self, plan: SweepPlan, results: dict, stats: dict, *, workers: int) -> SweepResult:
        """The chunks' results back on the cases asked for (infeasible points: NaN, status infeasible)."""
        out = self.point_columns(results)
        mass = np.where(self.feasible, np.asarray(_masses(self.designs)), np.nan)[self.point_design]
        nl = len(plan.loads_N)
        sel = (self.case_to_design[:, None] * nl + np.arange(nl)[None, :]).ravel()
        lim = {k: v[sel] for k, v in self.point_limits().items()}
        return SweepResult(list(plan.cases), np.asarray(plan.loads_N), plan.direction, out["best_frequency_Hz"][sel],
                           out["speed_m_per_s"][sel], mass[sel], out["status"][sel],
                           out["steadiness"][sel], self.info(plan, results, stats, workers=workers), **lim)


def _compute(pool, chunk_plan: ChunkPlan, layout: _Layout, chunk_store, progress, stop_after) -> tuple[dict, dict]:
    """Every chunk's result (from the store where a finished one is, else computed by ``pool``) and
    what the computing took."""
    results: dict[int, dict] = {}
    if chunk_store is not None:
        for i in chunk_store.resumed:
            results[i] = chunk_store.load(i)
    n_chunks = layout.n_chunks
    todo = [i for i in range(n_chunks) if i not in results]
    stats = {"computed": 0, "steps": 0, "chunk_seconds": [], "chunk_workers": {}, "todo": len(todo)}

    def finish(out):
        results[out.index] = out.result  # the worker has written it into the store
        stats["chunk_workers"][out.index] = out.worker
        if out.computed:  # not found in the store by its worker
            stats["computed"] += 1
            stats["steps"] += int(np.sum(out.result["steps"][:chunk_plan.chunk_size(out.index)]))
            stats["chunk_seconds"].append(out.seconds)
        if progress is not None:
            progress(len(results), n_chunks)
        if stop_after is not None and stats["computed"] >= stop_after and len(results) < n_chunks:
            raise KeyboardInterrupt(f"stopped after {stats['computed']} chunks")

    if progress is not None and n_chunks:
        progress(len(results), n_chunks)
    t_compute = time.perf_counter()
    if todo:
        for out in pool.run(chunk_plan, todo, chunk_store):
            finish(out)
    stats["compute_s"] = time.perf_counter() - t_compute
    return results, stats


def _masses(designs: Design):
    from jaxworm.physics.geometry import total_mass_kg

    return total_mass_kg(jax.tree_util.tree_map(jnp.asarray, designs))
