"""Worker processes for sweeps: chunks as pure tasks, and the local pool of pinned processes.

A chunk of a sweep is computed by one function of (plan, chunk index), :func:`compute_chunk`: it
runs :func:`jaxworm.engine.peak.peak_over_frequency` on the chunk's points, writes the result into the chunk store
(atomically, by :meth:`jaxworm.io.store.ChunkStore.save`) and does nothing if a readable result is
already there. The parent only plans (:class:`ChunkPlan`), submits, collects and writes the
outputs. The same function serves this module's local pool (:class:`WorkerPool`, on
``concurrent.futures.ProcessPoolExecutor``) and a Dask cluster (:mod:`jaxworm.parallel.executors`).

Where workers run (:func:`worker_slots`): on a machine with GPUs (and jax's CUDA plugin) one worker
per GPU, each seeing only its own device, JAX's whole-memory preallocation off and large kernel
batches; otherwise one worker per core, each pinned to its core with one jax device.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from jaxworm.engine import xla_flags
from jaxworm.engine.defaults import DEFAULT_BATCH

#: What a chunk keeps of each point's peak search (:func:`jaxworm.engine.peak.peak_over_frequency`).
CHUNK_COLUMNS = ("best_frequency_Hz", "speed_m_per_s", "mass_kg", "steadiness", "status", "steps", "runs")

#: Runs per kernel call by device kind: on a CPU core small calls (jaxworm.engine.batch.DEFAULT_BATCH: a
#: call lasts as long as its longest lane); a GPU needs tens of thousands of lanes to fill its cores
#: (the state is ~1 kB a lane).
KERNEL_BATCH = {"cpu": DEFAULT_BATCH, "gpu": 16384}


# Several processes share a GPU (the command's own and its workers): none may take the whole of its
# memory, as JAX does by default when it first uses a GPU. Set before this process's jax starts its
# backend; an explicit setting is kept.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def available_cores() -> list[int]:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


# --- where workers run -----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class WorkerSlot:
    """Where one worker process runs: its device kind, the cores it is pinned to and its environment.

    ``env`` is applied before jax starts its backend in the process (jax reads ``XLA_FLAGS`` and
    ``CUDA_VISIBLE_DEVICES`` then, not at import).
    """

    platform: str  # "cpu" or "gpu"
    cores: tuple[int, ...] = ()  # pinned to these cores (empty: not pinned)
    env: tuple[tuple[str, str], ...] = ()

    @property
    def batch(self) -> int:
        return KERNEL_BATCH[self.platform]


def detect_gpus() -> list[str]:
    """Ids of the GPUs this machine offers to jax (empty without the CUDA plugin or a GPU).

    ``CUDA_VISIBLE_DEVICES``, when set, is the list (empty or ``-1``: none); otherwise
    ``nvidia-smi -L``. Only asked when jax has a CUDA plugin installed, so a CPU-only jax on a GPU
    machine gets CPU workers.
    """
    if not any(importlib.util.find_spec(name) for name in ("jax_cuda12_plugin", "jax_cuda13_plugin")):
        return []
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        ids = [v.strip() for v in visible.split(",") if v.strip()]
        return [] if ids in ([], ["-1"]) else ids
    smi = shutil.which("nvidia-smi")
    if smi is None:
        return []
    try:
        out = subprocess.run([smi, "-L"], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [m.group(1) for m in re.finditer(r"^GPU (\d+):", out, re.M)]


def worker_slots(workers: int | None = None, *, cores: list[int] | None = None,
                 gpus: list[str] | None = None) -> list[WorkerSlot]:
    """The worker processes to start: one per GPU if there are GPUs, else one per core.

    ``workers`` caps the count (None: one per GPU or per core). ``cores`` and ``gpus`` default to
    this machine's (:func:`available_cores`, :func:`detect_gpus`); tests pass made-up lists. A GPU
    worker sees only its own GPU (``CUDA_VISIBLE_DEVICES``), does not preallocate the GPU's memory
    (``XLA_PYTHON_CLIENT_PREALLOCATE=false``: several processes, and the parent, share it) and is
    pinned to its share of the cores for the host side. A CPU worker is pinned to one core and sees
    one jax device (one step's fusions on one core, see :class:`WorkerPool`).
    """
    cores = available_cores() if cores is None else list(cores)
    gpus = detect_gpus() if gpus is None else list(gpus)
    if workers is not None and workers < 1:
        raise ValueError("workers must be >= 1")
    if gpus:
        n = len(gpus) if workers is None else min(workers, len(gpus))
        share = [tuple(cores[k] for k in range(i, len(cores), n)) for i in range(n)]
        return [WorkerSlot("gpu", share[i], (("CUDA_VISIBLE_DEVICES", str(gpus[i])),
                                             ("XLA_PYTHON_CLIENT_PREALLOCATE", "false")))
                for i in range(n)]
    n = max(1, len(cores) if workers is None else min(workers, len(cores)))
    pin = len(cores) > 1
    return [WorkerSlot("cpu", (cores[i],) if pin else (), (("CUDA_VISIBLE_DEVICES", ""),)) for i in range(n)]


def pin_process(cores) -> None:
    """Pin every thread of this process to ``cores`` (threads started later inherit it)."""
    if not cores or not hasattr(os, "sched_setaffinity"):
        return
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, set(cores))
        except OSError:
            pass  # a thread that ended meanwhile


def apply_slot(slot: WorkerSlot) -> None:
    """Make this process a worker of ``slot``: its environment, one jax device, pinned cores."""
    for key, value in slot.env:
        os.environ[key] = value
    # one device per worker: the parent may have asked for one device per core
    os.environ["XLA_FLAGS"] = xla_flags.without_device_count(os.environ.get("XLA_FLAGS", ""))
    pin_process(slot.cores)


# --- chunks as pure tasks --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class ChunkPlan:
    """Everything a worker needs to compute any chunk of a sweep, and nothing of the parent's state.

    The run points are in run order (chunk ``i`` holds points ``i * chunk_points`` onwards, the
    last chunk padded with repeats of its last point so that every chunk has one shape); each point
    is a design (an index into ``designs``, leaves of shape (n_designs,)) and a load.
    :meth:`only` gives the plan of one chunk, small enough to send with each task.
    """

    designs: dict  # Design field name -> array (n_designs,)
    point_design: np.ndarray  # (n_points,) index into designs
    point_load_N: np.ndarray  # (n_points,)
    push: float  # direction weight (model.direction_weight)
    grid_Hz: np.ndarray
    config: dict  # RunConfig fields
    refine_points: int
    batch: int
    settling: object  # jaxworm.engine.plans.Settling or None
    chunk_points: int
    n_chunks: int
    fingerprint: str  # of the whole sweep: what the store checks
    first_chunk: int = 0  # chunk index of point 0 (a plan cut by ``only``)
    xla_flags: str | None = None  # the parent's XLA options (no device count): every worker compiles alike

    def _own_points(self, i: int) -> np.ndarray:
        start = (i - self.first_chunk) * self.chunk_points
        idx = np.arange(max(start, 0), min(start + self.chunk_points, self.point_design.size))
        if not 0 <= i < self.n_chunks or start < 0 or idx.size == 0:
            raise IndexError(f"chunk {i} is not in this plan")
        return idx

    def points(self, i: int) -> np.ndarray:
        """Indices (into this plan's points) of chunk ``i``, padded to ``chunk_points``."""
        idx = self._own_points(i)
        return np.concatenate([idx, np.full(self.chunk_points - idx.size, idx[-1])])

    def chunk_size(self, i: int) -> int:
        """Points of chunk ``i`` before its padding."""
        return int(self._own_points(i).size)

    def only(self, i: int) -> ChunkPlan:
        """The plan of chunk ``i`` alone (same fingerprint, same result for chunk ``i``)."""
        idx = self._own_points(i)
        used, local = np.unique(self.point_design[idx], return_inverse=True)
        return dataclasses.replace(self, designs={k: np.asarray(v)[used] for k, v in self.designs.items()},
                                   point_design=local.reshape(-1), point_load_N=self.point_load_N[idx],
                                   first_chunk=i)

    def chunk_inputs(self, i: int) -> tuple:
        """(designs, push, load_N) of chunk ``i``'s points, each of length ``chunk_points`` (a
        :class:`~jaxworm.physics.design.Design` of arrays and two arrays)."""
        idx = self.points(i)
        d = self.point_design[idx]
        from jaxworm.physics.design import Design  # imports jax: in the worker that computes, not in the parser

        designs = Design(**{k: np.asarray(v, float)[d] for k, v in self.designs.items()})
        return designs, np.full(idx.size, self.push), np.asarray(self.point_load_N, float)[idx]


@dataclasses.dataclass(frozen=True)
class ChunkOutcome:
    """What a worker hands back for one chunk: its result and whether it was computed now."""

    index: int
    result: dict  # arrays of shape (chunk_points,), the CHUNK_COLUMNS of the chunk's points
    seconds: float  # wall time in the worker
    computed: bool  # False: a valid result was already in the store
    worker: str  # host:pid of the process that handled it


def _open_store(store, plan: ChunkPlan):
    from jaxworm.io.store import ChunkStore

    if store is None or isinstance(store, ChunkStore):
        return store
    return ChunkStore.attach(store, plan.fingerprint, plan.n_chunks)


class CompileOptionsDiffer(RuntimeError):
    """A worker whose jax started with other XLA options than the sweep's: its chunks would differ."""


def same_compile_options(expected: str | None) -> None:
    """Make this process compile with the XLA options ``expected`` (its device count aside).

    The options change how XLA fuses and runs the kernel, and the nuts' stick-slip amplifies the
    rounding that changes to ~1e-5 in a run's speed, so a chunk is only the same chunk when every
    worker compiles it alike. A worker whose jax has not started yet (a hand-started ``dask worker``
    among them) takes the options here; one whose jax already runs with others refuses the chunk
    (:class:`CompileOptionsDiffer`), naming the fix. None: no check (a plan made without options).
    """
    if expected is None:
        return
    current = os.environ.get("XLA_FLAGS", "")
    if xla_flags.without_device_count(current) == expected:
        return
    if not xla_flags.backends_started():
        count = [p for p in current.split() if p.startswith(xla_flags.DEVICE_COUNT_FLAG)]
        os.environ["XLA_FLAGS"] = " ".join([*expected.split(), *count])
        return
    raise CompileOptionsDiffer(
        f"worker {os.uname().nodename}:{os.getpid()} runs jax with XLA_FLAGS={current!r}, the sweep's chunks with "
        f"{expected!r}: its rows would differ in the last digits; start the worker with "
        "`dask worker ADDRESS --nthreads 1 --preload jaxworm.parallel.preload` (or with XLA_FLAGS set as the "
        "command's), or in a fresh process")


def compute_chunk(plan: ChunkPlan, i: int, store=None) -> ChunkOutcome:
    """Compute chunk ``i`` of ``plan`` and write it into ``store``; nothing to do if it is there.

    ``store`` is the chunk store's folder (a path every worker reaches), an open
    :class:`~jaxworm.io.store.ChunkStore`, or None (result only returned). A chunk already in the
    store that reads back is returned as it is (``computed=False``); one that does not read back
    (damaged, or refused by the store) is computed again. The result is written before it is
    returned, so a worker lost after the write costs nothing on a rerun.
    """
    from jaxworm.engine import batch, peak
    from jaxworm.engine.plans import RunConfig

    t0 = time.perf_counter()
    same_compile_options(plan.xla_flags)
    chunk_store = _open_store(store, plan)
    who = f"{os.uname().nodename}:{os.getpid()}"
    if chunk_store is not None:
        try:
            return ChunkOutcome(i, chunk_store.load(i), time.perf_counter() - t0, False, who)
        except Exception:  # absent, damaged or from another run: compute it
            pass
    designs, push, load = plan.chunk_inputs(i)
    # the padding of a short last chunk repeats its last point: that point's result, not run again
    real = plan.chunk_size(i)
    designs = batch.take(designs, np.arange(real))
    res = peak.peak_over_frequency(designs, push[:real], load[:real], plan.grid_Hz, RunConfig(**plan.config),
                                    refine_points=plan.refine_points, batch=plan.batch, settling=plan.settling)
    pad = np.minimum(np.arange(plan.chunk_points), real - 1)
    res = {k: np.asarray(res[k])[pad] for k in CHUNK_COLUMNS}
    if chunk_store is not None:
        chunk_store.save(i, res)
    return ChunkOutcome(i, res, time.perf_counter() - t0, True, who)


def run_serial(plan: ChunkPlan, todo, store=None):
    """Compute the chunks ``todo`` one after another in this process, yielding each outcome."""
    for i in todo:
        yield compute_chunk(plan, i, store)


# --- the local pool ---------------------------------------------------------------------------------

class WorkerLost(ChildProcessError):
    """A worker process died (killed, out of memory) while chunks were in flight."""


def _exit_with_parent(parent_pid: int, interval_s: float = 0.5) -> None:
    """End this process when its parent dies: at once by PR_SET_PDEATHSIG on Linux, and by a
    watchdog thread that polls the parent's id (a process whose parent died is adopted)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(interval_s)
        os._exit(1)

    threading.Thread(target=watch, name="jaxworm-parent-watch", daemon=True).start()


#: In a pool worker: the queue on which it reports the chunks it starts (a queue passes to a process
#: only when the process starts, so the initializer keeps it here).
_STARTED = None


def _worker_init(slot_queue, warm: tuple | None, parent_pid: int, started) -> None:
    global _STARTED
    _STARTED = started
    _exit_with_parent(parent_pid)
    slot = slot_queue.get()
    apply_slot(slot)
    import jaxworm.engine  # noqa: F401  (float64 on, before anything is traced)
    # XLA options come with the parent's environment (the command line sets jaxworm's, see
    # jaxworm.engine.xla_flags): a worker compiling with other options than its parent would round
    # differently, and a chunk must not depend on where it ran

    started.put(("ready", os.getpid(), -1))
    if warm is not None:  # compile the kernel now, while the parent prepares the sweep
        try:
            n_measure, batch, direction = warm
            from jaxworm.engine.batch import broadcast_design, run_points
            from jaxworm.engine.plans import RunConfig
            from jaxworm.physics.prototype import PROTOTYPE

            cfg = RunConfig(settle_s=0.0, n_measure=n_measure)
            run_points(broadcast_design(PROTOTYPE, 1), [direction], [0.0], [2000.0], cfg, batch=batch, settling=None)
        except Exception:  # only a head start: the first chunk compiles it otherwise
            pass


def _pool_task(plan: ChunkPlan, i: int, store) -> ChunkOutcome:
    if _STARTED is not None:
        _STARTED.put(("start", os.getpid(), i))
    return compute_chunk(plan, i, store)


def _ping() -> int:
    return os.getpid()


class WorkerPool:
    """Processes that each run chunks on one pinned core with one jax device (or on one GPU).

    Why processes: XLA's CPU runtime runs the ~45 small fusions of one integration step as separate
    tasks and hands independent ones to other threads of its pool. For a step of a few microseconds
    the hand-off between cores can cost more than it saves, and two jax devices in one process share
    that pool. One pinned process per core runs each step on one core, with nothing to contend for,
    so two cores give about twice the throughput of one (``python benchmarks/bench_kernel.py``,
    ``results/benchmarks/kernel.md``: 4.13e7 design-steps/s on two against 2.07e7 on one).

    Built on ``concurrent.futures.ProcessPoolExecutor`` (spawn, not fork: jax's threads do not
    survive a fork): a worker that dies breaks the pool, and :meth:`run` raises :class:`WorkerLost`
    naming the chunks in flight within a second or so; chunks already written stay in the store.
    Workers end themselves when the parent dies. Processes keep their compiled kernels between
    chunks (and between sweeps run on the same pool).
    """

    def __init__(self, workers: int | None = None, warm: tuple | None = None, *, slots: list | None = None):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.slots = list(slots) if slots is not None else worker_slots(workers)
        self.size = len(self.slots)
        self.platform = self.slots[0].platform
        ctx = mp.get_context("spawn")
        slot_queue = ctx.Queue()
        for slot in self.slots:
            slot_queue.put(slot)
        self._started = ctx.Queue()
        self._pids: set[int] = set()
        self._running: dict[int, int] = {}  # pid -> chunk it last started
        if warm is not None and len(warm) == 4:  # (n_measure, batch, direction, settling) of old callers
            warm = warm[:3]
        self._ex = ProcessPoolExecutor(self.size, mp_context=ctx, initializer=_worker_init,
                                       initargs=(slot_queue, warm, os.getpid(), self._started))
        # start every process now (a spawn pool starts them on demand): they import jax and compile
        # while the parent prepares the sweep
        self._pings = [self._ex.submit(_ping) for _ in range(self.size)]

    def _drain(self) -> None:
        import queue

        while True:
            try:
                kind, pid, i = self._started.get_nowait()
            except (queue.Empty, OSError, ValueError, EOFError):
                return
            self._pids.add(pid)
            if kind == "start":
                self._running[pid] = i

    def pids(self) -> list[int]:
        """Process ids of the workers that have started so far."""
        self._drain()
        return sorted(self._pids)

    def in_flight(self) -> dict[int, int]:
        """Worker pid -> the chunk it last started (finished or not)."""
        self._drain()
        return dict(self._running)

    def wait_ready(self, timeout_s: float = 120.0) -> list[int]:
        """Block until every worker has started; their process ids."""
        from concurrent.futures import wait

        end = time.monotonic() + timeout_s
        wait(self._pings, timeout=timeout_s)
        while len(self.pids()) < self.size and time.monotonic() < end:
            time.sleep(0.02)  # the workers' notices may arrive after their pings' results
        return self.pids()

    def run(self, plan: ChunkPlan, todo, store=None):
        """Compute the chunks ``todo`` in the workers, yielding each :class:`ChunkOutcome` as it
        finishes; :class:`WorkerLost` if a worker dies."""
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        store_arg = None if store is None else str(Path(getattr(store, "folder", store)).resolve())
        pending = {self._ex.submit(_pool_task, plan.only(i), i, store_arg): i for i in todo}
        finished: set[int] = set()
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    try:
                        out = fut.result()
                    except BrokenProcessPool:
                        self._drain()
                        lost = sorted({c for c in self._running.values() if c not in finished
                                       and c in set(pending.values()) | {i}})
                        where = f" in {store_arg}" if store_arg else ""
                        raise WorkerLost(
                            f"a worker process died (killed, or out of memory) while computing chunk(s) "
                            f"{', '.join(map(str, lost)) or i} of {plan.n_chunks}; {len(finished)} chunk(s) "
                            f"finished in this run are kept{where}: run the same command again to resume"
                        ) from None
                    finished.add(i)
                    yield out
        finally:
            for fut in pending:
                fut.cancel()

    def map_local(self, fn, items) -> list:
        """``fn`` of every item (picklable, as ``fn`` is), spread over the workers; results in order.

        For work beside the sweep that a few processes finish sooner than one, such as a study's
        figures (their processes already run; a new pool would import everything again). If a worker
        is lost (killed, out of memory) the items are done here instead, with a warning: they are
        this machine's work, and the sweep's results are already in.
        """
        from concurrent.futures.process import BrokenProcessPool

        items = list(items)
        try:
            return list(self._ex.map(fn, items))
        except BrokenProcessPool:
            warnings.warn("a worker process died; the remaining work is done in this process", RuntimeWarning,
                          stacklevel=2)
            return [fn(x) for x in items]

    def close(self) -> None:
        """Stop the workers now (chunks in flight are abandoned; finished ones are in the store)."""
        procs = list((getattr(self._ex, "_processes", None) or {}).values())
        self._ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
