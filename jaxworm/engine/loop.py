"""The time loop: one step of a run, what a run records, and the loops that repeat it.

Every run is made of the same step (:func:`advance`): the drive and load ramp from the run's clock,
one step of the scheme (:mod:`jaxworm.engine.scheme`), and the clock moved on. What a run keeps is
a recorder's business, not another loop's:

* :class:`Record` keeps the screw position at the last period ends and two sentinels (the most open
  thread flank, the largest screw speed): what a speed and a status are made of;
* :func:`trajectory` keeps the whole state every few steps (time series, the reference comparison).

And the loops: :func:`fixed_run` (a given number of steps: ``lax.scan``, reverse-differentiable, or a
``fori_loop`` of a traced count) and :func:`run_items` (runs planned in periods of their own frequency
with a steady start, :mod:`jaxworm.engine.steady`, worked through by lanes). Nothing outside this
module loops over time steps.

The drive: each period has a whole number N of steps (:mod:`jaxworm.engine.timestep`), so the drive
phase of step i of a period is exactly i / N. Both the drive and the load ramp are cosines of it:
u/U = (1 - cos 2 pi i/N) / 2 = sin^2(pi i/N) (:func:`jaxworm.physics.stack.drive_fraction`), and over
the first period, where the run's step count j equals i, the ramp (1 - cos pi j/N) / 2
(:func:`load_ramp`, a ramp of one period). So one rotation by pi / N per step (four
multiplications, reset to (1, 0) at every period start) gives both, where evaluating them costs a
cosine each: XLA's CPU backend lowers a vector cosine to one call of the C library's scalar cosine per
lane, far dearer than the rest of a step's arithmetic. The rotation's rounding grows by ~6e-17 a
step: ~1e-12 by the end of a period of 20,000 steps (tests/test_integrator.py).

The step index within the period and the ring buffer's slot are carried counters, not ``j mod n``
and ``k mod keep``: under vmap both moduli are per-design integer divisions, which x86 does not
vectorise, and a per-design dynamic index turns the buffer write into a scatter. Counters and a
one-hot select give the same values with neither.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxworm.physics import model as mdl

from . import observables, plans, search, steady
from .observables import PeriodRecord
from .scheme import ACTUATOR, SCHEME, Inputs, System
from .timestep import step_bound, steps_in_period, usable_step

#: The load is ramped in smoothly over this many drive periods (the rotating drive phase gives the
#: ramp of one period only).
RAMP_PERIODS = 1.0


def load_ramp(t_over_period):
    """Smooth 0 -> 1 load ramp over ``RAMP_PERIODS`` periods."""
    r = jnp.clip(t_over_period / RAMP_PERIODS, 0.0, 1.0)
    return 0.5 * (1.0 - jnp.cos(jnp.pi * r))


class DrivePhase(NamedTuple):
    """cos and sin of pi i / N at the step i of a period of N steps, carried from step to step."""

    c: jax.Array
    s: jax.Array


def phase_rotation(n_steps_per_period, dtype=None):
    """(cos, sin) of pi / N: the rotation of one step (computed once a run)."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    a = jnp.pi / jnp.asarray(n_steps_per_period).astype(dtype)
    return jnp.cos(a), jnp.sin(a)


def period_start(dtype=None) -> DrivePhase:
    """The phase of a period's first step, i = 0."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    return DrivePhase(jnp.ones((), dtype), jnp.zeros((), dtype))


def drive_and_ramp(ph: DrivePhase, in_first_period):
    """u/U and the load ramp at phase ``ph``; ``in_first_period``: the run's step count j < N."""
    return ph.s * ph.s, jnp.where(in_first_period, 0.5 * (1.0 - ph.c), 1.0)


def advance_phase(ph: DrivePhase, rotation, ends_period) -> DrivePhase:
    """The phase of the next step: rotated by pi / N, or back to i = 0 after a period's last step."""
    cos_a, sin_a = rotation
    c = ph.c * cos_a - ph.s * sin_a
    s = ph.s * cos_a + ph.c * sin_a
    return DrivePhase(jnp.where(ends_period, 1.0, c), jnp.where(ends_period, 0.0, s))


