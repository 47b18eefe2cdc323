"""The one time-step rule: the stable step of a design, the step a run takes, and where the model holds.

Every run has a whole number N of steps in a drive period, so ``dt = 1 / (f N)``, the drive phase of
a step is exactly i / N and the screw position is sampled at the end of every whole period; N is the
smallest count whose step does not exceed the run's step bound. The bound is ``SAFETY`` times the
design's critical step (:func:`critical_time_step`) unless a cap is given; a cap above the critical
step is refused (:func:`check_time_step`, :class:`TimeStepTooLarge`), and a run whose step leaves
fewer than ``MIN_STEPS_PER_PERIOD`` steps in a period is not resolved (status ``step_too_large``).

Where the model holds (:func:`validity_problems`): a drive frequency above 0 and below the one at
which the stack's free stroke reaches zero (:func:`jaxworm.physics.stack.free_stroke_at_frequency`;
above it the stack does not move and any speed is an artefact), with at least
``MIN_STEPS_PER_PERIOD`` steps a period. Outside it, single runs and command lines get
:class:`OutsideValidity`.

Critical step (:func:`critical_time_step`): the scheme's stability condition on the linear system of
the model at its stiffest (:func:`jaxworm.physics.model.stiffness_matrices`: every contact closed on
its stiffest branch, the LuGre bristles sticking under the largest normal load, the motors' steeper
torque-speed slope, the stack face stiffened by the one-step lag of the stack's k_se), checked row
by row (:func:`jaxworm.engine.scheme.stable_step`: h^2 sum_j |K~_ij| + 2 h sum_j |C~_ij| < 4 for
every row of the mass-scaled matrices). The stiffness of any state is at most the stiffest (the
lag's share bounded as :func:`jaxworm.physics.model.face_lag_gain` says), so the condition holds
along a run; the row sums make it a bound a little below the exact linear limit (measured in
``results/engine/stability.md``).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxworm.physics import model as mdl
from jaxworm.physics import stack

from .scheme import SCHEME

#: Fraction of the critical step used by default, the scale explicit structural-dynamics codes put on
#: their own estimate of the critical step: 0.9 of the prototype's 2.52e-6 s is 2.27e-6 s. The bound
#: is itself inside the true limit (the one-step map grows no error up to 1.1 times it,
#: ``results/engine/stability.md``); the speed's error at this step against a step six times shorter
#: is measured in ``results/engine/time_step.md``.
SAFETY = 0.9
#: Fewest steps in a drive period that resolve the drive: with fewer a run's status is
#: ``step_too_large`` (the prototype's step takes 3,300 at 135 Hz; 50 are reached only above 8 kHz).
MIN_STEPS_PER_PERIOD = 50


class TimeStepTooLarge(ValueError):
    """The requested step exceeds the stability limit of the scheme for some design."""


class OutsideValidity(ValueError):
    """An operating point or design outside the range where the model's sub-models hold."""


def critical_time_step(m: mdl.Model):
    """Largest stable step (s) of the scheme for model ``m`` (see module docstring)."""
    k, c = mdl.stiffness_matrices(m, lag=True)
    return SCHEME.stable_step(k, c, jnp.stack(mdl.inertias(m)))


def default_time_step(m: mdl.Model):
    """The step bound (s) of a run when none is given: ``SAFETY`` times the critical step."""
    return SAFETY * critical_time_step(m)


def step_bound(dt_cap_s, critical_s):
    """The step bound (s) of a run (traced): the cap where it is finite, else ``SAFETY`` times the critical step."""
    return jnp.where(jnp.isfinite(dt_cap_s), dt_cap_s, SAFETY * critical_s)


def steps_in_period(frequency_Hz, dt_max_s):
    """Whole steps per drive period (traced): the smallest count whose step is <= ``dt_max_s``."""
    return jnp.ceil(1.0 / (frequency_Hz * dt_max_s) - 1e-9).astype(jnp.int32)


def steps_per_period(frequency_Hz, dt_s):
    """Whole steps per drive period on the host, element-wise: ceil(1 / (f dt)) (as :func:`steps_in_period`)."""
    f = np.asarray(frequency_Hz, float)
    n = np.ceil(1.0 / (f * np.asarray(dt_s, float)) - 1e-9)
    return int(n) if n.ndim == 0 else n


def usable_step(dt, critical_dt, frequency_Hz):
    """Whether a run's step is usable: within the stability limit ``critical_dt`` and leaving at least
    :data:`MIN_STEPS_PER_PERIOD` steps in a drive period (traced)."""
    return (dt <= critical_dt) & (1.0 / (frequency_Hz * dt) >= MIN_STEPS_PER_PERIOD - 1e-6)


