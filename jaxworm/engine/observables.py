"""What is measured on a simulation: steady mean speed, power, power density and a status code.

Steady state: the screw advance per drive period is recorded for every period. The mean speed is
taken over the last ``n_measure`` whole periods; the run counts as steady when the mean advance of
the second half of that window differs from the first half's by less than ``steady_tol`` of the
advance (with a floor of ``ADVANCE_FLOOR_M`` per period so that a stalled actuator, advancing by
nothing, is steady too). A slow start-up oscillation (rotor on coupler, tens of hertz) is what this
detects. :mod:`jaxworm.engine.batch` scales this ratio by the relaxation still to come after the window
(from the run's measured slow-mode contraction), so that a run still drifting towards its steady
speed is caught even when its drift over one window is small.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxworm.physics.model import THREAD_CLEARANCE_M


class PeriodRecord(NamedTuple):
    """What one run keeps: the screw position at the last period ends and two sentinels."""

    position_m: jax.Array  # load-point screw position at the last n_keep + 1 period ends, oldest first
    periods: jax.Array  # number of whole drive periods simulated
    min_flank_gap_m: jax.Array  # most open thread flank of either nut over the run (< 0 is a gap)
    max_speed_m_per_s: jax.Array  # largest |screw speed| over the run, a divergence sentinel

#: The one status table of the package: what each status of a run (or of a sweep's row) means. A
#: status is stored as its index in :data:`STATUS_NAMES` (the order is fixed: new statuses go last)
#: and shown as its name. The simulation sets the first six; ``infeasible`` is a design outside the
#: model or one that cannot be built (:mod:`jaxworm.physics.limits`), never simulated;
#: ``start_dependent`` a peak search whose best run a cold start at its frequency does not reproduce
#: (``RunConfig.confirm``, :func:`jaxworm.engine.loop.run_items`).
STATUS_MEANINGS = {
    "ok": "steady: the measured speed would move by less than steady_tol with more settling (peak_tol for the run "
          "a peak search reports, where given)",
    "not_steady": "the run's speed was still drifting by more than steady_tol (or peak_tol: a start-up transient)",
    "clearance": "a nut lagged beyond the thread clearance, where the missing second flank would act",
    "diverged": "the screw moved faster than DIVERGED_SPEED_M_PER_S: the run blew up",
    "nan": "a position or speed became NaN or infinite",
    "step_too_large": "the time step exceeded the design's stability limit, or left fewer than 50 steps in a drive "
                      "period (the drive is not resolved)",
    "infeasible": "the design lies outside the model or cannot be built (jaxworm.physics.limits) and was not simulated",
    "start_dependent": "a run from a cold start at the peak's frequency (the speed reported) settles more than "
                       "peak_tol away from the peak search's best run (two periodic states, or one run not converged "
                       "that far)",
}
STATUS_NAMES = tuple(STATUS_MEANINGS)
STATUS = {name: i for i, name in enumerate(STATUS_NAMES)}
#: The statuses whose speed may stand for a point (a run settled or still drifting); the others have none.
USABLE_STATUSES = ("ok", "not_steady")


def usable_status(status):
    """Whether each status code (a numpy or jax array of indices into :data:`STATUS_NAMES`) is one of
    :data:`USABLE_STATUSES`: the point has a speed that may stand for it."""
    out = status == STATUS[USABLE_STATUSES[0]]
    for name in USABLE_STATUSES[1:]:
        out = out | (status == STATUS[name])
    return out

#: Advance per period (m) below which differences count as zero for the steadiness test.
ADVANCE_FLOOR_M = 0.1e-6
#: Screw speed (m/s) above which a run is taken to have diverged (the actuator moves mm/s).
DIVERGED_SPEED_M_PER_S = 1.0


def steady_speed(rec: PeriodRecord, frequency_Hz):
    """Mean screw speed (m/s) over the kept periods, and the steadiness ratio (-).

    A run with too few whole periods to fill the window gets an infinite steadiness ratio.
    """
    p = rec.position_m
    n_measure = p.shape[-1] - 1
    speed = (p[-1] - p[0]) * frequency_Hz / n_measure
    half = n_measure // 2
    recent = (p[-1] - p[-1 - half]) / half
    earlier = (p[-1 - half] - p[0]) / half
    scale = jnp.maximum(jnp.abs(0.5 * (recent + earlier)), ADVANCE_FLOOR_M)
    ratio = jnp.abs(recent - earlier) / scale
    return speed, jnp.where(rec.periods > n_measure, ratio, jnp.inf)


def status_code(rec: PeriodRecord, steadiness, step_ok, steady_tol):
    """Status of one run (an index into ``STATUS_NAMES``; the worst condition wins)."""
    finite = jnp.all(jnp.isfinite(rec.position_m)) & jnp.all(jnp.isfinite(rec.max_speed_m_per_s))
    diverged = jnp.max(rec.max_speed_m_per_s) > DIVERGED_SPEED_M_PER_S
    clearance = jnp.min(rec.min_flank_gap_m) < -THREAD_CLEARANCE_M
    code = jnp.where(steadiness > steady_tol, STATUS["not_steady"], STATUS["ok"])
    code = jnp.where(clearance, STATUS["clearance"], code)
    code = jnp.where(~step_ok, STATUS["step_too_large"], code)
    code = jnp.where(diverged, STATUS["diverged"], code)
    return jnp.where(finite, code, STATUS["nan"])


def status_names(codes) -> list[str]:
    """Names of an array of status codes."""
    return [STATUS_NAMES[int(c)] for c in jnp.ravel(jnp.asarray(codes))]