class RunConstants(NamedTuple):
    """What a run computes once: its steps per period, drive rotation, step, free stroke and step over
    each inertia (loop-invariant: divisions are the step's slowest arithmetic)."""

    n: jax.Array
    rotation: tuple
    dt: jax.Array
    stroke_m: jax.Array
    dt_over_mass: tuple


def run_constants(m, frequency_Hz, n_steps_per_period, system: System = ACTUATOR) -> RunConstants:
    """The :class:`RunConstants` of a run of ``m`` at ``frequency_Hz`` with ``n_steps_per_period`` steps a period."""
    dtype = jnp.result_type(float)
    dt = 1.0 / (frequency_Hz * n_steps_per_period)
    return RunConstants(n_steps_per_period, phase_rotation(n_steps_per_period, dtype), dt,
                        system.stroke(m, frequency_Hz), tuple(dt / mi for mi in system.inertias(m)))


def advance(m, s, load_N, const: RunConstants, ph: DrivePhase, in_first_period, *, scheme=SCHEME, system=ACTUATOR):
    """One step of a run: the drive and the load ramp at phase ``ph``, then the scheme's step."""
    drive, ramp = drive_and_ramp(ph, in_first_period)
    inputs = Inputs(load_N * ramp, drive, const.stroke_m)
    return scheme.step(system, m, s, inputs, const.dt, const.dt_over_mass)


# --- what a run records ------------------------------------------------------------------------------

class Record(NamedTuple):
    """A :class:`PeriodRecord` being filled: a ring buffer of period-end positions and the sentinels."""

    buf: jax.Array
    slot: jax.Array  # where the next period end goes
    k: jax.Array  # period ends recorded
    gap: jax.Array
    vmax: jax.Array


def record_start(keep: int, dtype) -> Record:
    z = jnp.int32(0)
    return Record(jnp.zeros(keep, dtype), z, z, jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype))


def record_step(r: Record, m, s, live=None, system: System = ACTUATOR) -> Record:
    """The sentinels after a step (``live``: the step counts; default every step)."""
    gap = jnp.minimum(r.gap, system.gap(m, s))
    vmax = jnp.maximum(r.vmax, jnp.abs(system.output_speed(m, s)))
    if live is not None:
        gap, vmax = jnp.where(live, gap, r.gap), jnp.where(live, vmax, r.vmax)
    return r._replace(gap=gap, vmax=vmax)


def record_period_end(r: Record, m, s, end, system: System = ACTUATOR) -> Record:
    """The record after a step that ends a recorded period where ``end`` (else unchanged)."""
    keep = r.buf.shape[-1]
    buf = jnp.where(end & (jnp.arange(keep) == r.slot), system.output_position(m, s), r.buf)
    slot = jnp.where(end, jnp.where(r.slot == keep - 1, 0, r.slot + 1), r.slot)
    return Record(buf, slot, r.k + end.astype(jnp.int32), r.gap, r.vmax)


def record_result(r: Record, periods=None) -> PeriodRecord:
    """The :class:`PeriodRecord` of a record (its buffer oldest first; ``periods`` default: those recorded)."""
    keep = r.buf.shape[-1]
    order = jnp.mod(r.slot + jnp.arange(keep), keep)
    return PeriodRecord(r.buf[order], r.k if periods is None else periods, r.gap, r.vmax)


# --- the loops -------------------------------------------------------------------------------------

