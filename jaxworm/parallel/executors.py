"""Where the chunks of a sweep run: here, the local pool of pinned processes, or a Dask cluster.

Every executor runs the same pure task, :func:`jaxworm.parallel.workers.compute_chunk` (plan, chunk index,
store folder), and yields :class:`~jaxworm.parallel.workers.ChunkOutcome` as chunks finish, so a sweep's rows
do not depend on where it ran:

* ``local`` (the default on one machine): :class:`jaxworm.parallel.workers.WorkerPool`, one spawned process
  per core (or per GPU); with one worker, the chunks run in this process;
* ``dask``: :class:`DaskExecutor`, a ``dask.distributed`` client, either of a scheduler given by
  address (workers started by hand, by ``dask-jobqueue`` or any other deployment; the chunk store
  must be on a path every worker reaches) or of a ``LocalCluster`` it starts (one single-threaded
  worker process per core, or per GPU, started by spawn). Dask reschedules the chunks of a worker
  that is lost; a chunk already in the store is not computed again.

``dask[distributed]`` is an optional dependency (``pip install -e ".[dask]"``); only the Dask
executor imports it.
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from pathlib import Path

from jaxworm.engine import xla_flags

from .workers import (
    ChunkPlan,
    WorkerLost,
    WorkerPool,
    WorkerSlot,
    compute_chunk,
    pin_process,
    run_serial,
    worker_slots,
)

EXECUTORS = ("local", "dask")


@dataclasses.dataclass(frozen=True)
class ExecutorSpec:
    """Which executor a run asks for, before anything is started: ``kind`` and a scheduler address."""

    kind: str = "local"
    scheduler: str | None = None

    def __post_init__(self):
        if self.kind not in EXECUTORS:
            raise ValueError(f"unknown executor {self.kind!r}: use one of {', '.join(EXECUTORS)}")
        if self.scheduler is not None and self.kind != "dask":
            raise ValueError("a scheduler address needs the dask executor (--executor dask)")


class SerialExecutor:
    """Chunks one after another in this process (one worker: no process to start)."""

    size = 1
    platform = "cpu"

    def run(self, plan: ChunkPlan, todo, store=None):
        return run_serial(plan, todo, store)

    def map_local(self, fn, items) -> list:
        """``fn`` of every item, here, in order."""
        return [fn(x) for x in items]

    def close(self) -> None:
        pass


def _apply_named_slot(slots, name) -> None:
    """In a cluster's worker: apply the slot of the worker called ``name`` (an integer)."""
    try:
        k = int(name)
    except (TypeError, ValueError):
        return  # started by hand under another name: left as it is
    slot = slots[k % len(slots)]
    for key, value in slot.env:
        os.environ[key] = value
    pin_process(slot.cores)


def _slot_plugin(slots):
    """A worker plugin that places each worker of a cluster this module starts on its slot (cores,
    GPU, environment): applied in the worker before its first task, so before jax starts its backend
    there, and again in a worker the nanny restarts after a loss. Workers are told apart by their
    names, ``0 .. n-1`` in a ``LocalCluster``."""
    from distributed import WorkerPlugin

    class SlotPlugin(WorkerPlugin):
        idempotent = True
        name = "jaxworm-slots"

        def __init__(self, slots):
            self.slots = list(slots)

        def setup(self, worker):
            _apply_named_slot(self.slots, worker.name)

    return SlotPlugin(slots)


def _platform_here() -> str:
    """In a worker: the kind of device its jax computes on ("cpu" or "gpu")."""
    import jax

    return "gpu" if jax.default_backend() in ("gpu", "cuda", "rocm") else "cpu"