def check_time_step(dt_s, critical_s) -> float:
    """The step bound of runs whose critical steps are ``critical_s``: ``dt_s`` if it is within the
    smallest (else :class:`TimeStepTooLarge`, naming the step to use), or ``SAFETY`` times that one.
    Designs outside the model have no critical step (NaN, :func:`jaxworm.engine.batch.derive_all`) and
    are never run: they bound nothing (with none left, NaN)."""
    crit = np.asarray(critical_s, float).reshape(-1)
    crit = float(np.min(crit[np.isfinite(crit)])) if np.isfinite(crit).any() else math.nan
    if math.isnan(crit):
        return math.nan if dt_s is None else float(dt_s)
    if dt_s is None:
        return SAFETY * crit
    if not float(dt_s) <= crit:
        raise TimeStepTooLarge(f"time step {float(dt_s):.3g} s exceeds the stability limit {crit:.3g} s of the "
                               f"stiffest mode; use --dt {SAFETY * crit:.2g} or smaller")
    return float(dt_s)


@functools.lru_cache(maxsize=1)
def _model_and_step():
    def one(design, push):
        m = mdl.derive(design, push)
        return m, critical_time_step(m)

    return jax.jit(one)  # one compiled call, not a compilation per operation of derive


def model_time_step(design, direction: str, dt_s: float | None = None) -> tuple[float, mdl.Model]:
    """(step bound, model) of one design in ``direction``: ``dt_s`` checked against its critical step
    (:func:`check_time_step`), or ``SAFETY`` times its critical step."""
    m, crit = _model_and_step()(design, mdl.direction_weight(direction))
    return check_time_step(dt_s, float(crit)), m


def zero_stroke_frequency(model, *, upper_Hz: float = 1e9) -> float:
    """The lowest drive frequency (Hz) at which the stack's free stroke is zero (``inf`` if none
    below ``upper_Hz``): bisection on :func:`jaxworm.physics.stack.free_stroke_at_frequency`, whatever its law."""
    def stroke(f):
        return float(stack.free_stroke_at_frequency(1.0, float(model.stroke_slope_per_Hz), f))

    if stroke(upper_Hz) > 0.0:
        return math.inf
    lo, hi = 0.0, upper_Hz
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if stroke(mid) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * hi:
            break
    return hi


def _show(x) -> str:
    x = np.ravel(np.asarray(x, float))
    head = ", ".join(f"{v:g}" for v in x[:3])
    return head + (f" (and {x.size - 3} more)" if x.size > 3 else "")


def validity_problems(frequencies_Hz, dt_s, model, *, what: str = "drive frequency") -> list[str]:
    """Why operating points at ``frequencies_Hz`` (one design ``model``, step bound ``dt_s``) are outside
    the model's validity range: the stroke's zero and the fewest steps per period; empty if none."""
    f = np.atleast_1d(np.asarray(frequencies_Hz, float))
    problems = []
    bad = ~(np.isfinite(f) & (f > 0.0))
    if bad.any():
        problems.append(f"{what} {_show(f[bad])} Hz: must be finite and > 0 Hz")
    f = f[~bad]
    f_zero = zero_stroke_frequency(model)
    high = f >= f_zero
    if high.any():
        problems.append(f"{what} {_show(f[high])} Hz is at or above {f_zero:.4g} Hz, where the stack's free stroke "
                        f"reaches zero (stack.free_stroke_at_frequency): outside the model's validity range")
    if dt_s is not None:
        f_ok = f[~high]
        coarse = np.atleast_1d(steps_per_period(f_ok, dt_s)) < MIN_STEPS_PER_PERIOD
        if np.any(coarse):
            problems.append(f"{what} {_show(f_ok[coarse])} Hz leaves fewer than {MIN_STEPS_PER_PERIOD} steps of "
                            f"{dt_s:.3g} s per period (the model's validity range needs f <= "
                            f"{1.0 / (MIN_STEPS_PER_PERIOD * dt_s):.4g} Hz at this step)")
    return problems


def check_validity(frequencies_Hz, dt_s, model, *, what: str = "drive frequency") -> None:
    """:class:`OutsideValidity` naming every problem of :func:`validity_problems`, if there is one."""
    problems = validity_problems(frequencies_Hz, dt_s, model, what=what)
    if problems:
        raise OutsideValidity("; ".join(problems))


def valid_time_step(design, direction: str, frequencies_Hz, dt_s: float | None = None, *,
                    what: str = "drive frequency") -> tuple[float, mdl.Model]:
    """:func:`model_time_step` of one design, after :func:`check_validity` of its runs at ``frequencies_Hz``."""
    dt, m = model_time_step(design, direction, dt_s)
    check_validity(frequencies_Hz, dt, m, what=what)
    return dt, m