def fixed_run(m, load_N, frequency_Hz, dt_max_s, *, n_steps, n_keep: int, state=None, record_steps=None,
              scheme=SCHEME, system: System = ACTUATOR) -> tuple[PeriodRecord, object]:
    """Run ``n_steps`` steps at ``frequency_Hz`` with a step of at most ``dt_max_s``; keep the last
    ``n_keep + 1`` period ends. Pure and written for one design: ``vmap`` it over the rest. The
    actuator by default; ``scheme`` and ``system`` (:mod:`jaxworm.engine.scheme`) may be others.

    ``n_steps`` is a python int (a ``lax.scan``, differentiable in reverse mode) or a traced integer
    (a ``lax.fori_loop`` of the same steps, forward only). ``record_steps`` (traced, <= ``n_steps``)
    records only the first ``record_steps`` steps: the record is that of a run of ``record_steps``
    steps, while the state runs on to ``n_steps`` (under ``vmap``, each design its own run length
    without masking every state variable).
    """
    s0 = system.initial(m) if state is None else state
    n = steps_in_period(frequency_Hz, dt_max_s)
    const = run_constants(m, frequency_Hz, n, system)
    dtype = jax.tree_util.tree_leaves(s0)[0].dtype

    def body(carry, j):
        s, ph, rec, i = carry
        s = advance(m, s, load_N, const, ph, j < n, scheme=scheme, system=system)
        live = None if record_steps is None else j < record_steps
        rec = record_step(rec, m, s, live, system)
        period_end = i == n - 1
        ph = advance_phase(ph, const.rotation, period_end)
        rec = record_period_end(rec, m, s, period_end if live is None else period_end & live, system)
        return (s, ph, rec, jnp.where(period_end, 0, i + 1)), None

    init = (s0, period_start(dtype), record_start(n_keep + 1, dtype), jnp.int32(0))
    if isinstance(n_steps, int):
        (s_end, _, rec, _), _ = jax.lax.scan(body, init, jnp.arange(n_steps, dtype=jnp.int32))
    else:
        s_end, _, rec, _ = jax.lax.fori_loop(jnp.int32(0), jnp.asarray(n_steps, jnp.int32),
                                             lambda j, c: body(c, j)[0], init)
    return record_result(rec), s_end


