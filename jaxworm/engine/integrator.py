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
#: Fewest steps in a drive period that resolve the drive: with fewer a run's status is
#: ``step_too_large`` (the prototype's step takes 4,400 at 135 Hz; 50 are reached only above 12 kHz).
MIN_STEPS_PER_PERIOD = 50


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


def usable_step(dt, critical_dt, frequency_Hz):
    """Whether a run's step is usable: within the stability limit ``critical_dt`` and leaving at least
    :data:`MIN_STEPS_PER_PERIOD` steps in a drive period (traced)."""
    return (dt <= critical_dt) & (1.0 / (frequency_Hz * dt) >= MIN_STEPS_PER_PERIOD - 1e-6)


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


class DrivePhase(NamedTuple):
    """cos and sin of pi i / N at the step i of a period of N steps, carried from step to step.

    Both the drive and the load ramp are cosines of the step's phase: u/U = (1 - cos 2 pi i/N) / 2
    = sin^2(pi i/N) (:func:`jaxworm.physics.stack.drive_fraction`), and over the first period, where
    the run's step count j equals i, the ramp (1 - cos pi j/N) / 2 (:func:`load_ramp`, whose ramp
    lasts ``RAMP_PERIODS`` = 1 period). So one rotation by pi / N per step (four multiplications,
    reset to (1, 0) at every period start) gives both, where evaluating them costs a cosine each:
    XLA's CPU backend lowers a vector cosine to one call of the C library's scalar cosine per lane,
    and the step's three cosines took a third of its time. The rotation's rounding grows by ~6e-17 a
    step: ~1e-12 by the end of a period of 20,000 steps (tests/test_integrator.py).
    """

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
    if RAMP_PERIODS != 1.0:  # pragma: no cover  (the identity below is for a one-period ramp)
        raise NotImplementedError("the rotating drive phase assumes a load ramp of one period")
    return ph.s * ph.s, jnp.where(in_first_period, 0.5 * (1.0 - ph.c), 1.0)


