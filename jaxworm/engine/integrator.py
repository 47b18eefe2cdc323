"""Fixed-step semi-implicit integration of the actuator model as a pure jax function.

Scheme: symplectic (semi-implicit) Euler -- velocities from the forces at the current positions,
positions from the new velocities -- with the LuGre bristle states advanced by backward Euler inside
the force evaluation (:mod:`jaxworm.physics.friction`). Every contact and stick/slip switch is a ``jnp.where``,
so one step is branch-free and ``vmap`` batches it.

Each drive period has a whole number N of steps, so ``dt = 1 / (f N)``, the drive phase of a step
is exactly i / N and the screw position is sampled at the end of every whole period; N is the
smallest count whose step does not exceed the ``dt`` asked for. Every run of a batch takes the same
number of steps, i.e. about the same simulated time, whatever its frequency.

Step size: an undamped mode is stable for dt < 2 / omega, a damped one for
dt < 2 (sqrt(1 + zeta^2) - zeta) / omega. Each degree of freedom's frequency is bounded in the spirit
of Gershgorin's theorem on M^-1 K, omega_i^2 <= 2 K_ii / m_i, with every contact at its stiffest
branch and the LuGre bristles at the largest normal load (the thread's coupling of axial position and
turn is left out of the row sums; the measured fastest mode, 5.6e5 rad/s, stays below the bound);
damping adds the bound dt < m_i / c_ii.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxworm.physics import model as mdl
from jaxworm.physics import stack

#: Fraction of the critical step used by default. 0.55 of the damped limit (3.03e-6 s for the
#: prototype) gives 1.67e-6 s, the step every calibration, validation and gradient check was made at;
#: the margin to the limit is still a factor 1.8 (the step-halving test shows the speed converged there).
SAFETY = 0.55
#: The load is ramped in smoothly over this many drive periods.
RAMP_PERIODS = 1.0


def critical_time_step(m: mdl.Model):
    """Largest stable step (s) of the scheme for model ``m`` (see module docstring)."""
    w = m.push
    k_se_max = jnp.max(jnp.stack([stack.polynomial_stiffness(p, m.kse_coefficients, m.blocked_force_N)
                                  for p in (0.0, 0.5 * m.blocked_force_N, m.blocked_force_N)]))
    k_thr = jnp.maximum(m.thread_k1, m.thread_k2)
    n_max = m.blocked_force_N
    lug_t, lug_f = m.thread_lugre, m.face_lugre
    normal_t = n_max / (m.cos_alpha * m.cos_beta)
    k_rot = (k_thr * m.p_m_per_rad**2 + m.k_coupler + lug_f.sigma0_per_m * n_max * m.face_radius_m**2
             + lug_t.sigma0_per_m * normal_t * m.pitch_radius_m**2)
    c_rot = (lug_f.sigma1_s_per_m + lug_f.sigma2_s_per_m) * n_max * m.face_radius_m**2 + (
        lug_t.sigma1_s_per_m + lug_t.sigma2_s_per_m) * normal_t * m.pitch_radius_m**2 + m.c_coupler
    k_diag = jnp.stack([
        m.k_mount + m.k_tube + w * (k_se_max + m.k_hold),
        2.0 * m.k_tube,
        m.k_tube + (1.0 - w) * (k_se_max + m.k_hold),
        m.k_screw + k_thr,
        m.k_screw + k_thr,
        k_thr + m.k_face,
        k_thr + m.k_hold,
        k_se_max + m.k_face,
        k_rot,
        k_rot,
        m.k_coupler,
        m.k_coupler,
    ])
    c_spl = 0.5 * m.spline_friction_N / m.spline_speed_m_per_s
    c_diag = jnp.stack([
        m.c_mount + m.c_tube, 2.0 * m.c_tube, m.c_tube, m.c_screw + m.c_thread + c_spl,
        m.c_screw + m.c_thread + c_spl,
        m.c_thread + m.c_face, m.c_thread + m.c_hold, m.c_stack + m.c_face, c_rot, c_rot,
        m.c_coupler, m.c_coupler,
    ])
    mass = jnp.stack(mdl.inertias(m))
    # Gershgorin: omega_i^2 <= (K_ii + sum_j |K_ij|) / m_i <= 2 K_ii / m_i (each coupling spring's
    # off-diagonal entries are bounded by the diagonal it contributes to)
    return jnp.min(damped_stable_step(2.0 * k_diag, c_diag, mass))


def damped_stable_step(k, c, mass):
    """Largest stable step (s) of symplectic Euler (v first, damping explicit) on m x'' + c x' + k x = 0.

    The step maps (x, v) by A = [[1 - h^2 w^2, h (1 - 2 z w h)], [-h w^2, 1 - 2 z w h]] with
    w^2 = k / m, 2 z w = c / m: det A = 1 - h c / m and tr A = 2 - h^2 w^2 - h c / m, and Jury's test
    gives stability for (w h)^2 + 4 z (w h) < 4, i.e. w h < 2 (sqrt(1 + z^2) - z), and for h < 2 m / c;
    the pure-damping bound is taken as m / c (the damper alone does not overshoot).
    """
    omega = jnp.sqrt(k / mass)
    zeta = c / (2.0 * mass * omega)
    return jnp.minimum(2.0 * (jnp.sqrt(1.0 + zeta**2) - zeta) / omega, jnp.divide(mass, c))


def default_time_step(m: mdl.Model):
    """The step (s) used when none is given: ``SAFETY`` times the critical step."""
    return SAFETY * critical_time_step(m)


def steps_per_period(frequency_Hz, dt_s) -> int:
    """Whole steps per drive period so that the step does not exceed ``dt_s``."""
    return int(math.ceil(1.0 / (float(frequency_Hz) * float(dt_s)) - 1e-9))


def load_ramp(t_over_period):
    """Smooth 0 -> 1 load ramp over ``RAMP_PERIODS`` periods."""
    r = jnp.clip(t_over_period / RAMP_PERIODS, 0.0, 1.0)
    return 0.5 * (1.0 - jnp.cos(jnp.pi * r))


def step(m: mdl.Model, s: mdl.State, *, load_N, drive, stroke_m, dt, dt_over_mass=None) -> mdl.State:
    """One semi-implicit Euler step of length ``dt`` (s).

    ``dt_over_mass`` (dt over each inertia, ordered like :func:`jaxworm.physics.model.inertias`) may be
    computed once outside a loop: a division per degree of freedom and step is otherwise left in the
    loop, and divisions are the slowest arithmetic the step does.
    """
    f, (z_td, z_th, z_fd, z_fh), p_stack = mdl.forces(m, s, load_N=load_N, drive=drive, stroke_m=stroke_m,
                                                      dt=dt)
    if dt_over_mass is None:
        dt_over_mass = [dt / mi for mi in mdl.inertias(m)]
    new_v = [getattr(s, v) + hi * fi for v, fi, hi in zip(mdl.VELOCITIES, f, dt_over_mass)]
    new_y = [getattr(s, y) + dt * v for y, v in zip(mdl.POSITIONS, new_v)]
    return mdl.State(*new_y, *new_v, z_td, z_th, z_fd, z_fh, p_stack)


class PeriodRecord(NamedTuple):
    """What one simulation keeps: the screw position at the last period ends and two sentinels."""

    position_m: jax.Array  # load-point screw position at the last n_keep + 1 period ends, oldest first
    periods: jax.Array  # number of whole drive periods simulated
    min_flank_gap_m: jax.Array  # most open thread flank of either nut over the run (< 0 is a gap)
    max_speed_m_per_s: jax.Array  # largest |screw speed| over the run, a divergence sentinel


def output_position(m: mdl.Model, s: mdl.State):
    """Screw position (m) at the load: driving-side mass pushing, holding-side mass pulling."""
    return m.push * s.y_s1 + (1.0 - m.push) * s.y_s2


def steps_in_period(frequency_Hz, dt_max_s):
    """Whole steps per drive period (traced): the smallest count whose step is <= ``dt_max_s``."""
    return jnp.ceil(1.0 / (frequency_Hz * dt_max_s) - 1e-9).astype(jnp.int32)


def simulate(m: mdl.Model, load_N, frequency_Hz, dt_max_s, *, n_steps, n_keep: int,
             state: mdl.State | None = None, record_steps=None) -> tuple[PeriodRecord, mdl.State]:
    """Run ``n_steps`` steps at ``frequency_Hz`` with a step of at most ``dt_max_s``.

    The step is ``1 / (f N)`` with N whole steps per period, so the drive phase is exact and the
    screw position is sampled at every period end; the last ``n_keep + 1`` samples are kept in a
    ring buffer. A fixed step count for every frequency means a fixed simulated *time*, which is what
    the start-up transient needs. Pure and written for one design: ``vmap`` it over the rest.

    ``n_steps`` is a python int (a ``lax.scan``, differentiable in reverse mode) or a traced integer
    (a ``lax.fori_loop`` of the same steps, forward only): one compiled kernel then serves any run
    length, and under ``vmap`` every design may run its own number of steps.

    ``record_steps`` (traced, <= ``n_steps``) records only the first ``record_steps`` steps: the record
    is that of a run of ``record_steps`` steps, while the state runs on to ``n_steps``. Under ``vmap``,
    a shared ``n_steps`` (the batch's longest run) with a per-design ``record_steps`` gives each design
    its own run length without the per-step masking of every state variable that a per-design loop
    count costs.
    """
    s0 = mdl.initial_state(m) if state is None else state
    n = steps_in_period(frequency_Hz, dt_max_s)
    dt = 1.0 / (frequency_Hz * n)
    stroke = stack.free_stroke_at_frequency(m.free_stroke_m, m.stroke_slope_per_Hz, frequency_Hz)
    keep = n_keep + 1
    dtype = s0.y_A.dtype

    slots = jnp.arange(keep, dtype=jnp.int32)

    # The step index within the period (i) and the ring-buffer slot are carried counters, not
    # ``j mod n`` and ``k mod keep``: under vmap both moduli are per-design integer divisions, which
    # x86 does not vectorise, and a per-design dynamic index turns the buffer write into a scatter.
    # Counters and a one-hot select give the same values with neither.
    def body(carry, j):
        s, buf, i, slot, k, gap, vmax = carry
        phase = i.astype(dtype) / n
        load = load_N * load_ramp(j.astype(dtype) / n)
        s = step(m, s, load_N=load, drive=stack.drive_fraction(phase), stroke_m=stroke, dt=dt)
        dd, dh = flank_deltas(m, s)
        period_end = end = i == n - 1
        if record_steps is None:
            gap = jnp.minimum(gap, jnp.minimum(dd, dh))
            vmax = jnp.maximum(vmax, jnp.abs(output_position_speed(m, s)))
        else:
            live = j < record_steps
            gap = jnp.where(live, jnp.minimum(gap, jnp.minimum(dd, dh)), gap)
            vmax = jnp.where(live, jnp.maximum(vmax, jnp.abs(output_position_speed(m, s))), vmax)
            end = end & live
        buf = jnp.where(end & (slots == slot), output_position(m, s), buf)
        i = jnp.where(period_end, 0, i + 1)
        slot = jnp.where(end, jnp.where(slot == keep - 1, 0, slot + 1), slot)
        return (s, buf, i, slot, k + end.astype(jnp.int32), gap, vmax), None

    zero = jnp.int32(0)
    init = (s0, jnp.zeros(keep, dtype), zero, zero, zero, jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype))
    if isinstance(n_steps, int):
        (s_end, buf, _, _, k, gap, vmax), _ = jax.lax.scan(body, init, jnp.arange(n_steps, dtype=jnp.int32))
    else:
        (s_end, buf, _, _, k, gap, vmax) = jax.lax.fori_loop(
            jnp.int32(0), jnp.asarray(n_steps, jnp.int32), lambda j, c: body(c, j)[0], init)
    order = jnp.mod(k + jnp.arange(keep), keep)  # oldest first
    return PeriodRecord(buf[order], k, gap, vmax), s_end


def flank_deltas(m: mdl.Model, s: mdl.State):
    dd = s.y_d - s.y_s1 + m.p_m_per_rad * s.th_d
    dh = s.y_h - s.y_s2 + m.p_m_per_rad * s.th_h
    return dd, dh


def output_position_speed(m: mdl.Model, s: mdl.State):
    """Screw speed (m/s) at the load point."""
    return m.push * s.v_s1 + (1.0 - m.push) * s.v_s2


def trajectory(m: mdl.Model, load_N, frequency_Hz, *, n_periods: int, steps_per_period: int,
               record_every: int = 1):
    """Full time series: the state every ``record_every`` steps over ``n_periods`` periods.

    Returns ``(t, states)`` with ``states`` a :class:`~jaxworm.physics.model.State` of arrays. For plots and
    the reference comparison; sweeps use :func:`simulate_periods`, which keeps only period ends.
    """
    if steps_per_period % record_every:
        raise ValueError("record_every must divide steps_per_period")
    n = steps_per_period
    dt = 1.0 / (frequency_Hz * n)
    stroke = stack.free_stroke_at_frequency(m.free_stroke_m, m.stroke_slope_per_Hz, frequency_Hz)
    total = n_periods * n

    def one(s, j):
        phase = jnp.mod(j, n) / n
        load = load_N * load_ramp(j / n)
        return step(m, s, load_N=load, drive=stack.drive_fraction(phase), stroke_m=stroke, dt=dt), None

    def chunk(s, c):
        js = c * record_every + jnp.arange(record_every)
        s, _ = jax.lax.scan(one, s, js)
        return s, s

    _, states = jax.lax.scan(chunk, mdl.initial_state(m), jnp.arange(total // record_every))
    t = (jnp.arange(total // record_every) + 1) * record_every * dt
    return t, states


# --- runs that start near their periodic steady state ---------------------------------------------

class Plan(NamedTuple):
    """How one run is laid out, in whole periods of its own drive frequency (traced integers).

    The run warms up for ``warm`` periods (the load ramps in over the first). Then, for a steady
    start (``max_rounds`` > 0), it makes rounds of three blocks of ``block`` periods: after each
    round the slow coupler wind-up is extrapolated to its limit (:func:`extrapolated_jump`) and
    both rotors are shifted there. Rounds go on while the jump exceeds ``jump_tol_rad``, at most
    ``max_rounds`` of them; a round whose relaxation is too slow to extrapolate from its blocks
    doubles the block length for the next. Then ``settle`` periods, then the measuring window.
    Every field may differ between the lanes of a batch.
    """

    steps_per_period: jax.Array
    warm: jax.Array
    block: jax.Array
    max_rounds: jax.Array
    settle: jax.Array
    jump_tol_rad: jax.Array
    max_periods: jax.Array

    def least_periods(self, n_measure):
        """Periods of the shortest run the plan allows (the cost estimate for ordering runs)."""
        return self.warm + 3 * self.block * jnp.minimum(self.max_rounds, 1) + self.settle + n_measure


#: Largest accepted contraction of the slow wind-up per block: closer to 1 the extrapolation
#: divides by ~(1 - q) and amplifies the period-to-period scatter of the block means.
MAX_BLOCK_RATIO = 0.95
#: Longest block (periods) a round may grow to.
MAX_BLOCK_PERIODS = 64


def extrapolated_jump(b0, b1, b2):
    """Shift (rad) that moves a first-order relaxation from the end of block 2 to its limit.

    ``b0, b1, b2`` are the means of a slowly relaxing variable over three consecutive, equally long
    blocks. For x(t) = L + A exp(-t / tau) the differences of block means form a geometric series of
    ratio q = exp(-T_b / tau) = (b2 - b1) / (b1 - b0) (Aitken's delta-squared), the limit is
    L = b2 + (b2 - b1) q / (1 - q), and the value at the end of block 2 lies at
    (b2 - L) q lambda / (1 - q) from L, lambda = -ln q (the mean of exp over a block against its end
    value). The jump is L minus that end value. It is refused (0) unless 0 < q < MAX_BLOCK_RATIO: an
    oscillating or non-contracting sequence is not a first-order relaxation, and the run then
    relaxes on its own dynamics.

    Returns ``(jump, q, accepted)``.
    """
    d1 = b1 - b0
    d2 = b2 - b1
    safe = jnp.where(d1 == 0.0, 1.0, d1)
    q = jnp.where(d1 == 0.0, 0.0, d2 / safe)
    ok = (q > 0.0) & (q < MAX_BLOCK_RATIO)
    qs = jnp.where(ok, q, 0.5)
    lam = -jnp.log(qs)
    jump = d2 * qs * qs * lam / (1.0 - qs) ** 2
    return jnp.where(ok, jump, 0.0), q, ok


class LaneRecord(NamedTuple):
    """What a planned run keeps: the period record, its length and its slow-mode measurements."""

    period: PeriodRecord
    steps: jax.Array  # steps the run recorded (it ends when its measuring window is full)
    block_ratio: jax.Array  # per-block contraction of the last accepted extrapolation (nan if none)
    block_periods: jax.Array  # the block length of that extrapolation
    rounds: jax.Array  # extrapolation rounds made
    capped: jax.Array  # the run reached max_periods before its window was full


_WARM, _JUMP, _SETTLE, _MEASURE, _DONE = 0, 1, 2, 3, 4


class _Lane(NamedTuple):
    s: mdl.State
    buf: jax.Array
    i: jax.Array  # step within the period
    slot: jax.Array
    k: jax.Array  # periods completed
    phase: jax.Array
    in_phase: jax.Array  # periods completed in this phase (warm, settle, measure) or block (jump)
    gap: jax.Array
    vmax: jax.Array
    acc: jax.Array
    blk: jax.Array
    b0: jax.Array
    b1: jax.Array
    block: jax.Array
    rounds: jax.Array
    ratio: jax.Array
    ratio_block: jax.Array
    steps: jax.Array
    capped: jax.Array


def simulate_planned(models: mdl.Model, load_N, frequency_Hz, plans: Plan, *, n_keep: int, lanes: int | None = None,
                     n_runs=None):
    """Run a queue of planned runs (leading axis on every argument); see :class:`Plan`.

    ``lanes`` runs step side by side (default: every run of the queue at once). When a lane's
    measuring window is full (or its ``max_periods`` is reached) its record is written out and, while
    the queue holds runs, the lane takes the next one at once (a queue sorted longest first keeps
    every lane busy to the end, where lanes of a fixed batch would wait for the batch's longest run).
    Only the first ``n_runs`` runs of the queue are run (traced; default all), so one compiled kernel
    serves queues of any length up to its size; the records of the rest are zero.

    Every lane steps on its own (its own step counter, drive phase and load ramp), so a run's record
    is exactly that of the run alone, whatever it is queued or batched with; a lane with nothing
    left to run keeps stepping unrecorded (no masking of the state is needed). The slow variable is
    the mean coupler wind-up of the two motors, phi - theta; each extrapolation shifts both rotors by
    the same angle (the rotor speeds follow within a millisecond, their own time constant
    J / (dT/domega)). Returns a :class:`LaneRecord` per run of the queue.
    """
    keep = n_keep + 1
    size = load_N.shape[0]
    n_lanes = size if lanes is None else max(1, min(int(lanes), size))
    n_runs = jnp.asarray(size if n_runs is None else n_runs, jnp.int32)

    def init(m, plan):
        s0 = mdl.initial_state(m)
        dtype = s0.y_A.dtype
        z, f0 = jnp.int32(0), jnp.zeros((), dtype)
        return _Lane(s0, jnp.zeros(keep, dtype), z, z, z, jnp.int32(_WARM), z, jnp.asarray(jnp.inf, dtype), f0, f0, z,
                     f0, f0, plan.block, z, jnp.asarray(jnp.nan, dtype), plan.block, z, jnp.zeros((), bool))

    def constants(m, f, plan):
        # loop-invariant per-run values, computed once a run: divisions are the step's slowest arithmetic
        dtype = jnp.result_type(float)
        n = plan.steps_per_period
        dt = 1.0 / (f * n)
        return (1.0 / n.astype(dtype), dt, stack.free_stroke_at_frequency(m.free_stroke_m, m.stroke_slope_per_Hz, f),
                tuple(dt / mi for mi in mdl.inertias(m)))

    def lane_step(c: _Lane, m, load, plan, const):
        """One step of one lane: the physics, the sentinels and the slow-variable sum."""
        dtype = c.s.y_A.dtype
        inv_n, dt, stroke, h_over_m = const
        live = c.phase != _DONE
        # the run's own step counter times the load ramp: a lane's steps are its run's, from its start
        s = step(m, c.s, load_N=load * load_ramp(c.steps.astype(dtype) * inv_n),
                 drive=stack.drive_fraction(c.i * inv_n), stroke_m=stroke, dt=dt, dt_over_mass=h_over_m)
        dd, dh = flank_deltas(m, s)
        gap = jnp.where(live, jnp.minimum(c.gap, jnp.minimum(dd, dh)), c.gap)
        vmax = jnp.where(live, jnp.maximum(c.vmax, jnp.abs(output_position_speed(m, s))), c.vmax)
        acc = c.acc + jnp.where(c.phase == _JUMP, 0.5 * (s.ph_d - s.th_d + s.ph_h - s.th_h), 0.0)
        return c._replace(s=s, gap=gap, vmax=vmax, acc=acc, steps=c.steps + live.astype(jnp.int32))

    def period_end(c: _Lane, m, plan):
        """What happens when a lane ends a period: record, extrapolate, change phase (else: nothing)."""
        dtype = c.s.y_A.dtype
        n = plan.steps_per_period
        s = c.s
        live = c.phase != _DONE
        pe = c.i == n - 1  # this step ends a period
        end = pe & live
        buf = jnp.where(end & (jnp.arange(keep) == c.slot), output_position(m, s), c.buf)
        slot = jnp.where(end, jnp.where(c.slot == keep - 1, 0, c.slot + 1), c.slot)

        # the slow-variable blocks of the jump phase
        jumping = c.phase == _JUMP
        block_done = jumping & pe & (c.in_phase == c.block - 1)
        mean = c.acc / (c.block * n).astype(dtype)  # the block may have grown: not a constant
        third = block_done & (c.blk == 2)
        jump, q, ok = extrapolated_jump(c.b0, c.b1, mean)
        shift = jnp.where(third, jump, 0.0)
        s = s._replace(ph_d=s.ph_d + shift, ph_h=s.ph_h + shift)
        rounds = c.rounds + third.astype(jnp.int32)
        ratio = jnp.where(third & ok, q, c.ratio)
        ratio_block = jnp.where(third & ok, c.block, c.ratio_block)
        too_slow = third & (q >= MAX_BLOCK_RATIO)
        block = jnp.where(too_slow, jnp.minimum(2 * c.block, MAX_BLOCK_PERIODS), c.block)
        # a round ends the jump phase when its jump was small, it could not extrapolate (and not
        # because the blocks were too short), or the rounds are used up
        stop = third & ((ok & (jnp.abs(jump) < plan.jump_tol_rad)) | (~ok & ~too_slow) | (rounds >= plan.max_rounds))
        b0 = jnp.where(block_done & (c.blk == 0), mean, c.b0)
        b1 = jnp.where(block_done & (c.blk == 1), mean, c.b1)
        blk = jnp.where(block_done, jnp.where(c.blk == 2, 0, c.blk + 1), c.blk)
        acc = jnp.where(block_done, 0.0, c.acc)

        # phases advance at period ends
        in_phase = jnp.where(pe, c.in_phase + 1, c.in_phase)
        in_phase = jnp.where(block_done, 0, in_phase)
        k = c.k + pe.astype(jnp.int32)
        phase = c.phase
        to_jump = pe & (phase == _WARM) & (in_phase >= plan.warm) & (plan.max_rounds > 0)
        to_settle = (pe & (phase == _WARM) & (in_phase >= plan.warm) & (plan.max_rounds <= 0)) | stop
        phase = jnp.where(to_jump, _JUMP, jnp.where(to_settle, _SETTLE, phase))
        in_phase = jnp.where(to_jump | to_settle, 0, in_phase)
        to_measure = pe & (phase == _SETTLE) & (in_phase >= plan.settle)
        phase = jnp.where(to_measure, _MEASURE, phase)
        in_phase = jnp.where(to_measure, 0, in_phase)
        full = pe & (phase == _MEASURE) & (in_phase >= n_keep)
        cap = pe & (k >= plan.max_periods) & ~full
        phase = jnp.where((full | cap) & live, _DONE, phase)
        capped = c.capped | (cap & live)
        return c._replace(s=s, buf=buf, slot=slot, k=k, phase=phase, in_phase=in_phase, acc=acc, blk=blk, b0=b0,
                          b1=b1, block=block, rounds=rounds, ratio=ratio, ratio_block=ratio_block, capped=capped)

    def record(c: _Lane, plan):
        """A finished lane's record (the ring buffer oldest first)."""
        order = jnp.mod(c.slot + jnp.arange(keep), keep)
        period = PeriodRecord(c.buf[order], jnp.minimum(c.k, c.steps // plan.steps_per_period), c.gap, c.vmax)
        return LaneRecord(period, c.steps, c.ratio, c.ratio_block, c.rounds, c.capped)

    def gather(tree, idx):
        return jax.tree_util.tree_map(lambda x: x[idx], tree)

    def where_lane(mask, new, old):
        return jax.tree_util.tree_map(lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b),
                                      new, old)

    def load_runs(idx):
        """Lanes set up for the runs ``idx`` of the queue: model, load, plan, constants, fresh state."""
        m, plan = gather(models, idx), gather(plans, idx)
        return m, load_N[idx], plan, jax.vmap(constants)(m, frequency_Hz[idx], plan), jax.vmap(init)(m, plan)

    first = jnp.arange(n_lanes, dtype=jnp.int32)
    lane_m, lane_load, lane_plan, consts, c = load_runs(first)
    run = jnp.where(first < n_runs, first, size)  # the run each lane holds; ``size``: none
    c = c._replace(phase=jnp.where(run < size, c.phase, _DONE))
    dtype = c.s.y_A.dtype
    zero_i, zero_f = jnp.zeros(size + 1, jnp.int32), jnp.zeros(size + 1, dtype)
    out = LaneRecord(PeriodRecord(jnp.zeros((size + 1, keep), dtype), zero_i, zero_f, zero_f), zero_i, zero_f,
                     zero_i, zero_i, jnp.zeros(size + 1, bool))  # row ``size``: where idle lanes write

    def run_until_a_lane_finishes(c, lane_m, lane_load, lane_plan, consts, active):
        """Step every lane until some active lane finishes its run (or none is left running)."""
        def cond(c):
            return jnp.any(c.phase != _DONE) & ~jnp.any(active & (c.phase == _DONE))

        def body(c):
            # the bookkeeping of period ends runs only on the steps where some lane ends a period (one in
            # hundreds to thousands): its extrapolation, divisions and phase logic cost no time otherwise
            c = jax.vmap(lane_step)(c, lane_m, lane_load, lane_plan, consts)
            ends = c.i == lane_plan.steps_per_period - 1
            c = jax.lax.cond(jnp.any(ends), lambda x: jax.vmap(period_end)(x, lane_m, lane_plan), lambda x: x, c)
            return c._replace(i=jnp.where(ends, 0, c.i + 1))

        return jax.lax.while_loop(cond, body, c)

    def outer_cond(x):
        return jnp.any(x[5] < size)

    def outer_body(x):
        # run to the next finish, write the finished lanes' records, give them the next runs of the queue
        c, lane_m, lane_load, lane_plan, consts, run, nxt, out = x
        c = run_until_a_lane_finishes(c, lane_m, lane_load, lane_plan, consts, run < size)
        finished = (run < size) & (c.phase == _DONE)
        rec = jax.vmap(record)(c, lane_plan)
        out = jax.tree_util.tree_map(lambda o, r: o.at[jnp.where(finished, run, size)].set(r), out, rec)
        new = nxt + jnp.cumsum(finished, dtype=jnp.int32) - 1  # in lane order
        take_new = finished & (new < n_runs)
        fresh = load_runs(jnp.where(take_new, new, 0))
        lane_m, lane_load, lane_plan, consts, c = where_lane(take_new, fresh, (lane_m, lane_load, lane_plan, consts, c))
        run = jnp.where(take_new, new, jnp.where(finished, size, run))
        nxt = jnp.minimum(nxt + jnp.sum(finished, dtype=jnp.int32), n_runs)
        return c, lane_m, lane_load, lane_plan, consts, run, nxt, out

    nxt = jnp.minimum(jnp.int32(n_lanes), n_runs)
    x = jax.lax.while_loop(outer_cond, outer_body, (c, lane_m, lane_load, lane_plan, consts, run, nxt, out))
    return jax.tree_util.tree_map(lambda o: o[:size], x[-1])
