"""Peak searches per second against the length of a kernel call's queue: QUEUE_LANES items a lane.

    python benchmarks/bench_queue.py                       # 1024 grid points, 8 and 16, 2 rounds
    python benchmarks/bench_queue.py --queues 4 8 16 32 --points 512 --out -

A kernel call gives its ``batch`` lanes a queue of ``QUEUE_LANES * batch`` points
(:func:`jaxworm.engine.batch.run_items`): a lane whose point is done takes the next, and when the
queue is empty the lanes that are done step on unrecorded until the call's slowest point ends; a
longer queue spreads that tail over more points. This runs the same ``--points`` points of the full
grid (drawn with ``--seed`` from ``results/grid9/grid9.parquet``, each the sweeps' peak search with
its cold check: :func:`jaxworm.engine.peak.peak_over_frequency` with
:data:`jaxworm.studies.sweeps.sweep.SWEEP_CONFIG`) in this process with each queue
length of ``--queues``, the variants alternating over ``--rounds`` rounds after one call each that
compiles; it prints the median seconds of each, its simulated steps per second, the ratio to the
first and whether every point's row is bit for bit the first variant's (it must be: every lane
steps on its own). Writes ``results/benchmarks/queue.md``.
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
    ap.add_argument("--points", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--table", type=Path, default=mc.ROOT / "results" / "grid9" / "grid9.parquet")
    ap.add_argument("--out", default=str(mc.RESULTS / "queue.md"), help="markdown file, or - to print only")
    args = ap.parse_args(argv)
    if any(q < 1 for q in args.queues) or args.points < 1 or args.rounds < 1:
        ap.error("queues, points and rounds must be >= 1")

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

    def call(q):
        # the peak search of the sweeps; its batcher reads batch.QUEUE_LANES at every call
        batch.QUEUE_LANES = q
        try:
            return peak.peak_over_frequency(designs, push, loads, config=SWEEP_CONFIG)
        finally:
            batch.QUEUE_LANES = default

    results, compile_s, times = {}, {}, {q: [] for q in args.queues}
    for q in args.queues:
        results[q], compile_s[q] = mc.timed(call, q)
    for _ in range(args.rounds):
        for q in args.queues:
            times[q].append(mc.timed(call, q)[1])
    base = args.queues[0]
    steps = float(np.sum(results[base]["steps"]))
    rows = []
    for q in args.queues:
        same = all(np.array_equal(results[q][k], results[base][k], equal_nan=True) for k in KEYS)
        t = mc.median(times[q])
        rows.append([q, q * batch.DEFAULT_BATCH, f"{compile_s[q]:.1f}", f"{t:.1f}", f"{steps / t:.3g}",
                     f"{mc.median(times[base]) / t:.2f}", "yes" if same else "NO"])
    after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    text = "\n".join([
        "# The kernel call's queue: peak searches against the queue's length",
        "",
        f"    python benchmarks/bench_queue.py {' '.join(argv or sys.argv[1:])}".rstrip(),
        "",
        f"Machine: {mc.machine_line(info)}.",
        "",
        f"`uptime` before: `{before}`; after: `{after}`.",
        "",
        f"{n} points of `{args.table.name}` (seed {args.seed}), each the sweeps' peak search with its cold check, "
        f"{steps:.3g} simulated steps, {batch.DEFAULT_BATCH} lanes in one process; median of {args.rounds} "
        "rounds (the variants alternating), the first call of each apart (it compiles, or loads the cached kernel).",
        "",
        mc.markdown_table(["QUEUE_LANES", "points a call", "first call s", "s", "steps/s",
                           f"speed-up over {base}", f"rows bit for bit those of {base}"], rows),
        "",
    ])
    print(text)
    if args.out != "-":
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0 if all(r[-1] == "yes" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