def advance_phase(ph: DrivePhase, rotation, ends_period) -> DrivePhase:
    """The phase of the next step: rotated by pi / N, or back to i = 0 after a period's last step."""
    cos_a, sin_a = rotation
    c = ph.c * cos_a - ph.s * sin_a
    s = ph.s * cos_a + ph.c * sin_a
    return DrivePhase(jnp.where(ends_period, 1.0, c), jnp.where(ends_period, 0.0, s))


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
    rotation = phase_rotation(n, dtype)

    def body(carry, j):
        s, ph, buf, i, slot, k, gap, vmax = carry
        drive, ramp = drive_and_ramp(ph, j < n)
        s = step(m, s, load_N=load_N * ramp, drive=drive, stroke_m=stroke, dt=dt)
        dd, dh = flank_deltas(m, s)
        period_end = end = i == n - 1
        ph = advance_phase(ph, rotation, period_end)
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
        return (s, ph, buf, i, slot, k + end.astype(jnp.int32), gap, vmax), None

    zero = jnp.int32(0)
    init = (s0, period_start(dtype), jnp.zeros(keep, dtype), zero, zero, zero, jnp.asarray(jnp.inf, dtype),
            jnp.zeros((), dtype))
    if isinstance(n_steps, int):
        (s_end, _, buf, _, _, k, gap, vmax), _ = jax.lax.scan(body, init, jnp.arange(n_steps, dtype=jnp.int32))
    else:
        (s_end, _, buf, _, _, k, gap, vmax) = jax.lax.fori_loop(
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

    rotation = phase_rotation(n)

    def one(carry, j):
        s, ph = carry
        drive, ramp = drive_and_ramp(ph, j < n)
        s = step(m, s, load_N=load_N * ramp, drive=drive, stroke_m=stroke, dt=dt)
        return (s, advance_phase(ph, rotation, jnp.mod(j, n) == n - 1)), None

    def chunk(carry, c):
        js = c * record_every + jnp.arange(record_every)
        carry, _ = jax.lax.scan(one, carry, js)
        return carry, carry[0]

    _, states = jax.lax.scan(chunk, (mdl.initial_state(m), period_start()), jnp.arange(total // record_every))
    t = (jnp.arange(total // record_every) + 1) * record_every * dt
    return t, states


# --- runs driven to their periodic steady state ------------------------------------------------------

class Plan(NamedTuple):
    """How one run is laid out, in whole periods of its own drive frequency (traced).

    The run warms up for ``warm`` periods (the load ramps in over the first). Then, for a steady
    start (``accel_periods`` > 0), the slow coupler wind-ups are driven to their periodic state by
    projective acceleration (see :func:`simulate_planned`) for at most ``accel_periods`` periods,
    until a period's shift of the wind-ups would be below ``tol_rad``; the acceleration factor starts
    at ``gamma0`` and stays within [1, ``gamma_max``]. Then ``settle`` periods, then the measuring
    window. A run is cut at ``max_periods``. Every field may differ between the lanes of a batch.
    """

    steps_per_period: jax.Array
    warm: jax.Array
    accel_periods: jax.Array
    tol_rad: jax.Array
    gamma0: jax.Array
    gamma_max: jax.Array
    settle: jax.Array
    max_periods: jax.Array

    def least_periods(self, n_measure):
        """Periods of the shortest run the plan allows (the cost estimate for ordering runs)."""
        return self.warm + jnp.minimum(self.accel_periods, ACCEL_MIN_PERIODS) + self.settle + n_measure


#: Contraction per period that an acceleration factor is set for.
ACCEL_TARGET = 0.5
#: Ratios of successive own changes within this of 1 count as an even drift.
ACCEL_DRIFT = 0.05
#: Largest growth of an acceleration factor from one period to the next.
ACCEL_GROWTH = 1.5
#: Largest shift of a wind-up in one period, in stall wind-ups T_b / k_c (a bound on the damage of a
#: bad estimate: the nuts' clamping can be lost when a wind-up falls too far at once).
ACCEL_CAP = 0.05
#: Fewest accelerated periods before the tolerance may end the acceleration.
ACCEL_MIN_PERIODS = 3


def acceleration_factor(change, previous, gamma, gamma_max):
    """New projective-acceleration factor of a slow mode from its own changes over two periods.

    Under the factor ``gamma`` a first-order relaxation of contraction q per period has successive
    own changes in the ratio r = 1 - gamma (1 - q), so 1 - q = (1 - r) / gamma, and the factor that
    gives the contraction ``ACCEL_TARGET`` is gamma (1 - ACCEL_TARGET) / (1 - r). An even drift (r
    within ``ACCEL_DRIFT`` of 1) sets no bound; a relaxation that speeds up (r above that: not
    first order, e.g. a nut's clamping giving way) falls back to 1, no acceleration. The factor grows
    by at most ``ACCEL_GROWTH`` per period and stays in [1, ``gamma_max``]; with no previous change
    (the first accelerated period) it is kept.
    """
    seen = previous != 0.0
    r = change / jnp.where(seen, previous, 1.0)
    drift = r > 1.0 - ACCEL_DRIFT
    want = jnp.where(drift, jnp.inf, gamma * (1.0 - ACCEL_TARGET) / jnp.where(drift, 1.0, 1.0 - r))
    want = jnp.where(r > 1.0 + ACCEL_DRIFT, 1.0, want)
    return jnp.where(seen, jnp.clip(jnp.minimum(want, ACCEL_GROWTH * gamma), 1.0, gamma_max), gamma)


class LaneRecord(NamedTuple):
    """What a planned run keeps: the period record, its length and how its acceleration ended."""

    period: PeriodRecord
    steps: jax.Array  # steps the run recorded (it ends when its measuring window is full)
    accel_periods: jax.Array  # periods accelerated
    converged: jax.Array  # the acceleration ended within its tolerance (True for a run without one)
    capped: jax.Array  # the run reached max_periods before its window was full


_WARM, _ACCEL, _SETTLE, _MEASURE, _DONE = 0, 1, 2, 3, 4


class _Lane(NamedTuple):
    s: mdl.State
    buf: jax.Array
    i: jax.Array  # step within the period
    drive: DrivePhase  # cos and sin of pi i / N
    slot: jax.Array
    k: jax.Array  # periods completed
    phase: jax.Array
    in_phase: jax.Array  # periods completed in this phase
    gap: jax.Array
    vmax: jax.Array
    w0_d: jax.Array  # coupler wind-ups at the last period end, after its shift
    w0_h: jax.Array
    g_mean: jax.Array  # acceleration factors of the wind-ups' mean and half difference
    g_diff: jax.Array
    c_mean: jax.Array  # their own changes over the last accelerated period
    c_diff: jax.Array
    accelerated: jax.Array
    converged: jax.Array
    steps: jax.Array
    capped: jax.Array


class _RunConstants(NamedTuple):
    """What a planned run computes once: its drive rotation, step, free stroke and step over each inertia."""

    rotation: tuple
    dt: jax.Array
    stroke_m: jax.Array
    dt_over_mass: tuple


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
    left to run keeps stepping unrecorded (no masking of the state is needed).

    The steady start is projective integration of the slow variables, the two coupler wind-ups
    phi - theta (the HUSM rotors lag their nuts on the torsion springs, time constants of 0.01 s to
    seconds against drive periods of milliseconds; everything else settles within a few periods).
    The full dynamics run every step; at each period end the wind-ups' own change over that period
    is taken ``gamma`` times (both rotors shifted by ``gamma - 1`` times it), for the wind-ups' mean
    and half difference apart, each with a factor set from its own last two changes
    (:func:`acceleration_factor`). A periodic state has no change over a period, so the shifts
    vanish there and the state the run reaches is the dynamics' own, not an estimate; the
    acceleration only takes the slow modes there sooner (a mode of contraction q per period
    contracts by 1 - gamma (1 - q)). It ends when a period's shift of both modes would be below
    ``tol_rad`` (after at least ``ACCEL_MIN_PERIODS`` periods), or after ``accel_periods`` periods,
    not converged. Returns a :class:`LaneRecord` per run of the queue.
    """
    keep = n_keep + 1
    size = load_N.shape[0]
    n_lanes = size if lanes is None else max(1, min(int(lanes), size))
    n_runs = jnp.asarray(size if n_runs is None else n_runs, jnp.int32)

    def init(m, plan):
        s0 = mdl.initial_state(m)
        dtype = s0.y_A.dtype
        z, f0 = jnp.int32(0), jnp.zeros((), dtype)
        g0 = jnp.asarray(plan.gamma0, dtype)
        return _Lane(s0, jnp.zeros(keep, dtype), z, period_start(dtype), z, z, jnp.int32(_WARM), z,
                     jnp.asarray(jnp.inf, dtype), f0,
                     s0.ph_d - s0.th_d, s0.ph_h - s0.th_h, g0, g0, f0, f0, z, plan.accel_periods <= 0, z,
                     jnp.zeros((), bool))

    def constants(m, f, plan):
        # loop-invariant per-run values, computed once a run: divisions are the step's slowest arithmetic
        dtype = jnp.result_type(float)
        n = plan.steps_per_period
        dt = 1.0 / (f * n)
        return _RunConstants(phase_rotation(n, dtype), dt,
                             stack.free_stroke_at_frequency(m.free_stroke_m, m.stroke_slope_per_Hz, f),
                             tuple(dt / mi for mi in mdl.inertias(m)))

    def lane_step(c: _Lane, m, load, plan, const):
        """One step of one lane: the physics and the sentinels."""
        dt, stroke, h_over_m = const.dt, const.stroke_m, const.dt_over_mass
        live = c.phase != _DONE
        # the run's own step counter sets the load ramp: a lane's steps are its run's, from its start
        drive, ramp = drive_and_ramp(c.drive, c.steps < plan.steps_per_period)
        s = step(m, c.s, load_N=load * ramp, drive=drive, stroke_m=stroke, dt=dt, dt_over_mass=h_over_m)
        dd, dh = flank_deltas(m, s)
        gap = jnp.where(live, jnp.minimum(c.gap, jnp.minimum(dd, dh)), c.gap)
        vmax = jnp.where(live, jnp.maximum(c.vmax, jnp.abs(output_position_speed(m, s))), c.vmax)
        return c._replace(s=s, gap=gap, vmax=vmax, steps=c.steps + live.astype(jnp.int32))

    def period_end(c: _Lane, m, plan):
        """What happens when a lane ends a period: record, accelerate, change phase (else: nothing)."""
        n = plan.steps_per_period
        s = c.s
        live = c.phase != _DONE
        pe = c.i == n - 1  # this step ends a period
        end = pe & live
        buf = jnp.where(end & (jnp.arange(keep) == c.slot), output_position(m, s), c.buf)
        slot = jnp.where(end, jnp.where(c.slot == keep - 1, 0, c.slot + 1), c.slot)

        # projective acceleration of the wind-ups' mean and half difference
        accel = pe & (c.phase == _ACCEL)
        wd, wh = s.ph_d - s.th_d, s.ph_h - s.th_h
        ch_mean = 0.5 * ((wd - c.w0_d) + (wh - c.w0_h))
        ch_diff = 0.5 * ((wd - c.w0_d) - (wh - c.w0_h))
        g_mean = jnp.where(accel, acceleration_factor(ch_mean, c.c_mean, c.g_mean, plan.gamma_max), c.g_mean)
        g_diff = jnp.where(accel, acceleration_factor(ch_diff, c.c_diff, c.g_diff, plan.gamma_max), c.g_diff)
        cap = ACCEL_CAP * m.stall_torque_Nm / m.k_coupler
        sh_mean = jnp.where(accel, jnp.clip((g_mean - 1.0) * ch_mean, -cap, cap), 0.0)
        sh_diff = jnp.where(accel, jnp.clip((g_diff - 1.0) * ch_diff, -cap, cap), 0.0)
        s = s._replace(ph_d=s.ph_d + sh_mean + sh_diff, ph_h=s.ph_h + sh_mean - sh_diff)
        w0_d = jnp.where(pe, wd + sh_mean + sh_diff, c.w0_d)
        w0_h = jnp.where(pe, wh + sh_mean - sh_diff, c.w0_h)
        c_mean, c_diff = jnp.where(accel, ch_mean, c.c_mean), jnp.where(accel, ch_diff, c.c_diff)
        accelerated = c.accelerated + accel.astype(jnp.int32)
        small = jnp.maximum(g_mean * jnp.abs(ch_mean), g_diff * jnp.abs(ch_diff)) < plan.tol_rad
        met = accel & (accelerated >= ACCEL_MIN_PERIODS) & small
        accel_done = met | (accel & (accelerated >= plan.accel_periods))

        # phases advance at period ends
        in_phase = jnp.where(pe, c.in_phase + 1, c.in_phase)
        k = c.k + pe.astype(jnp.int32)
        phase = c.phase
        warm_done = pe & (phase == _WARM) & (in_phase >= plan.warm)
        to_accel = warm_done & (plan.accel_periods > 0)
        to_settle = (warm_done & ~to_accel) | accel_done
        phase = jnp.where(to_accel, _ACCEL, jnp.where(to_settle, _SETTLE, phase))
        in_phase = jnp.where(to_accel | to_settle, 0, in_phase)
        to_measure = pe & (phase == _SETTLE) & (in_phase >= plan.settle)
        phase = jnp.where(to_measure, _MEASURE, phase)
        in_phase = jnp.where(to_measure, 0, in_phase)
        full = pe & (phase == _MEASURE) & (in_phase >= n_keep)
        cap_hit = pe & (k >= plan.max_periods) & ~full
        phase = jnp.where((full | cap_hit) & live, _DONE, phase)
        capped = c.capped | (cap_hit & live)
        return c._replace(s=s, buf=buf, slot=slot, k=k, phase=phase, in_phase=in_phase, w0_d=w0_d, w0_h=w0_h,
                          g_mean=g_mean, g_diff=g_diff, c_mean=c_mean, c_diff=c_diff, accelerated=accelerated,
                          converged=c.converged | met, capped=capped)

    def record(c: _Lane, plan):
        """A finished lane's record (the ring buffer oldest first)."""
        order = jnp.mod(c.slot + jnp.arange(keep), keep)
        period = PeriodRecord(c.buf[order], jnp.minimum(c.k, c.steps // plan.steps_per_period), c.gap, c.vmax)
        return LaneRecord(period, c.steps, c.accelerated, c.converged, c.capped)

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
    out = LaneRecord(PeriodRecord(jnp.zeros((size + 1, keep), dtype), zero_i, zero_f, zero_f), zero_i, zero_i,
                     jnp.zeros(size + 1, bool), jnp.zeros(size + 1, bool))  # row ``size``: where idle lanes write

    def run_until_a_lane_finishes(c, lane_m, lane_load, lane_plan, consts, active):
        """Step every lane until some active lane finishes its run (or none is left running)."""
        def cond(c):
            return jnp.any(c.phase != _DONE) & ~jnp.any(active & (c.phase == _DONE))

        def body(c):
            # the bookkeeping of period ends runs only on the steps where some lane ends a period (one in
            # hundreds to thousands): its acceleration, divisions and phase logic cost no time otherwise
            c = jax.vmap(lane_step)(c, lane_m, lane_load, lane_plan, consts)
            ends = c.i == lane_plan.steps_per_period - 1
            c = jax.lax.cond(jnp.any(ends), lambda x: jax.vmap(period_end)(x, lane_m, lane_plan), lambda x: x, c)
            return c._replace(i=jnp.where(ends, 0, c.i + 1), drive=advance_phase(c.drive, consts.rotation, ends))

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
