"""The engine's settings that the command line shows in its help, as plain numbers (no jax here, so that
``jaxworm CMD --help`` answers without starting jax). :mod:`jaxworm.engine.peak` and
:mod:`jaxworm.engine.plans` use them under the same names, with their reasons.
"""

#: Coarse frequency grid (Hz) of the peak search's climb (:data:`jaxworm.engine.peak.DEFAULT_GRID_HZ`).
DEFAULT_GRID_HZ = (50.0, 72.0, 103.0, 147.0, 210.0, 300.0)
#: Most runs refining the bracket after the climb.
DEFAULT_REFINE_POINTS = 8
#: Starts a run can take.
STARTS = ("steady", "rest")
#: Lanes per kernel call on a CPU (:data:`jaxworm.engine.batch.DEFAULT_BATCH`), chosen by measurement: 64
#: lanes do the sweeps' peak searches 1.35 x as fast as 32 and 1.1 x as fast as 128, each lane with the
#: same number of points and the rows bit for bit the same (``results/benchmarks/lanes.md``).
DEFAULT_BATCH = 64
#: Items queued per kernel call, in lanes (:data:`jaxworm.engine.batch.QUEUE_LANES`): when a call's queue
#: is empty its lanes that are done step on unrecorded until its slowest item ends, so a longer queue
#: wastes less of each call (``results/benchmarks/queue.md``: 16 against 8, 32 no faster than 16), and a
#: sweep's chunk, one call, stays small enough to resume from and to share among workers.
QUEUE_LANES = 16
#: Points per chunk of a sweep: one kernel call's queue, so that each lane works through several points
#: and the lanes end together (with fewer points a lane, the call waits longer for its slowest lane).
DEFAULT_CHUNK_POINTS = QUEUE_LANES * DEFAULT_BATCH
