"""The one batcher: every command's runs of operating points, sorted, queued, padded and sharded.

Every run of the package comes through :func:`run_points` (a flat batch of (design, direction, load,
frequency) points; :func:`evaluate` and :func:`operating_grid` are views of it), and every peak over
frequency through :func:`jaxworm.engine.peak.peak_over_frequency`, which calls it. What it guarantees:

* **A point's value is its own.** Each run takes its own design's step (:mod:`jaxworm.engine.timestep`)
  and its own plan in whole periods of its own frequency (:func:`jaxworm.engine.plans.plan_run`); a lane
  of a batch stops recording at its own length. The same point gives the same number, bit for bit,
  alone or in any batch of the same ``batch`` (lane count). Another lane count is another compiled
  kernel: on a CPU 32, 64 and 128 lanes give the same rows bit for bit
  (``results/benchmarks/lanes.md``; the tests check :data:`DEFAULT_BATCH` against half of it), but
  that is measured, not promised: a GPU's far wider calls may round differently in the last bits,
  which the nuts' stick-slip can amplify. Every command on a CPU runs :data:`DEFAULT_BATCH` lanes.
* **Convergence is measured per run.** A steady start that does not bring the wind-ups' shift below
  its tolerance within its periods is ``not_steady``; for every run the steadiness ratio of the
  measuring window's two halves is scaled by the relaxation still to come on the design's time
  constant, (1 + rho) / (2 (1 - rho)) for the per-half-window contraction rho: a run whose speed
  would still move by more than ``steady_tol`` is ``not_steady``.
* **Lanes work through a queue.** Runs are sorted by the steps they need, longest first, and each
  kernel call gives ``batch`` lanes a queue of ``QUEUE_LANES * batch`` runs: a lane whose run is done
  writes its record and takes the next run at once (:func:`jaxworm.engine.loop.run_items`), so the
  lanes stay busy until the queue is empty. One compiled kernel (per ``batch`` and ``n_measure``)
  serves every call; with several local devices each call's runs are spread over them instead, a
  lane per run.
* **Each design is derived once a call.** The lumped parameters of every distinct (design,
  direction) among a call's runs are derived once (the contact law's root finding takes ~60 us a
  design, as long as ~1,300 design-steps of the time loop) and every run is planned from them; the
  values are the same bit for bit as deriving each run's own.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxworm.physics import limits
from jaxworm.physics.design import Design
from jaxworm.physics.model import derive, direction_weight, hang_load

from . import loop, observables, search, steady, timestep

# DEFAULT_BATCH, lanes per kernel call on a CPU (32 design-states of ~1 kB stay in the core's caches:
# results/benchmarks/study.md), and QUEUE_LANES, items queued per kernel call in lanes (the ``batch``
# lanes of a call work through a queue of ``QUEUE_LANES * batch`` items; one compiled kernel for every
# call, a shorter queue padded with items that are not run): plain numbers in jaxworm.engine.defaults.
from .defaults import DEFAULT_BATCH as DEFAULT_BATCH
from .defaults import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS
from .defaults import QUEUE_LANES as QUEUE_LANES
from .plans import RunConfig, coupler_time_constant, settling_tuple

#: What the engine's runs and peak searches give, as a number: it enters the fingerprint of every
#: sweep's store of finished chunks, so that a run resumed across a change of the engine's results
#: recomputes its chunks instead of mixing them. Raise it with every such change.
RESULTS_VERSION = 4
#: The narrowest search grid and the shortest log of runs a kernel is compiled for: those of the
#: default peak search (:mod:`jaxworm.engine.defaults`), so that single runs and peak searches share
#: one compiled kernel.
MIN_CELLS = len(DEFAULT_GRID_HZ)
MIN_LOG = len(DEFAULT_GRID_HZ) + DEFAULT_REFINE_POINTS
#: Designs derived per call of the compiled derivation (:func:`derive_all`).
DERIVE_BLOCK = 32


def take(tree, idx):
    """Rows ``idx`` of every leaf of a batched pytree (numpy)."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[idx], tree)


