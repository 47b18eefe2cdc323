"""Worker processes for sweeps: one pinned core and one jax device each.

A chunk of a sweep is an independent task (:func:`run_chunk_task`); the parent plans, submits and
collects. This module holds the local pool of processes; see :class:`WorkerPool` for why processes
rather than devices of one process.
"""

from __future__ import annotations

import os
import re
import time

from .design import Design


def available_cores() -> list[int]:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _worker_init(core_queue, warm: tuple | None) -> None:
    core = core_queue.get()
    if core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    # one device per worker: the parent may have asked for one device per core
    flags = re.sub(r"--xla_force_host_platform_device_count=\d+", "", os.environ.get("XLA_FLAGS", ""))
    os.environ["XLA_FLAGS"] = flags.strip()
    import jaxworm  # noqa: F401  (float64 on, before anything is traced)

    if warm is not None:  # compile the kernel now, while the parent prepares the sweep
        n_measure, batch, direction, settling = warm
        from .prototype import PROTOTYPE
        from .simulate import RunConfig, broadcast_design
        from .sweep import evaluate_own_step

        cfg = RunConfig(settle_s=0.0, n_measure=n_measure)
        evaluate_own_step(broadcast_design(PROTOTYPE, 1), [direction], [0.0], [2000.0], cfg, batch=batch,
                          settling=None)


def _worker_task(task: dict) -> tuple[int, dict, float]:
    from .simulate import RunConfig
    from .sweep import peak_chunk

    t0 = time.perf_counter()
    designs = Design(**task["designs"])
    cfg = RunConfig(**task["config"])
    res = peak_chunk(designs, task["push"], task["load"], task["grid"], cfg,
                     refine_points=task["refine_points"], batch=task["batch"], settling=task["settling"])
    return task["index"], res, time.perf_counter() - t0


class WorkerPool:
    """Processes that each run chunks on one pinned core with one jax device.

    Why processes: XLA's CPU runtime runs the ~45 small fusions of one integration step as separate
    tasks and hands independent ones to other threads of its pool. For a step of a few microseconds
    the hand-off between cores costs more than it saves: one process left free on two cores ran at
    about half the speed of the same process pinned to one core (PERF measurements in
    ``benchmarks/bench_study.py``), and two jax devices in one process share that pool and contend in
    the same way. One pinned process per core runs each step on one core, with nothing to contend
    for, so two cores give about twice the throughput of one.
    """

    def __init__(self, workers: int, warm: tuple | None = None):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        cores = available_cores()
        self.size = max(1, min(workers, len(cores)))
        queue = ctx.Queue()
        for i in range(self.size):
            queue.put(cores[i % len(cores)] if len(cores) > 1 else None)
        self._pool = ctx.Pool(self.size, initializer=_worker_init, initargs=(queue, warm))

    def imap(self, tasks):
        return self._pool.imap_unordered(_worker_task, tasks)

    def close(self):
        self._pool.terminate()
        self._pool.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


