"""Peak searches per second against a kernel call's lanes and the length of its queue (QUEUE_LANES items a lane).

    python benchmarks/bench_queue.py                       # 1024 grid points, 8 and 16, 2 rounds
    python benchmarks/bench_queue.py --queues 4 8 16 32 --points 512 --out -
    python benchmarks/bench_queue.py --queues 16 --batches 32 64 128 --points 2048 --out results/benchmarks/lanes.md

A kernel call gives its ``batch`` lanes a queue of ``QUEUE_LANES * batch`` points
(:func:`jaxworm.engine.batch.run_items`): a lane whose point is done takes the next, and when the
queue is empty the lanes that are done step on unrecorded until the call's slowest point ends; a
longer queue spreads that tail over more points. This runs the same ``--points`` points of the full
grid (drawn with ``--seed`` from ``results/grid9/grid9.parquet``, each the sweeps' peak search with
its cold check: :func:`jaxworm.engine.peak.peak_over_frequency` with
:data:`jaxworm.studies.sweeps.sweep.SWEEP_CONFIG`) in this process with each queue length of
``--queues`` and each lane count of ``--batches`` (default: the engine's), as a sweep's chunks do:
calls of at most ``QUEUE_LANES * batch`` points. The variants alternate over ``--rounds`` rounds after
one call each that compiles; it prints the median seconds of each, its simulated steps per second,
the ratio to the first and whether every point's row is bit for bit the first variant's (it must
be: every lane steps on its own; that another lane count rounds no differently is measured here and
in ``tests/test_engine.py``, not assumed). Writes ``results/benchmarks/queue.md`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import _machine as mc  # noqa: E402

KEYS = ("best_frequency_Hz", "speed_m_per_s", "status", "steps", "runs", "log_frequency_Hz", "log_speed_m_per_s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queues", type=int, nargs="+", default=[8, 16], help="QUEUE_LANES values, the first the baseline")
    ap.add_argument("--batches", type=int, nargs="+", default=None,
                    help="lanes per kernel call (default: the engine's DEFAULT_BATCH); the first the baseline")
    ap.add_argument("--points", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--table", type=Path, default=mc.ROOT / "results" / "grid9" / "grid9.parquet")
    ap.add_argument("--out", default=str(mc.RESULTS / "queue.md"), help="markdown file, or - to print only")
    args = ap.parse_args(argv)
    if any(q < 1 for q in args.queues) or any(b < 1 for b in args.batches or [1]) or args.points < 1 or args.rounds < 1:
        ap.error("queues, batches, points and rounds must be >= 1")

    before = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    from jaxworm.engine import xla_flags

    xla_flags.configure()
    import check_steady_start as css
    import numpy as np

    from jaxworm.engine import batch, peak
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG, case_designs

    info = mc.describe()
    cases, push, loads, _, envelopes, _, _ = css.table_points(args.table, args.points, args.seed)
    designs = case_designs(cases, envelope=envelopes)
    n = loads.size
    default = batch.QUEUE_LANES
    variants = [(q, b) for b in (args.batches or [batch.DEFAULT_BATCH]) for q in args.queues]

    def call(variant):
        # the peak search of the sweeps; its batcher reads batch.QUEUE_LANES at every call
        q, lanes = variant
        batch.QUEUE_LANES = q
        try:
            return peak.peak_over_frequency(designs, push, loads, config=SWEEP_CONFIG, batch=lanes)
        finally:
            batch.QUEUE_LANES = default

    results, compile_s, times = {}, {}, {v: [] for v in variants}
    for v in variants:
        results[v], compile_s[v] = mc.timed(call, v)
    for _ in range(args.rounds):
        for v in variants:
            times[v].append(mc.timed(call, v)[1])
    base = variants[0]
    steps = float(np.sum(results[base]["steps"]))
    rows = []
    for v in variants:
        q, lanes = v
        same = all(np.array_equal(results[v][k], results[base][k], equal_nan=True) for k in KEYS)
        t = mc.median(times[v])
        rows.append([q, lanes, q * lanes, f"{compile_s[v]:.1f}", f"{t:.1f}", f"{steps / t:.3g}",
                     f"{mc.median(times[base]) / t:.2f}", "yes" if same else "NO"])
    after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    text = "\n".join([
        "# The kernel call's lanes and queue: peak searches against both",
        "",
        f"    python benchmarks/bench_queue.py {' '.join(argv or sys.argv[1:])}".rstrip(),
        "",
        f"Machine: {mc.machine_line(info)}.",
        "",
        f"`uptime` before: `{before}`; after: `{after}`.",
        "",
        f"{n} points of `{args.table.name}` (seed {args.seed}), each the sweeps' peak search with its cold check, "
        f"{steps:.3g} simulated steps, in one process; median of {args.rounds} "
        "rounds (the variants alternating), the first call of each apart (it compiles, or loads the cached kernel).",
        "",
        mc.markdown_table(["QUEUE_LANES", "lanes", "points a call", "first call s", "s", "steps/s",
                           "speed-up over the first", "rows bit for bit the first's"], rows),
        "",
    ])
    print(text)
    if args.out != "-":
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0 if all(r[-1] == "yes" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