def design_costs(designs, push):
    """Critical time step (s) and rotor-coupler time constant (s) of every design in a batch (numpy)."""
    models, crit = derive_all(designs, push)
    return crit, np.asarray(coupler_time_constant(models), float)


def _models(designs, push):
    """Lumped parameters and critical time step of every design of a batch; the step is NaN for a design
    outside the model (:func:`jaxworm.physics.limits.valid`: a non-positive or non-numeric dimension, a
    motor curve that does not fall, ...), which is never run."""
    def one(d, w):
        m = derive(d, w)
        return m, jnp.where(limits.valid(d), timestep.critical_time_step(m), jnp.nan)

    return jax.vmap(one)(designs, push)


@jax.jit
def _derive_block(designs, push):
    """Lumped parameters and critical step of one block of :data:`DERIVE_BLOCK` designs."""
    return _models(designs, push)


def _unique_rows(designs, push) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the distinct (design, direction) rows (bit for bit) and each row's distinct row."""
    cols = [np.asarray(x, float).reshape(-1) for x in jax.tree_util.tree_leaves(designs)] + [np.asarray(push, float)]
    rows = np.ascontiguousarray(np.stack(cols, axis=1))
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


@partial(jax.jit, static_argnames=("config", "lanes", "max_runs"))
def _queue(items, n_items, settle_min, settling, steady_tol, peak_tol, *, config, lanes, max_runs):
    """A queue of items whose parameters are derived (:func:`derive_all`): :func:`jaxworm.engine.loop.run_items`.

    The time loop is compiled on its own, with the parameters as inputs: compiled together with
    their derivation, XLA recomputes parts of it inside the loop body, which made every step ~1.6x
    slower.
    """
    return loop.run_items(items, config, settle_min, settling, steady_tol, peak_tol, lanes=lanes, n_items=n_items,
                          max_runs=max_runs)


def compiled_variants() -> int:
    """How many compiled variants of the engine's parts exist (a check that runs do not recompile)."""
    return sum(f._cache_size() for f in (_derive_block, _queue))


def _check_points(load, freq, push):
    n = load.shape[0]
    if freq.shape != (n,) or push.shape != (n,):
        raise ValueError("push, load_N and frequency_Hz must be flat arrays of one length")
    if np.any(~np.isfinite(load)) or np.any(load < 0.0):
        raise ValueError("loads must be finite and >= 0 N")
    if np.any(~np.isfinite(freq)) or np.any(freq <= 0.0):
        raise ValueError("frequencies must be finite and > 0 Hz")


def _sharding():
    devices = jax.local_devices()
    if len(devices) < 2:
        return None, 1
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch")), len(devices)


def derive_all(designs: Design, push):
    """Lumped parameters and critical step of every (design, direction) row, each distinct row derived once.

    The contact law's root finding takes ~60 us a design, which a call of short runs would otherwise
    spend again for every run of the same design. Distinct rows are derived in blocks of
    :data:`DERIVE_BLOCK` rows (the last block padded by repeating its last row), so one compiled
    derivation serves every batch and no padding of a queue is derived; the values are the same bit
    for bit as deriving each row's own. A row outside the model has a NaN critical step (:func:`_models`).
    """
    push = np.atleast_1d(np.asarray(push, float))
    first, inverse = _unique_rows(designs, push)
    if first.size == 0:  # no rows: empty arrays of the derivation's shapes
        return jax.tree_util.tree_map(lambda a: np.zeros(a.shape, a.dtype), jax.eval_shape(_models, designs, push))
    blocks = []
    for start in range(0, first.size, DERIVE_BLOCK):
        idx = first[np.minimum(np.arange(start, start + DERIVE_BLOCK), first.size - 1)]
        m = min(DERIVE_BLOCK, first.size - start)
        blocks.append(take(_derive_block(take(designs, idx), push[idx]), np.arange(m)))
    return take(jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *blocks), inverse)


