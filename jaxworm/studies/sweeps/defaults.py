"""The studies' defaults that the command line shows in its help, as plain numbers (no jax here, so that
``jaxworm CMD --help`` answers without starting jax). Each study uses them under its own names
(:mod:`~jaxworm.studies.sweeps.budget`, :mod:`~jaxworm.studies.analyses.sensitivity`,
:mod:`~jaxworm.studies.analyses.uncertainty`, :mod:`~jaxworm.studies.analyses.pareto`,
:mod:`~jaxworm.studies.analyses.validation`).
"""

from jaxworm.engine.defaults import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS

# --- what a request may cost (jaxworm.studies.sweeps.budget) -------------------------------------------------

#: Simulated steps per second of a long sweep on two pinned cores, what the time a message quotes is
#: computed with: the full grid9 simulated 2.20e10 steps in 507 s, 4.34e7/s (the provenance of
#: results/grid9/grid9.parquet); a short study, whose start-up weighs more, runs slower
#: (results/benchmarks/study.md: 1.47e8 steps in 19 s with its kernels cached, 7.7e6/s).
TWO_CORE_STEPS_PER_S = 4.3e7
#: The share of a sweep's estimated steps it takes: the estimate runs every coarse frequency of each
#: point, the peak search's climb leaves out those far from its peak (the full grid9 simulated 5.93e10
#: of its estimated 8.71e10 steps, 0.68: the provenance of results/grid9/grid9.parquet).
CLIMB_STEP_SHARE = 0.7
#: Most simulated steps (all runs together) a command starts without ``--max-steps``: about twelve
#: minutes at :data:`TWO_CORE_STEPS_PER_S`.
DEFAULT_MAX_STEPS = 2e10
#: Longest single run (steps) started without ``--max-run-steps``: one run steps serially, ~1.3e5
#: steps/s when alone in a kernel call, so about six minutes; a sweep's longest run is ~6e5 steps.
DEFAULT_MAX_RUN_STEPS = 5e7
#: Most values a number list (``start:stop:step``) may expand to.
MAX_LIST_VALUES = 100_000

# --- sensitivity (jaxworm.studies.analyses.sensitivity) --------------------------------------------------------

#: Fewest base samples N: with fewer, the variance estimates of Saltelli's scheme give indices far
#: outside [0, 1] (N = 1 gave S_T = 16.5).
MIN_SOBOL_SAMPLES = 8
#: Base samples N of the study by default (N (d + 2) = 320 designs for the eight factors).
SENSITIVITY_SAMPLES = 32
#: Loads (N) of the study by default.
SENSITIVITY_LOADS_N = (300.0, 500.0, 700.0)
#: The coarse grid of each point's peak search and its most refining runs: the engine's.
SENSITIVITY_GRID_HZ = DEFAULT_GRID_HZ
SENSITIVITY_REFINE_POINTS = DEFAULT_REFINE_POINTS

# --- uncertainty (jaxworm.studies.analyses.uncertainty) --------------------------------------------------------

#: The coarse grid of each peak search (Hz): the engine's.
UNCERTAINTY_GRID_HZ = DEFAULT_GRID_HZ

# --- the Pareto front (jaxworm.studies.analyses.pareto) --------------------------------------------------------

#: The working load (N) at which the power density is taken, and the designs per material, by default.
PARETO_LOAD_N = 500.0
PARETO_SAMPLES = 64
#: Tube materials sampled by default.
PARETO_MATERIALS = ("45_steel", "2A12")
#: Loads (N) that bracket the stall loads of the sampled designs, by default.
PARETO_STALL_LOADS_N = (600.0, 800.0, 1000.0, 1300.0, 1600.0, 2000.0, 2500.0)

# --- validation against the reference (jaxworm.studies.analyses.validation) -----------------------------------

#: The operating points compared by default: (direction, load N, frequency Hz).
VALIDATION_POINTS = (("push", 300.0, 100.0), ("push", 500.0, 135.0), ("pull", 300.0, 150.0),
                     ("push", 800.0, 90.0))
#: Largest relative difference in steady mean speed that passes by default.
VALIDATION_TOLERANCE = 0.01
#: The loosest tolerance a comparison may be asked for.
VALIDATION_MAX_TOLERANCE = 0.02
#: Absolute floor of the speed difference (m/s) that always passes: 1 um/s, for points at stall.
VALIDATION_ABS_FLOOR_M_PER_S = 1e-6
