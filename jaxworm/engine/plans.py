"""How each run is made: the run settings (:class:`RunConfig`) and the plan of one run in periods.

A run starts ``"steady"`` (default) or from ``"rest"``. A steady start warms up for a few periods,
then drives the slow coupler wind-ups to their periodic state by projective acceleration
(:mod:`jaxworm.engine.steady`), settles and measures; the state it reaches is the dynamics' own
periodic state, so its speed is the steady speed within the run's convergence test. A start from rest
(couplers wound to stall torque, motors at rest) settles for a time set by the design's rotor-coupler
time constant (:class:`Settling`) and measures. Both plans are whole periods of the run's own
frequency, so a point's run is its own whatever it is batched with.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from . import steady, timestep
from .defaults import STARTS as STARTS  # the starts a run can take (the help quotes them)

#: A steady start's first acceleration factor, and the bounds of its factors: at most ``ACCEL_MAX_TAUS``
#: rotor-coupler time constants in periods, and at most ``ACCEL_MAX`` (see :func:`plan_run`).
ACCEL_START = 2.0
ACCEL_MAX_TAUS = 4.0
ACCEL_MAX = 50.0


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """How each operating point is simulated.

    ``start`` is ``"steady"`` (default) or ``"rest"``. A steady start warms up for ``warm_periods``
    periods, then drives the slow coupler wind-ups to their periodic state by projective acceleration
    until a period's shift of them would be below ``wind_tol`` of the stall wind-up T_b / k_c, for at
    most ``accel_periods`` periods (a run that does not get there is ``not_steady``), then settles
    ``settle_periods`` periods. A start from rest settles for ``settle_s`` seconds (or a time from the
    design's rotor-coupler time constant, :class:`Settling`). Speed is then measured over
    ``n_measure`` whole drive periods; a run whose speed would still move by more than ``steady_tol``
    (relative) is ``not_steady``; a run that may be the best of its point's search, the one whose speed
    is reported, is asked ``peak_tol`` where that is given and tighter (a run slower than the best by
    more than its own remaining change only ranks frequencies: :func:`jaxworm.engine.loop.asked_tol`).
    ``dt_s`` caps each run's step (s); ``None`` takes :data:`jaxworm.engine.timestep.SAFETY` times the
    run's own design's critical step.

    A steady start that follows another run of the same point (the next frequency of a peak search)
    starts where that run ended, at the start of a period, and warms up for ``rewarm_periods``
    instead; its own acceleration (at least ``reaccel_min_periods``), settling (``resettle_periods``)
    and window follow, and its steadiness is judged on its own. A start from rest is always from rest.
    With ``confirm``, a search whose best run started warm runs once more at that frequency from a cold
    start and reports that run, ``start_dependent`` where the two differ by more than the peak's
    tolerance (:func:`jaxworm.engine.loop.check_outcome`): warm starts carried from frequency to
    frequency can ride a periodic state that a start from rest at that frequency does not reach.
    """

    settle_s: float = 0.4
    n_measure: int = 8
    steady_tol: float = 0.01
    dt_s: float | None = None
    start: str = "steady"
    warm_periods: int = 2
    accel_periods: int = 60
    wind_tol: float = 1e-4
    settle_periods: int = 2
    rewarm_periods: int = 1
    reaccel_min_periods: int = 6
    resettle_periods: int = 1
    peak_tol: float | None = None
    confirm: bool = False

    def __post_init__(self):
        if self.n_measure < 2 or self.n_measure % 2:
            raise ValueError("n_measure must be an even number of periods >= 2")
        if self.peak_tol is not None and not self.peak_tol > 0.0:
            raise ValueError(f"peak_tol must be > 0 (or None: steady_tol), got {self.peak_tol}")
        if not self.settle_s >= 0.0:
            raise ValueError(f"settle_s must be >= 0, got {self.settle_s}")
        if self.dt_s is not None and not self.dt_s > 0.0:
            raise ValueError(f"the time step must be positive, got {self.dt_s}")
        if not isinstance(self.confirm, bool):
            raise ValueError(f"confirm must be true or false, got {self.confirm!r}")
        if self.start not in STARTS:
            raise ValueError(f"unknown start {self.start!r}; use one of {STARTS}")
        if self.warm_periods < 1 or self.accel_periods < 0 or self.settle_periods < 0 or not self.wind_tol > 0.0:
            raise ValueError("warm_periods >= 1, accel_periods >= 0, settle_periods >= 0 and wind_tol > 0 are needed")
        if self.rewarm_periods < 0 or self.reaccel_min_periods < 1 or self.resettle_periods < 0:
            raise ValueError("rewarm_periods >= 0, reaccel_min_periods >= 1 and resettle_periods >= 0 are needed")

    def static_part(self) -> RunConfig:
        """The fields that shape the compiled kernel (the others are traced)."""
        return dataclasses.replace(self, settle_s=0.0, steady_tol=0.0, dt_s=None, peak_tol=None)

    @property
    def asked_peak_tol(self) -> float:
        """``peak_tol`` as a number (default ``steady_tol``); a run that may be its point's best is asked the
        tighter of it and ``steady_tol`` (:func:`jaxworm.engine.loop.asked_tol`)."""
        return self.steady_tol if self.peak_tol is None else float(self.peak_tol)

    @property
    def check_runs(self) -> int:
        """Runs a peak search makes beside its own: 1 for the cold check of ``confirm`` (steady starts)."""
        return int(self.confirm and self.start == "steady")

    @property
    def dt_cap_s(self) -> float:
        """The step cap as a number (``inf``: none)."""
        return math.inf if self.dt_s is None else float(self.dt_s)


@dataclasses.dataclass(frozen=True)
class Settling:
    """Settling time of each design started from rest (``RunConfig.start == "rest"``).

    A run from rest starts with the motors at rest and the couplers wound to stall torque; the slowest part of
    its start-up is the rotor relaxing on its coupler, a first-order lag of time constant
    tau = (dT/domega) / k_c (the motor's torque-speed slope on the stall side over the coupler rate;
    0.084 s for the prototype). It grows as k_c falls (~ xi^-4 for the coupler wire) and as the
    torque-speed slope steepens (~ Du^7.5 for the stator), to seconds at the ends of Figs. 11 and 15.
    Each design settles for ``taus`` time constants, at least ``RunConfig.settle_s`` and at most
    ``max_s``; a design whose cap leaves less than ``flag_taus`` time constants is reported
    ``not_steady`` (its speed still carries the start-up).
    """

    taus: float = 5.0
    max_s: float = 0.8
    flag_taus: float = 3.0


#: Settling rule of sweeps from rest: the prototype (tau = 0.084 s) settles for 0.42 s; a design whose
#: tau exceeds 0.27 s (a coupler wire below ~0.75 x, a stator above ~1.2 x) is flagged.
DEFAULT_SETTLING = Settling()


def coupler_time_constant(m):
    """tau = (dT/domega) / k_c (s): the rotor-coupler lag on the motor's stall-side slope."""
    slope = (m.stall_torque_Nm - m.rated_torque_Nm) / m.rated_speed_rad_per_s
    return slope / m.k_coupler


def settling_tuple(settling) -> tuple:
    """A settling rule as three numbers ``(taus, max_s, flag_taus)`` (traced in the kernel: one
    compilation serves every rule); None: ``RunConfig.settle_s`` for every design."""
    if settling is None:
        return (0.0, 0.0, 0.0)
    if isinstance(settling, Settling):
        return (settling.taus, settling.max_s, settling.flag_taus)
    return tuple(settling)


def settle_time(tau, settle_min, settling):
    """Settling time (s) of a start from rest for time constant(s) ``tau`` under the rule ``settling``
    (:func:`settling_tuple`), and whether it covers ``flag_taus`` time constants."""
    taus, max_s, flag_taus = settling_tuple(settling)
    settle = jnp.clip(taus * tau, settle_min, jnp.maximum(max_s, settle_min))
    return settle, settle >= flag_taus * tau


_settle_times = jax.jit(settle_time)


def settle_times(tau, settle_min, settling):
    """:func:`settle_time` of host arrays in one compiled call (op by op, each operation would compile alone)."""
    return _settle_times(jnp.asarray(tau), settle_min, settling_tuple(settling))


def plan_run(m, frequency_Hz, dt_max_s, start: str, config: RunConfig, settle_min, settling, warm=False):
    """The :class:`~jaxworm.engine.steady.Plan` of one run (traced) and whether a start from rest settles.

    ``warm`` (traced): a steady start that continues from another run's end (``config.rewarm_periods``
    of warm-up instead of ``config.warm_periods``).

    A start from rest settles for ``settle_min`` seconds or the rule ``settling = (taus, max_s,
    flag_taus)``. A steady start accelerates for at most ``config.accel_periods`` periods, until a
    period's shift of the wind-ups would be below ``config.wind_tol`` of the stall wind-up
    T_b / k_c; its factor starts at ``ACCEL_START`` and is at most ``ACCEL_MAX_TAUS`` rotor-coupler
    time constants in periods (the factor that would close a first-order relaxation of that time
    constant in one period is one time constant in periods; the adaptation keeps the factor near half
    that, the bound only limits what a bad estimate can do), within [2, ``ACCEL_MAX``].
    """
    n = timestep.steps_in_period(frequency_Hz, dt_max_s)
    i32 = jnp.int32
    tau = coupler_time_constant(m)
    keep = config.n_measure + 1
    zero = jnp.zeros((), i32)
    if start == "rest":
        settle_s, settled = settle_time(tau, settle_min, settling)
        warm = jnp.maximum(jnp.ceil(settle_s * frequency_Hz - 1e-9).astype(i32), 1)
        plan = steady.Plan(n, warm, zero, 0.0 * tau, 1.0 + 0.0 * tau, 1.0 + 0.0 * tau, zero, warm + keep + 1,
                           jnp.asarray(steady.ACCEL_MIN_PERIODS, i32))
        return plan, settled
    accel = jnp.asarray(config.accel_periods, i32)
    settle = jnp.where(warm, jnp.int32(config.resettle_periods), jnp.int32(config.settle_periods))
    accel_min = jnp.where(warm, jnp.int32(config.reaccel_min_periods), jnp.int32(steady.ACCEL_MIN_PERIODS))
    warm = jnp.where(warm, jnp.int32(config.rewarm_periods), jnp.int32(config.warm_periods))
    gamma_max = jnp.clip(ACCEL_MAX_TAUS * tau * frequency_Hz, 2.0, ACCEL_MAX)
    plan = steady.Plan(n, warm, accel, config.wind_tol * m.stall_torque_Nm / m.k_coupler, ACCEL_START + 0.0 * tau,
                       gamma_max, settle, warm + accel + settle + keep + 1, accel_min)
    return plan, jnp.ones((), bool)


def run_periods(config: RunConfig) -> tuple[float, float]:
    """(settling seconds, periods after it) of the longest run ``config`` allows one design whose
    settling rule is the config's own: a steady start's warm-up, its most accelerated periods,
    settling and window; a start from rest's ``settle_s`` and window."""
    if config.start == "steady":
        return 0.0, float(config.warm_periods + config.accel_periods + config.settle_periods + config.n_measure)
    return float(config.settle_s), float(config.n_measure)