def trajectory(m, load_N, frequency_Hz, *, n_periods: int, steps_per_period: int, record_every: int = 1,
               scheme=SCHEME, system: System = ACTUATOR):
    """Full time series from rest: the state every ``record_every`` steps over ``n_periods`` periods.

    Returns ``(t, states)`` with ``states`` a :class:`~jaxworm.physics.model.State` of arrays. For plots and
    the reference comparison; speeds come from :func:`run_items`, which keeps only period ends.
    """
    if steps_per_period % record_every:
        raise ValueError("record_every must divide steps_per_period")
    n = steps_per_period
    const = run_constants(m, frequency_Hz, n, system)
    total = n_periods * n

    def one(carry, j):
        s, ph = carry
        s = advance(m, s, load_N, const, ph, j < n, scheme=scheme, system=system)
        return (s, advance_phase(ph, const.rotation, jnp.mod(j, n) == n - 1)), None

    def chunk(carry, c):
        js = c * record_every + jnp.arange(record_every)
        carry, _ = jax.lax.scan(one, carry, js)
        return carry, carry[0]

    _, states = jax.lax.scan(chunk, (system.initial(m), period_start()), jnp.arange(total // record_every))
    t = (jnp.arange(total // record_every) + 1) * record_every * const.dt
    return t, states


class Item(NamedTuple):
    """What the queue is given for each of its items (a leading axis on every field): a point and its search.

    ``model`` the point's lumped parameters, ``critical_s`` its critical step, ``dt_cap_s`` its step cap
    (``inf``: none), ``load_N`` its load, ``spec`` its search (:class:`jaxworm.engine.search.Spec`; one
    cell and no refinement: a single run at that frequency).
    """

    model: mdl.Model
    critical_s: jax.Array
    dt_cap_s: jax.Array
    load_N: jax.Array
    spec: search.Spec


class Outcome(NamedTuple):
    """One run's result: its speed, steadiness (the relaxation still to come), status and length."""

    speed_m_per_s: jax.Array
    steadiness: jax.Array
    status: jax.Array
    steps: jax.Array
    accel_periods: jax.Array
    dt_s: jax.Array


class ItemRecord(NamedTuple):
    """What an item keeps: its best usable run (else its worst status), its runs and their log.

    ``best`` is the best usable run's outcome, or where no run was usable the last run's with the worst
    status seen; ``frequency_Hz`` is the best run's frequency (NaN where no run was usable); ``steps`` and ``runs``
    count every run of the item; ``log_frequency_Hz``, ``log_speed_m_per_s`` and ``log_status`` list its
    runs in the order they were made, with ``log_steps`` and ``log_accel_periods`` (padding: NaN, NaN,
    -1, 0, 0).
    """

    best: Outcome
    frequency_Hz: jax.Array
    steps: jax.Array
    runs: jax.Array
    log_frequency_Hz: jax.Array
    log_speed_m_per_s: jax.Array
    log_status: jax.Array
    log_steps: jax.Array
    log_accel_periods: jax.Array
    log_wind_rad: jax.Array


def asked_tol(speed, remaining, best_speed, steady_tol, peak_tol, stall_speed=0.0):
    """The steadiness a run is asked (traced): ``peak_tol`` where the run may be the best of its point's
    runs within its own uncertainty (its speed plus the change still to come is above the best so far,
    or there is none yet), else ``steady_tol``. A run that is slower even so only ranks frequencies in
    its search; the best run's speed is the one reported, and is asked the tighter bound. A run slower
    than ``stall_speed`` (the steadiness test's floor, :data:`jaxworm.engine.observables.ADVANCE_FLOOR_M`
    a period) has stalled: its speed is nothing within that floor, and is asked ``steady_tol``."""
    loses = (speed + jnp.abs(speed) * remaining <= best_speed) | (jnp.abs(speed) < stall_speed)
    return jnp.where(loses, steady_tol, jnp.minimum(steady_tol, peak_tol))


def run_outcome(m, crit, plan: steady.Plan, settled, rec: PeriodRecord, converged, capped, steps, accelerated,
                frequency_Hz, steady_tol, peak_tol, best_speed, n_measure: int) -> Outcome:
    """A finished run's :class:`Outcome` (traced).

    The steadiness ratio of the window's two halves is scaled by the relaxation still to come on the
    design's rotor-coupler time constant, (1 + rho) / (2 (1 - rho)) for the per-half-window contraction
    rho, so that a run still drifting towards its steady speed is ``not_steady`` even when its drift over
    one window is small; a steady start that did not converge, and a start from rest that did not
    settle, are ``not_steady`` too. The relaxation still to come is judged against :func:`asked_tol` of
    ``steady_tol`` and ``peak_tol`` for ``best_speed``, the best of the point's runs before this one
    (NaN: none).
    """
    speed, steadiness = observables.steady_speed(rec, frequency_Hz)
    rho = jnp.exp(-1.0 / (frequency_Hz * plans.coupler_time_constant(m))) ** (n_measure // 2)
    remaining = steadiness * (1.0 + rho) / (2.0 * (1.0 - rho))
    dt = 1.0 / (frequency_Hz * plan.steps_per_period)
    tol = asked_tol(speed, remaining, best_speed, steady_tol, peak_tol, observables.ADVANCE_FLOOR_M * frequency_Hz)
    code = observables.status_code(rec, remaining, usable_step(dt, crit, frequency_Hz), tol)
    unsettled = ~settled | capped | ~converged
    code = jnp.where(unsettled & (code == observables.STATUS["ok"]), observables.STATUS["not_steady"], code)
    return Outcome(speed, remaining, code, steps, accelerated, dt)


def check_outcome(best: Outcome, cold: Outcome, frequency_Hz, steady_tol, peak_tol) -> Outcome:
    """A point's outcome after ``cold``, the run from a cold start at the frequency of its search's best
    run ``best`` (traced; ``RunConfig.confirm``).

    The cold run is what the point reports: the speed a start from rest reaches at that frequency, the
    same run as that operating point alone. The two agree where their speeds differ by at most the
    peak's tolerance (the tighter of ``steady_tol`` and ``peak_tol``) of the best run's speed, or where
    both have stalled (slower than the steadiness test's floor,
    :data:`jaxworm.engine.observables.ADVANCE_FLOOR_M` a period, within which a speed is nothing); where
    they agree and only the best run is settled (``ok``), the best run stands. Where they do not agree,
    the cold run is ``start_dependent`` if it is settled (else it keeps its own status): the search's
    path found another speed at that frequency than a start from rest (two periodic states, the upper
    one reached only by coming from another frequency, or one of the runs not converged that far).
    """
    ok = observables.STATUS["ok"]
    stall = observables.ADVANCE_FLOOR_M * frequency_Hz
    tol = jnp.minimum(steady_tol, peak_tol)
    v, w = best.speed_m_per_s, cold.speed_m_per_s
    agree = (jnp.abs(w - v) <= tol * jnp.abs(v)) | ((jnp.abs(v) < stall) & (jnp.abs(w) < stall))
    flag = ~agree & (cold.status == ok)
    cold = cold._replace(status=jnp.where(flag, observables.STATUS["start_dependent"], cold.status))
    keep_best = agree & (best.status == ok) & (cold.status != ok)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(keep_best, a, b), best, cold)


class _Lane(NamedTuple):
    """One lane of :func:`run_items`: the item it holds, the run it is making, what both have recorded."""

    s: mdl.State
    i: jax.Array  # step within the period
    drive: DrivePhase  # cos and sin of pi i / N
    steps: jax.Array  # steps of the run so far
    record: Record
    progress: steady.Progress
    const: RunConstants
    plan: steady.Plan
    settled: jax.Array  # a start from rest that settles (True for a steady start)
    x: jax.Array  # ln f of the run
    first: jax.Array  # the run starts cold (the load ramps in over its first period)
    check_next: jax.Array  # the item's next run is the cold check of its best run
    search: search.State
    best: Outcome
    best_x: jax.Array
    best_cold: jax.Array  # the best run started cold
    last: Outcome  # the item's last run's outcome
    worst: jax.Array  # the worst status seen
    item_steps: jax.Array
    runs: jax.Array
    log_x: jax.Array
    log_v: jax.Array
    log_code: jax.Array
    log_steps: jax.Array
    log_accel: jax.Array
    log_wind: jax.Array  # (max_runs, 2): the coupler wind-ups at each run's end


class _Running(NamedTuple):
    """What a step of :func:`run_items`'s inner loop changes in a lane: its run's state and clock, what the
    run records and where it is in its plan."""

    s: mdl.State
    i: jax.Array
    drive: DrivePhase
    steps: jax.Array
    record: Record
    progress: steady.Progress


def _tree_where(mask, new, old):
    """``new`` where the lane ``mask`` is True, else ``old`` (leaves with a leading lane axis)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b),
                                  new, old)


def _gather(tree, idx):
    return jax.tree_util.tree_map(lambda x: x[idx], tree)


def run_items(items: Item, config, settle_min, settling, steady_tol, peak_tol, *, lanes: int | None = None,
              n_items=None, max_runs: int = 1) -> ItemRecord:
    """Work through a queue of items, each a point and its search, in ``lanes`` lanes.

    A lane takes an item, makes its runs one after another as its search asks for them
    (:mod:`jaxworm.engine.search`), writes its record and takes the next item of the queue at once (a
    queue sorted longest first keeps every lane busy to the end). Each run is planned in whole periods
    of its own frequency (:func:`jaxworm.engine.plans.plan_run`): the item's first run starts from rest
    (couplers wound to stall torque, motors at rest) and ramps its load in; with ``config.start ==
    "steady"`` every later run starts where the one before ended (at a period end, so at the start of
    its own drive phase) and only re-warms, with ``"rest"`` every run starts from rest. Only the first
    ``n_items`` items are run (traced; default all), so one compiled kernel serves queues of any length
    up to its size; the records of the rest are zero. ``max_runs`` (static) bounds the runs of one item
    (the length of its log).

    Every lane steps on its own (its own step counter, drive phase and load ramp), so an item's record
    is exactly that of the item alone, whatever it is queued or batched with; a lane with nothing left
    to run keeps stepping unrecorded. ``config`` is the static part of a
    :class:`jaxworm.engine.plans.RunConfig`; ``settle_min`` and ``settling`` the start-from-rest rule
    (:func:`jaxworm.engine.plans.plan_run`), ``steady_tol`` the steadiness asked of a run and ``peak_tol``
    that asked of a run that may be its item's best (traced; :func:`asked_tol`).
    """
    keep = config.n_measure + 1
    size = items.load_N.shape[0]
    n_lanes = size if lanes is None else max(1, min(int(lanes), size))
    n_items = jnp.asarray(size if n_items is None else n_items, jnp.int32)
    warm_starts = config.start == "steady"
    dtype = jnp.result_type(float)

    def predicted_wind(c: _Lane, m, x):
        """The coupler wind-ups a warm run at ln f = ``x`` starts with: the item's runs so far, interpolated
        (or extrapolated) in ln f from the two nearest, within [0, the stall wind-ups]; the current ones with
        one run."""
        made = jnp.arange(max_runs) < c.runs
        dist = jnp.where(made, jnp.abs(c.log_x - x), jnp.inf)
        i1 = jnp.argmin(dist)
        i2 = jnp.argmin(jnp.where(jnp.arange(max_runs) == i1, jnp.inf, dist))
        two = c.runs >= 2
        x1, x2 = c.log_x[i1], c.log_x[i2]
        w1, w2 = c.log_wind[i1], c.log_wind[i2]
        span = jnp.where(two & (x2 != x1), x2 - x1, 1.0)
        w = jnp.where(two & (x2 != x1), w1 + (w2 - w1) * (x - x1) / span, w1)
        return jnp.clip(w, 0.0, jnp.stack(mdl.stall_winds(m)))

    def begin_run(c: _Lane, m, it: Item, x, cold):
        """Lane ``c`` set up for a run at ln f = ``x``: from rest where ``cold``, else from where it is,
        its rotors turned to the wind-ups predicted for ``x``."""
        f = jnp.exp(x)
        bound = step_bound(it.dt_cap_s, it.critical_s)
        plan, settled = plans.plan_run(m, f, bound, config.start, config, settle_min, settling, warm=~cold)
        w = predicted_wind(c, m, x)
        warm_s = c.s._replace(ph_d=c.s.th_d + w[0], ph_h=c.s.th_h + w[1])
        s = jax.tree_util.tree_map(lambda a, b: jnp.where(cold, a, b), mdl.initial_state(m, dtype), warm_s)
        progress = steady.start(s, plan)
        # a warm start's acceleration factors start where the last run's ended: its slow modes' rates
        progress = progress._replace(
            g_mean=jnp.where(cold, progress.g_mean, jnp.clip(c.progress.g_mean, progress.g_mean, plan.gamma_max)),
            g_diff=jnp.where(cold, progress.g_diff, jnp.clip(c.progress.g_diff, progress.g_diff, plan.gamma_max)))
        return c._replace(s=s, i=jnp.int32(0), drive=period_start(dtype), steps=jnp.int32(0),
                          record=record_start(keep, dtype), progress=progress,
                          const=run_constants(m, f, plan.steps_per_period), plan=plan, settled=settled, x=x,
                          first=cold, check_next=jnp.zeros((), bool))

    def fresh(m, it: Item):
        """A lane holding item ``it`` before its first run (which :func:`begin_run` then sets up)."""
        st = search.start(it.spec)
        z = jnp.zeros((), dtype)
        none = Outcome(jnp.full((), jnp.nan, dtype), jnp.full((), jnp.inf, dtype), jnp.int32(-1), jnp.int32(0),
                       jnp.int32(0), z)
        s0 = mdl.initial_state(m, dtype)
        plan0 = steady.Plan(*(jnp.zeros((), jnp.int32) if f in ("steps_per_period", "warm", "accel_periods", "settle",
                                                               "max_periods") else z for f in steady.Plan._fields))
        lane = _Lane(s0, jnp.int32(0), period_start(dtype), jnp.int32(0), record_start(keep, dtype),
                     steady.start(s0, plan0), run_constants(m, jnp.ones((), dtype), jnp.int32(1)), plan0,
                     jnp.ones((), bool), st.x_next, jnp.ones((), bool), jnp.zeros((), bool), st,
                     none, jnp.full((), jnp.nan, dtype), jnp.zeros((), bool), none, jnp.int32(-1), jnp.int32(0),
                     jnp.int32(0), jnp.full(max_runs, jnp.nan, dtype), jnp.full(max_runs, jnp.nan, dtype),
                     jnp.full(max_runs, -1, jnp.int32), jnp.zeros(max_runs, jnp.int32), jnp.zeros(max_runs, jnp.int32),
                     jnp.zeros((max_runs, 2), dtype))
        return lane

    def lane_step(r: _Running, m, load, const: RunConstants, plan: steady.Plan, first):
        """One step of one lane's run: the physics and the sentinels."""
        live = r.progress.stage != steady.DONE
        # the load ramps in over the item's first period, from its own step counter
        s = advance(m, r.s, load, const, r.drive, first & (r.steps < plan.steps_per_period))
        return r._replace(s=s, record=record_step(r.record, m, s, live), steps=r.steps + live.astype(jnp.int32))

    def lane_period_end(r: _Running, m, plan: steady.Plan):
        """What happens when a lane ends a period: record, accelerate, move on in the plan (else nothing)."""
        pe = r.i == plan.steps_per_period - 1
        live = r.progress.stage != steady.DONE
        record = record_period_end(r.record, m, r.s, pe & live)
        s, progress = steady.period_end(r.progress, m, r.s, plan, pe, live, config.n_measure)
        return r._replace(s=s, record=record, progress=progress)

    def end_run(c: _Lane, m, it: Item):
        """A lane whose run is done: the run's outcome into the item's record, the search's next step.

        With ``config.confirm``, an item whose search is done and whose best run started warm gets one
        more run, from a cold start at the best run's frequency (:func:`check_outcome`); that run leaves
        the search as it was. A run that ends with its item's search done is that check: a search that
        is done asks for no other run."""
        p = c.progress
        rec = record_result(c.record, jnp.minimum(p.k, c.steps // c.plan.steps_per_period))
        f = jnp.exp(c.x)
        conf = c.search.stage == search.DONE
        # the check is not ranked against the best run but compared with it: it is asked the peak's
        # tolerance (a stalled one the steadiness test's, as any run)
        best_before = jnp.where(conf, jnp.nan, c.best.speed_m_per_s)
        out = run_outcome(m, it.critical_s, c.plan, c.settled, rec, p.converged, p.capped, c.steps, p.accelerated,
                          f, steady_tol, peak_tol, best_before, config.n_measure)
        usable = observables.usable_status(out.status) & jnp.isfinite(out.speed_m_per_s)
        settled = out.status == observables.STATUS["ok"]
        better = ~conf & usable & ~(out.speed_m_per_s <= c.best.speed_m_per_s)  # the first usable run, or a faster one
        best = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), out, c.best)
        checked = check_outcome(best, out, f, steady_tol, peak_tol)
        best = jax.tree_util.tree_map(lambda a, b: jnp.where(conf, a, b), checked, best)
        best_x = jnp.where(better, c.x, c.best_x)
        best_cold = jnp.where(better, c.first, c.best_cold)
        slot = jnp.arange(max_runs) == c.runs
        st = search.next_run(c.search, it.spec, c.x, out.speed_m_per_s, usable, settled)
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(conf, a, b), c.search, st)
        st = st._replace(stage=jnp.where(c.runs + 1 >= max_runs, search.DONE, st.stage))
        check_next = (config.confirm & warm_starts & ~conf & (st.stage == search.DONE) & jnp.isfinite(best_x)
                      & ~best_cold & (c.runs + 1 < max_runs))
        return c._replace(search=st, best=best, best_x=best_x, best_cold=best_cold, check_next=check_next, last=out,
                          worst=jnp.maximum(c.worst, out.status), item_steps=c.item_steps + c.steps,
                          runs=c.runs + 1, log_x=jnp.where(slot, c.x, c.log_x),
                          log_v=jnp.where(slot, out.speed_m_per_s, c.log_v),
                          log_code=jnp.where(slot, out.status, c.log_code),
                          log_steps=jnp.where(slot, c.steps, c.log_steps),
                          log_accel=jnp.where(slot, p.accelerated, c.log_accel),
                          log_wind=jnp.where(slot[:, None], jnp.stack([c.s.ph_d - c.s.th_d, c.s.ph_h - c.s.th_h]),
                                             c.log_wind))

    def item_record(c: _Lane) -> ItemRecord:
        # the best usable run; where none was usable, the last run with the worst status seen
        usable = jnp.isfinite(c.best_x)
        best = jax.tree_util.tree_map(lambda a, b: jnp.where(usable, a, b), c.best, c.last)
        best = best._replace(status=jnp.where(usable, best.status, c.worst))
        return ItemRecord(best, jnp.where(usable, jnp.exp(c.best_x), jnp.nan), c.item_steps, c.runs,
                          jnp.exp(c.log_x), c.log_v, c.log_code, c.log_steps, c.log_accel, c.log_wind)

    def run_until_a_run_ends(c: _Lane, it: Item, active):
        """Step every lane until some active lane's run is done (or none is left running).

        The loop carries only what a step changes (:class:`_Running`); the rest of the lanes, their runs'
        constants and plans among it, are loop-invariant inputs, and the items' searches and logs stay
        outside the loop."""
        def cond(r: _Running):
            done = r.progress.stage == steady.DONE
            return jnp.any(~done) & ~jnp.any(active & done)

        def body(r: _Running):
            # the bookkeeping of period ends runs only on the steps where some lane ends a period (one in
            # hundreds to thousands): its acceleration, divisions and stage logic cost no time otherwise
            r = jax.vmap(lane_step)(r, it.model, it.load_N, c.const, c.plan, c.first)
            ends = r.i == c.plan.steps_per_period - 1
            r = jax.lax.cond(jnp.any(ends), lambda x: jax.vmap(lane_period_end)(x, it.model, c.plan), lambda x: x, r)
            return r._replace(i=jnp.where(ends, 0, r.i + 1), drive=advance_phase(r.drive, c.const.rotation, ends))

        r = jax.lax.while_loop(cond, body, _Running(c.s, c.i, c.drive, c.steps, c.record, c.progress))
        return c._replace(**r._asdict())

    class Queue(NamedTuple):
        lanes: _Lane
        items: Item
        held: jax.Array  # the item each lane holds (``size``: none)
        next: jax.Array  # the next item of the queue to hand out
        out: ItemRecord
        free: jax.Array  # lanes whose item is finished (or that never had one): they take the next items
        again: jax.Array  # lanes whose item's search asks for another run

    def outer_body(q: Queue) -> Queue:
        # free lanes take the next items of the queue (in lane order) and the others whose search goes on
        # start its next run; then run to the next end of a run, move those lanes' searches on and write
        # the finished items
        new = q.next + jnp.cumsum(q.free, dtype=jnp.int32) - 1
        take_new = q.free & (new < n_items)
        fresh_items = _gather(items, jnp.where(take_new, new, 0))
        it = _tree_where(take_new, fresh_items, q.items)
        c = _tree_where(take_new, jax.vmap(fresh)(fresh_items.model, fresh_items), q.lanes)
        checking = ~take_new & c.check_next
        cold = take_new | checking | jnp.full(take_new.shape, not warm_starts)
        x_next = jnp.where(checking, c.best_x, c.search.x_next)
        begun = jax.vmap(begin_run)(c, it.model, it, x_next, cold)
        c = _tree_where(take_new | q.again, begun, c)
        held = jnp.where(take_new, new, jnp.where(q.free, size, q.held))
        active = held < size
        c = c._replace(progress=c.progress._replace(stage=jnp.where(active, c.progress.stage, steady.DONE)))
        nxt = jnp.minimum(q.next + jnp.sum(q.free, dtype=jnp.int32), n_items)

        c = run_until_a_run_ends(c, it, active)
        ended = active & (c.progress.stage == steady.DONE)
        c = _tree_where(ended, jax.vmap(end_run)(c, it.model, it), c)
        finished = ended & (c.search.stage == search.DONE) & ~c.check_next
        rec = jax.vmap(item_record)(c)
        out = jax.tree_util.tree_map(lambda o, r: o.at[jnp.where(finished, held, size)].set(r), q.out, rec)
        return Queue(c, it, held, nxt, out, finished | ~active, ended & ~finished)

    # every lane starts free, holding a blank copy of the first item; the first pass of the loop hands
    # the items out
    lane_items = _gather(items, jnp.zeros(n_lanes, jnp.int32))
    c = jax.vmap(fresh)(lane_items.model, lane_items)
    out = jax.tree_util.tree_map(lambda x: jnp.zeros((size + 1,) + x.shape[1:], x.dtype),
                                 jax.eval_shape(jax.vmap(item_record), c))  # row ``size``: where idle lanes write
    free = jnp.ones(n_lanes, bool)
    q = Queue(c, lane_items, jnp.full(n_lanes, size, jnp.int32), jnp.int32(0), out, free, ~free)
    q = jax.lax.while_loop(lambda q: jnp.any(q.held < size) | (jnp.any(q.free) & (q.next < n_items)), outer_body, q)
    return jax.tree_util.tree_map(lambda o: o[:size], q.out)