def run_items(designs: Design, push, load_N, grid_Hz, cells, config: RunConfig | None = None, *, tol=0.0,
              gain_tol=0.0, max_refine: int = 0, settling=None, batch: int = DEFAULT_BATCH, dt_cap_s=None,
              progress: Callable[[int, int], None] | None = None, hung=None) -> dict:
    """Every point i = (designs[i], push[i], load_N[i]) with its own search over ``grid_Hz[i, :cells[i]]``.

    ``hung`` (a number or one per point, default 0) says how each point's load is applied: 0 a constant
    force, 1 the weight of a hung mass F / g (:func:`jaxworm.physics.model.hang_load`; one batch may mix
    them). A run takes the stable step of the bare actuator: a larger mass only lowers every row sum of
    the stability condition (:func:`jaxworm.engine.scheme.stable_step`), so the bare step is stable with
    the mass too, and both load models of one point run at the same step.

    The one batcher. Each point is an item of the engine's queue (:func:`jaxworm.engine.loop.run_items`):
    its runs are made one after another in one lane, as its search (:mod:`jaxworm.engine.search`,
    ``tol``, ``gain_tol`` and ``max_refine``) asks; a point of one cell and no refinement is a single run. Items are
    sorted by their estimated cost, longest first, and each kernel call gives ``batch`` lanes a queue
    of ``QUEUE_LANES * batch`` items; with several local devices each call's items are spread over
    them instead, a lane per item. Returns numpy arrays of shape (n,): the best usable run's
    ``frequency_Hz``, ``speed_m_per_s``, ``steadiness``, ``status`` (the worst status seen where no run was
    usable), ``accel_periods`` and ``dt_s``; ``mass_kg``; ``n_steps`` and ``runs`` of all the point's runs;
    and the runs made, in order, as ``log_frequency_Hz``, ``log_speed_m_per_s``, ``log_status`` (n, max runs).
    A point whose design is outside the model (no critical step, :func:`derive_all`) is not run: status
    ``infeasible``, no frequency, speed or steps.
    """
    config = RunConfig() if config is None else config
    load = np.atleast_1d(np.asarray(load_N, float))
    n = load.shape[0]
    grid = np.asarray(grid_Hz, float)
    grid = grid.reshape(n, grid.shape[-1] if grid.ndim else 1)
    cells = np.broadcast_to(np.asarray(cells, np.int32), (n,))
    push = np.atleast_1d(np.asarray(push, float))
    hung = np.broadcast_to(np.asarray(0.0 if hung is None else hung, float), (n,))
    _check_points(load, grid[np.arange(n), 0] if n else np.zeros(0), push)
    if np.any((hung != 0.0) & (hung != 1.0)):
        raise ValueError("hung must be 0 (a constant force) or 1 (a hung mass) for every point")
    if n and (np.any(cells < 1) or np.any(cells > grid.shape[1]) or np.any(~np.isfinite(grid)) or np.any(grid <= 0)):
        raise ValueError("every point needs a search grid of at least one finite frequency > 0 Hz")
    g = grid.shape[1]
    # a search's runs, and with ``config.confirm`` the cold check of its best run
    max_runs = g + int(max_refine) + config.check_runs
    # one compiled kernel for single runs and the default peak search alike: the grid is padded with
    # its last column (cells past ``cells`` are never run) and the log to at least MIN_LOG runs (a
    # search makes at most ``cells + max_refine`` runs); the log is cut back to ``max_runs`` below
    width = max(g, MIN_CELLS)
    grid = np.concatenate([grid, np.repeat(grid[:, -1:], width - g, axis=1)], axis=1)
    log_runs = max(max_runs, MIN_LOG)
    dt_cap = np.minimum(config.dt_cap_s, np.broadcast_to(np.inf if dt_cap_s is None else dt_cap_s, (n,)))
    sharding, n_dev = _sharding()
    if n_dev > 1:  # every item in a lane of its own, the lanes spread over the devices
        lanes, queue = None, int(math.ceil(batch / n_dev) * n_dev)
    else:  # ``batch`` lanes working through a queue of items
        lanes, queue = batch, QUEUE_LANES * batch
    out = {k: np.empty(n) for k in ("frequency_Hz", "speed_m_per_s", "steadiness", "status", "accel_periods",
                                    "dt_s", "mass_kg", "n_steps", "runs")}
    for k in ("log_frequency_Hz", "log_speed_m_per_s", "log_status", "log_steps", "log_accel_periods"):
        out[k] = np.empty((n, max_runs))
    if n == 0:
        return _finish(out, load)
    models, crit = derive_all(designs, push)
    models = hang_load(models, load, hung)
    runnable = np.isfinite(crit) & (crit > 0.0)  # designs outside the model have no step: never run
    for key in out:
        out[key][~runnable] = 0.0 if key in ("accel_periods", "n_steps", "runs", "log_steps",
                                             "log_accel_periods") else np.nan
    out["status"][~runnable] = observables.STATUS["infeasible"]
    out["log_status"][~runnable] = -1
    timestep.check_time_step(config.dt_s, crit)
    if dt_cap_s is not None and not np.all(dt_cap[runnable] <= crit[runnable]):
        worst = int(np.nanargmax(dt_cap / crit))  # NaN where a design has no step
        timestep.check_time_step(dt_cap[worst], crit[worst])
    x = np.log(grid)
    spec = search.Spec(x, cells, np.full(n, float(tol)), np.full(n, float(gain_tol)),
                       np.full(n, int(max_refine), np.int32))
    # cost estimate for the order: the first run's shortest plan at the grid's middle cell, and the cells
    mid = grid[np.arange(n), (cells - 1) // 2]
    bound = np.where(np.isfinite(dt_cap), dt_cap, timestep.SAFETY * np.where(runnable, crit, 1.0))
    least = config.warm_periods + min(config.accel_periods, steady.ACCEL_MIN_PERIODS) + config.settle_periods
    cost = (least + config.n_measure) * timestep.steps_per_period(mid, bound) * (cells + max_refine)
    order = np.argsort(-cost, kind="stable")
    order = order[runnable[order]]
    static = dict(config=config.static_part(), lanes=lanes, max_runs=log_runs)
    rule = settling_tuple(settling)
    done = n - order.size
    for start in range(0, order.size, queue):
        sel = order[start:start + queue]
        idx = np.concatenate([sel, np.full(queue - sel.size, sel[-1])])  # one shape; the padding is not run
        items = loop.Item(take(models, idx), crit[idx], dt_cap[idx], load[idx], take(spec, idx))
        items = jax.device_put(items, sharding) if sharding is not None else jax.tree_util.tree_map(jnp.asarray,
                                                                                                      items)
        n_items = queue if lanes is None else sel.size  # sharded lanes run their padding (repeats) too
        rec = _queue(items, np.int32(n_items), config.settle_s, rule, config.steady_tol, config.asked_peak_tol,
                     **static)
        b = sel.size
        best = rec.best
        fields = {"frequency_Hz": rec.frequency_Hz, "speed_m_per_s": best.speed_m_per_s,
                  "steadiness": best.steadiness, "status": best.status, "accel_periods": best.accel_periods,
                  "dt_s": best.dt_s, "n_steps": rec.steps, "runs": rec.runs,
                  "log_frequency_Hz": rec.log_frequency_Hz, "log_speed_m_per_s": rec.log_speed_m_per_s,
                  "log_status": rec.log_status, "log_steps": rec.log_steps,
                  "log_accel_periods": rec.log_accel_periods}
        for key, val in fields.items():
            val = np.asarray(val)[:b]
            out[key][sel] = val[:, :max_runs] if key.startswith("log_") else val
        done += b
        if progress is not None:
            progress(done, n)
    out["mass_kg"] = np.asarray(models.total_mass_kg, float)
    return _finish(out, load)


def run_points(designs: Design, push, load_N, frequency_Hz, config=None, *, settling=None,
               batch: int = DEFAULT_BATCH, progress: Callable[[int, int], None] | None = None,
               dt_cap_s=None, hung=None) -> dict:
    """Simulate every operating point i = (designs[i], push[i], load_N[i], frequency_Hz[i]): one run each.

    ``config`` is a :class:`jaxworm.engine.plans.RunConfig` (its ``start``, ``dt_s`` cap, ``n_measure``,
    ``steady_tol`` and start-specific fields); ``settling`` the start-from-rest rule (a
    :class:`jaxworm.engine.plans.Settling` or None: ``config.settle_s`` for every design). ``dt_cap_s``
    (a number or one per point) caps the step of each run below ``config.dt_s`` (both checked against
    the run's critical step): runs that must share a step count per period, such as the differences of
    a gradient, are given one. ``hung``: how each load is applied (:func:`run_items`). Returns numpy arrays
    of shape (n,): ``speed_m_per_s``, ``steadiness`` (the
    relaxation still to come, relative), ``status`` (codes of :data:`jaxworm.engine.observables.STATUS_NAMES`),
    ``mass_kg``, ``n_steps`` (steps the run recorded), ``accel_periods`` (periods a steady start
    accelerated), ``dt_s`` (the run's step), ``power_W`` and ``power_density_W_per_kg``.
    """
    freq = np.atleast_1d(np.asarray(frequency_Hz, float))
    res = run_items(designs, push, load_N, freq[:, None], 1, config, settling=settling, batch=batch,
                    dt_cap_s=dt_cap_s, progress=progress, hung=hung)
    for key in ("frequency_Hz", "runs", "log_frequency_Hz", "log_speed_m_per_s", "log_status", "log_steps",
                "log_accel_periods"):
        res.pop(key)
    return res


def _finish(out, load):
    out["status"] = out["status"].astype(int)
    out["n_steps"] = out["n_steps"].astype(np.int64)
    out["accel_periods"] = out["accel_periods"].astype(int)
    if "runs" in out:
        out["runs"] = out["runs"].astype(int)
        out["log_status"] = out["log_status"].astype(int)
        out["log_steps"] = out["log_steps"].astype(np.int64)
        out["log_accel_periods"] = out["log_accel_periods"].astype(int)
    out["power_W"] = load * out["speed_m_per_s"]
    out["power_density_W_per_kg"] = out["power_W"] / out["mass_kg"]
    return out




def evaluate(designs: Design, push, load_N, frequency_Hz, config: RunConfig | None = None, *,
             batch: int = DEFAULT_BATCH, progress: Callable[[int, int], None] | None = None, settling=None,
             hung=None) -> dict:
    """Simulate every operating point ``i`` = (designs[i], push[i], load_N[i], frequency_Hz[i]): :func:`run_points`."""
    return run_points(designs, push, load_N, frequency_Hz, config, settling=settling, batch=batch, progress=progress,
                      hung=hung)


def broadcast_design(design: Design, n: int) -> Design:
    """A batch of ``n`` copies of ``design`` (leaves of shape (n,))."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x, float), (n,)), design)


def operating_grid(design: Design, loads_N, frequencies_Hz, direction: str = "push", config: RunConfig | None = None,
                   **kw) -> dict:
    """Every (load, frequency) pair for one design; arrays come back with shape (n_loads, n_freqs)
    (``kw``: :func:`run_points`'s, ``hung`` a number)."""
    loads = np.atleast_1d(np.asarray(loads_N, float))
    freqs = np.atleast_1d(np.asarray(frequencies_Hz, float))
    ll, ff = np.meshgrid(loads, freqs, indexing="ij")
    n = ll.size
    res = run_points(broadcast_design(design, n), np.full(n, direction_weight(direction)), ll.ravel(), ff.ravel(),
                     config, **kw)
    shaped = {k: (v.reshape(ll.shape) if isinstance(v, np.ndarray) and v.shape == (n,) else v) for k, v in res.items()}
    shaped["load_N"], shaped["frequency_Hz"] = ll, ff
    return shaped


def critical_time_steps(designs: Design, push) -> np.ndarray:
    """Critical step (s) of every design in a batch (:func:`jaxworm.engine.timestep.critical_time_step`);
    NaN for a design outside the model (:func:`derive_all`), which has none."""
    return np.asarray(derive_all(designs, push)[1], float)