class DaskExecutor:
    """Chunks on a ``dask.distributed`` cluster: ``scheduler`` (an address) or a ``LocalCluster``.

    With no address, starts a ``LocalCluster`` of ``workers`` single-threaded worker processes
    (default: one per core, or one per GPU; see :func:`jaxworm.parallel.workers.worker_slots`), started by
    spawn, without a dashboard, listening on the loopback address only. ``client`` instead uses a
    ``distributed.Client`` the caller owns (left open by :meth:`close`). Each chunk is one task of
    :func:`~jaxworm.parallel.workers.compute_chunk` carrying only that chunk's plan, so a task the scheduler
    reschedules after a worker loss needs nothing that was on the lost worker. Workers are
    long-lived processes, so they keep their compiled kernels between chunks.
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *, client=None,
                 slots: list[WorkerSlot] | None = None, timeout_s: float = 30.0):
        try:
            import dask
            import distributed
        except ImportError:
            raise ValueError('--executor dask needs dask.distributed: pip install -e ".[dask]"') from None
        self._cluster = None
        self._own_client = client is None
        if client is not None:
            self.client = client
        elif scheduler is not None:
            try:
                self.client = distributed.Client(scheduler, timeout=timeout_s)
            except (OSError, TimeoutError) as exc:
                raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        else:
            slots = list(slots) if slots is not None else worker_slots(workers)
            common = {"XLA_FLAGS": xla_flags.without_device_count(os.environ.get("XLA_FLAGS", ""))}
            with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                                  "distributed.worker.daemon": True}):
                self._cluster = distributed.LocalCluster(
                    n_workers=len(slots), threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, silence_logs=40, env=common)
            self.client = distributed.Client(self._cluster)
            self.client.register_plugin(_slot_plugin(slots), name="jaxworm-slots")
        info = self.client.scheduler_info()
        self.size = max(1, len(info.get("workers", {})))
        kinds = set(self.client.run(_platform_here).values()) if self.size else {"cpu"}
        self.platform = "gpu" if kinds == {"gpu"} else "cpu"

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def run(self, plan: ChunkPlan, todo, store=None):
        """Submit the chunks ``todo`` and yield each :class:`~jaxworm.parallel.workers.ChunkOutcome` as it
        finishes (the longest chunks, which come first in a plan, first)."""
        from distributed import KilledWorker, as_completed

        store_arg = None if store is None else str(Path(getattr(store, "folder", store)).resolve())
        token = uuid.uuid4().hex[:8]
        todo = list(todo)
        futures = {self.client.submit(compute_chunk, plan.only(i), i, store_arg, pure=False,
                                      key=f"jaxworm-chunk-{plan.fingerprint}-{i}-{token}",
                                      priority=len(todo) - k): i for k, i in enumerate(todo)}
        try:
            for fut in as_completed(futures):
                try:
                    out = fut.result()
                except KilledWorker as exc:
                    raise WorkerLost(f"chunk {futures[fut]} of {plan.n_chunks} was lost with the Dask workers that "
                                     f"ran it ({exc}); finished chunks are kept: run the same command again to "
                                     "resume") from None
                yield out
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def map_local(self, fn, items) -> list:
        """``fn`` of every item in this process, in order (what this machine writes, such as figures,
        is not sent to the cluster's workers)."""
        return [fn(x) for x in items]

    def close(self) -> None:
        if self._own_client:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(executor=None, workers: int | None = None, *, warm: tuple | None = None):
    """An executor for ``executor``: "local", "dask", an :class:`ExecutorSpec`, or one already made
    (anything with ``run`` and ``close``, returned as it is). Returns ``(executor, owned)``; the
    caller closes an owned one. ``workers``: processes to use (None: one per core or GPU)."""
    if executor is not None and hasattr(executor, "run"):
        return executor, False
    spec = executor if isinstance(executor, ExecutorSpec) else ExecutorSpec(executor or "local")
    if spec.kind == "dask":
        return DaskExecutor(spec.scheduler, workers), True
    slots = worker_slots(workers)
    if len(slots) <= 1 and slots[0].platform == "cpu":
        return SerialExecutor(), True
    return WorkerPool(slots=slots, warm=warm), True


# --- command-line options, for every command that runs a long batched job --------------------------

def add_executor_options(parser) -> None:
    """Add ``--executor {local,dask}`` and ``--scheduler ADDRESS`` to an argparse parser."""
    parser.add_argument("--executor", choices=EXECUTORS, default=None,
                        help="where chunks run: local (worker processes on this machine, the default) or dask "
                        "(a Dask cluster: the one at --scheduler, else a LocalCluster of --workers processes)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="address of a running Dask scheduler (tcp://host:8786); implies --executor dask; the "
                        "output folder must be on a path every worker reaches")


def executor_from_args(args) -> ExecutorSpec:
    """The :class:`ExecutorSpec` that ``--executor`` and ``--scheduler`` ask for (ValueError if they
    contradict each other)."""
    kind = getattr(args, "executor", None)
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None and kind is None:
        kind = "dask"
    if scheduler is not None and kind != "dask":
        raise ValueError("--scheduler needs --executor dask")
    return ExecutorSpec(kind or "local", scheduler)


__all__ = ["EXECUTORS", "DaskExecutor", "ExecutorSpec", "SerialExecutor", "WorkerLost", "WorkerPool",
           "add_executor_options", "executor_from_args", "make_executor"]
