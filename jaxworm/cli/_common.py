"""Argument types and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: ``jaxworm optimize``'s iterations by default: :data:`jaxworm.studies.design.optimize.DEFAULT_ITERATIONS`, a
#: plain number here so that ``--help`` answers without starting jax (a test keeps the two the same).
OPTIMIZE_ITERATIONS = 120
#: ``jaxworm optimize --robust``'s iterations of the robust search by default (each a batch over every drawn model).
ROBUST_OPTIMIZE_ITERATIONS = 40


class UsageError(Exception):
    """A mistake in the command line, reported as one line and exit status 2."""


def number_list(text: str, *, name: str = "value") -> np.ndarray:
    """Parse ``300,500,700`` or ``start:stop:step`` (stop included) into a float array.

    Every entry must be a finite number (``1,,2`` and a trailing comma are refused, not skipped) and
    a range expands to at most :data:`jaxworm.studies.sweeps.defaults.MAX_LIST_VALUES` values.
    """
    from jaxworm.studies.sweeps.defaults import MAX_LIST_VALUES

    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise UsageError(f"a {name} range is start:stop:step, got {text!r}")
            if not all(np.isfinite(parts)):
                raise UsageError(f"a {name} range needs finite numbers, got {text!r}")
            start, stop, step = parts
            if step <= 0 or stop < start:
                raise UsageError(f"a {name} range needs step > 0 and stop >= start, got {text!r}")
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            if count > MAX_LIST_VALUES:
                raise UsageError(f"the {name} range {text!r} has {count:.3g} values, more than {MAX_LIST_VALUES}; "
                                 "use a larger step")
            return start + step * np.arange(count)
        items = [p.strip() for p in text.split(",")]
        if not text:
            raise UsageError(f"no {name}s given")
        if any(not p for p in items):
            raise UsageError(f"an empty entry in the {name} list {text!r}: use 300,500,700 or start:stop:step")
        if len(items) > MAX_LIST_VALUES:
            raise UsageError(f"{len(items)} {name}s, more than {MAX_LIST_VALUES}")
        values = np.array([float(p) for p in items])
    except ValueError:
        raise UsageError(f"cannot read {name}s from {text!r}: use 300,500,700 or start:stop:step") from None
    if values.size == 0:
        raise UsageError(f"no {name}s given")
    return values


def number_text(values) -> str:
    """``values`` written as :func:`number_list` reads them: ``start:stop:step`` when they are four or
    more evenly spaced, else comma separated (for the defaults a help text shows)."""
    v = np.asarray([float(x) for x in values])
    if v.size >= 4:
        step = np.diff(v)
        if step[0] > 0 and np.allclose(step, step[0]):
            return f"{v[0]:g}:{v[-1]:g}:{step[0]:g}"
    return ",".join(f"{x:g}" for x in v)


def _listed(text: str, name: str) -> np.ndarray:
    try:
        return number_list(text, name=name)
    except UsageError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _once(values: np.ndarray, text: str, name: str) -> np.ndarray:
    """Refuse a list that names a value twice (every row of the result would be there twice)."""
    unique, counts = np.unique(values, return_counts=True)
    if np.any(counts > 1):
        twice = ", ".join(f"{v:g}" for v in unique[counts > 1][:3])
        raise argparse.ArgumentTypeError(f"the {name} list {text!r} names {twice} more than once; give each "
                                         f"{name} once")
    return values


def loads_arg(text: str) -> np.ndarray:
    """``--loads``: loads in N, each inside the model's load range
    (:data:`jaxworm.physics.factors.LOAD_RANGE_N`, :func:`~jaxworm.physics.factors.load_problems`),
    each once."""
    from jaxworm.physics.factors import load_problems

    values = _listed(text, "load")
    problems = load_problems(values)
    if problems:
        raise argparse.ArgumentTypeError("; ".join(problems))
    return _once(values, text, "load")


def load_arg(text: str) -> float:
    """``--load``: one load in N inside the model's load range (:func:`loads_arg` of one value)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    from jaxworm.physics.factors import load_problems

    problems = load_problems(value)
    if problems:
        raise argparse.ArgumentTypeError("; ".join(problems))
    return value


def positive_load_arg(text: str) -> float:
    """``--load`` of a command that needs a load > 0 N (power density is zero without one)."""
    value = load_arg(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0 N, got {text!r}")
    return value


def frequencies_arg(text: str) -> np.ndarray:
    """``--frequencies``: drive frequencies in Hz, each > 0, each once."""
    values = _listed(text, "frequency")
    if np.any(values <= 0) or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"frequencies must be > 0 Hz, got {text!r}")
    return _once(values, text, "frequency")


def _scalar(text: str, kind, strict: bool):
    """Parse one number of type ``kind``; > 0 when ``strict``, else >= 0; finite."""
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None
    if not np.isfinite(value) or not (value > 0 if strict else value >= 0):
        raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} 0, got {text!r}")
    return value


def existing_path(text: str) -> Path:
    """An argument type: a path that exists (what a command reads)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    return path


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _scalar(text, float, strict=True)


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    return _scalar(text, float, strict=False)


def positive_int(text: str) -> int:
    """An integer > 0."""
    return _scalar(text, int, strict=True)


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    return _scalar(text, int, strict=False)


def _existing_ancestor(path: Path) -> Path:
    """``path`` if it exists, else the nearest path above it that does."""
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


def _nearest_folder(folder: Path) -> Path:
    """``folder`` or, if it does not exist yet, the nearest folder above it that does; refused if that
    is not a folder in which this process can create one (tried with a folder that is removed at once)."""
    probe = _existing_ancestor(folder)
    if not probe.is_dir():
        raise argparse.ArgumentTypeError(f"cannot create folder {folder}: {probe} is a file")
    if probe != folder:
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".jaxworm-probe-", dir=probe))
        except OSError as exc:
            raise argparse.ArgumentTypeError(f"cannot create folder {folder}: {exc.strerror}") from None
    else:  # a file is made and removed at once: permissions alone do not tell (root, /proc, read-only mounts)
        try:
            fd, name = tempfile.mkstemp(prefix=".jaxworm-probe-", suffix=".tmp", dir=probe)
        except OSError as exc:
            raise argparse.ArgumentTypeError(f"cannot write into {probe}: {exc.strerror}") from None
        os.close(fd)
        os.unlink(name)
    return probe


def _writable_target(path: Path) -> Path:
    """``path`` if it can be written: not a folder, and its folder exists and is writable, or can be
    created. Creates nothing: a refused run leaves no folder behind."""
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, not a file")
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write {path}")
    _nearest_folder(path.parent if str(path.parent) else Path("."))
    return path


@contextlib.contextmanager
def reserved(files=(), *, folders=(), inputs=(), own_folder: Path | None = None):
    """Reserve a command's outputs before its work (:func:`jaxworm.io.outputs.reserve`: checked against
    its ``inputs``, locked), saying on stderr which folders it had to make (not ``own_folder``, the
    output folder a command is asked to fill)."""
    from jaxworm.io import outputs

    with outputs.reserve(files, folders, inputs=inputs) as r:
        own = None if own_folder is None else Path(own_folder).absolute()
        made = [m for m in r.made if m != own]
        if made:
            print(f"note: {made[0]} did not exist: made {made[-1]} for the outputs", file=sys.stderr)
        yield r


def read_input(path: Path, kinds):
    """An input table read and checked by :func:`jaxworm.io.inputs.read_table` (notes on stderr)."""
    from jaxworm.io import inputs
    from jaxworm.studies.sweeps.budget import input_domain

    table = inputs.read_table(path, kinds, input_domain())
    for note in table.notes():
        print(f"note: {note}", file=sys.stderr)
    return table


def check_disk_space(path: Path, nbytes: float, *, shrink: str) -> None:
    """Refuse (one line) to write about ``nbytes`` to ``path`` when its file system has less free space
    (the nearest existing folder's); ``shrink`` says how to ask for less."""
    import shutil

    try:
        free = shutil.disk_usage(_existing_ancestor(path.parent if str(path.parent) else Path("."))).free
    except OSError:  # cannot tell: the write itself reports a full disk
        return
    if nbytes > free:
        raise UsageError(f"{path} would take about {size_text(nbytes)}, more than the {size_text(free)} free on "
                         f"its disk; {shrink}")


def size_text(nbytes: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} bytes"


def output_path(text: str) -> Path:
    """An output file whose folder exists or can be made, and is writable (nothing is created yet:
    :mod:`jaxworm.io.outputs` makes the folder when it writes)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty file name")
    return _writable_target(Path(text))


def output_file(*suffixes: str, what: str = "table", usual: str | None = None):
    """An ``--out``-style argument type: :func:`output_path` whose suffix is one of ``suffixes``
    (``usual``, default the first, is the one suggested). ``--out F.png`` for a table is refused, not
    written over by its figure."""
    usual = usual or suffixes[0]

    def parse(text: str) -> Path:
        path = output_path(text)
        if path.suffix.lower() not in suffixes:
            shown = " or ".join(suffixes)
            raise argparse.ArgumentTypeError(
                f"{text!r}: the {what} is written as {shown}, so name it {path.with_suffix(usual).name}"
                + (" (its figure goes beside it as .png)" if what == "table" else ""))
        return path

    parse.__name__ = f"{what} file"
    return parse


def output_folder(text: str) -> Path:
    """An output folder: an existing folder or one that can be made (made when the run writes)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty folder name")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file, not a folder")
    _nearest_folder(path)
    return path


def add_budget_options(parser: argparse.ArgumentParser) -> None:
    """``--max-steps``, ``--max-run-steps`` and ``--max-memory``: the limits of :mod:`jaxworm.studies.sweeps.budget`."""
    from jaxworm.studies.sweeps import defaults  # the limits alone: the budget itself imports jax

    minutes = defaults.DEFAULT_MAX_STEPS / defaults.TWO_CORE_STEPS_PER_S / 60
    parser.add_argument("--max-steps", type=positive_float, default=defaults.DEFAULT_MAX_STEPS, metavar="N",
                        help=f"refuse to start if all runs together would take more integration steps than this "
                        f"(default {defaults.DEFAULT_MAX_STEPS:g}, ~{minutes:.0f} min on two cores)")
    parser.add_argument("--max-run-steps", type=positive_float, default=defaults.DEFAULT_MAX_RUN_STEPS, metavar="N",
                        help=f"refuse to start if one run would take more integration steps than this "
                        f"(default {defaults.DEFAULT_MAX_RUN_STEPS:g})")
    parser.add_argument("--max-memory", type=positive_float, default=None, metavar="GIB",
                        help="refuse to start if the run would need more memory than this, in GiB (default: half "
                        "of this machine's)")


def check_budget(args, budget):
    """Refuse (one line) a request above the limits of ``args`` (:func:`add_budget_options`); the
    budget otherwise (for the provenance)."""
    mem = getattr(args, "max_memory", None)
    return budget.check(max_steps=getattr(args, "max_steps", None), max_run_steps=getattr(args, "max_run_steps", None),
                        max_memory_bytes=None if mem is None else mem * 2**30)


#: Formats a figure is written in (``--format``): a raster image, or vector graphics to print.
FIGURE_FORMATS = ("png", "svg", "pdf")


def add_figure_options(parser: argparse.ArgumentParser) -> None:
    """``--format png|svg|pdf`` and ``--dpi N``: how a command writes its figures."""
    parser.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="figure format: png (default), or svg or pdf (vector, to print)")
    parser.add_argument("--dpi", type=positive_int, default=None, metavar="N",
                        help="resolution of a png figure, dots per inch (default: 120-130, each figure's own); "
                        "also the resolution of anything rasterised inside a vector figure")


def figure_path(args, table: Path) -> Path:
    """Where the figure of the table ``table`` goes: beside it, in ``--format``."""
    return table.with_suffix("." + getattr(args, "format", "png"))


#: Options that name where a command writes: in the record's command line, not in its settings.
OUTPUT_OPTIONS = ("func", "out", "plot", "make_data")


def record(args, settings: dict | None = None, *, spec=None, seed=None, budget=None, run=None) -> dict:
    """The provenance of every table this command writes (:func:`jaxworm.io.tables.provenance`): its
    options (all but where it writes) and ``settings``, the spec, seed, budget and what the run did."""
    from jaxworm.io.tables import provenance

    options = {k: v for k, v in vars(args).items() if k not in OUTPUT_OPTIONS}
    return provenance({"options": options, **(settings or {})}, spec, seed, budget=budget, run=run)


def write_csv(path, frame, meta: dict, **to_csv) -> Path:
    """A table as CSV with its provenance beside it (``F.csv.meta.json``; :func:`jaxworm.io.tables.write_table`)."""
    import pandas as pd

    from jaxworm.io.tables import write_table

    if not isinstance(frame, pd.DataFrame):  # rows of dicts, with their columns
        columns = to_csv.pop("columns", None)
        frame = pd.DataFrame(list(frame), columns=columns)
    return write_table(frame, path, meta, **to_csv)


def add_design_options(parser: argparse.ArgumentParser, *, what: str = "evaluate a modified design") -> None:
    """``--set FACTOR=VALUE`` (repeatable) and ``--envelope grow|fixed``: the design a one-design
    command runs (:func:`design_of`)."""
    from jaxworm.physics.choices import DEFAULT_ENVELOPE, ENVELOPES  # not the factors: they import jax

    parser.add_argument("--set", action="append", default=[], metavar="FACTOR=VALUE",
                        help=f"{what}: a design-factor multiplier on the prototype "
                        "(e.g. stack_length=1.2, tube_material=2A12); repeatable")
    parser.add_argument("--envelope", choices=ENVELOPES, default=DEFAULT_ENVELOPE,
                        help="how the housing follows parts that --set resizes: grow (default: its diameter, the "
                        "support plates and the tube's length follow at the prototype's clearances and walls) or "
                        "fixed (the paper's 49 mm envelope)")


def design_of(args, load_N=None):
    """The design of ``--set`` and ``--envelope`` (the prototype without ``--set``), refused (one line
    naming the binding limit) when it cannot be built at the largest of ``load_N``
    (:func:`jaxworm.physics.factors.design_from_settings`)."""
    from jaxworm.physics.factors import design_from_settings

    design, _ = design_from_settings(args.set, envelope=getattr(args, "envelope", "grow"),
                                     load_N=None if load_N is None else float(np.max(load_N)))
    return design


def add_direction(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--direction", choices=("push", "pull"), default="push",
                        help="push a compressive load or pull a tensile one (default: push)")


def add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dt", type=positive_float, default=None, metavar="S",
                        help="largest integration step in seconds (default: 0.9 of the stability limit "
                        "of the stiffest mode, about 2.3e-6 s for the prototype); a step above the "
                        "limit is refused")
    add_start_option(parser)
    parser.add_argument("--settle", type=nonnegative_float, default=0.4, metavar="S",
                        help="with --start rest: simulated seconds of settling before speed is measured "
                        "(default 0.4)")
    parser.add_argument("--measure-periods", type=positive_int, default=8, metavar="K",
                        help="even number of drive periods over which steady speed is measured (default 8)")
    parser.add_argument("--accel-periods", type=nonnegative_int, default=60, metavar="K",
                        help="with --start steady: most periods the steady start may accelerate before a run that "
                        "has not reached its periodic state is reported not_steady (default 60)")
    add_budget_options(parser)


def add_start_option(parser: argparse.ArgumentParser, default: str | None = "steady") -> None:
    """``--start steady|rest``: how a run reaches its steady state (see jaxworm.engine.plans).

    Not added where the command already has a ``--start`` of its own (``calibrate``'s starting
    parameters); its runs then take the steady start.
    """
    from jaxworm.engine.defaults import STARTS  # not the engine itself: it imports jax

    if "--start" in parser._option_string_actions:
        return
    parser.add_argument("--start", choices=STARTS, default=default,
                        help="steady (default): drive the slow coupler wind-ups to their periodic state by projective "
                        "acceleration and measure once they are at rest; rest: start with the motors at rest and "
                        "settle for a time")


def run_config(args):
    from jaxworm.engine.plans import RunConfig

    if args.measure_periods % 2:
        raise UsageError("--measure-periods must be even")
    start = getattr(args, "start", None)  # calibrate's --start is a list of starting values instead
    return RunConfig(settle_s=args.settle, n_measure=args.measure_periods, dt_s=args.dt,
                     start=start if isinstance(start, str) else "steady",
                     accel_periods=getattr(args, "accel_periods", RunConfig.accel_periods))


class Progress:
    """Progress of long batched runs on stderr: a one-line bar on a terminal; elsewhere (a log file,
    a batch job) a plain line at most every ``interval_s`` seconds and one when the run is done."""

    def __init__(self, label: str, stream=None, interval_s: float = 30.0):
        self.label = label
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.interval_s = interval_s
        self.last = -math.inf

    def __call__(self, done: int, total: int) -> None:
        frac = done / max(total, 1)
        elapsed = time.perf_counter() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        if self.tty:
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r{self.label} [{bar:<30}] {done}/{total} {elapsed:5.0f}s, ~{eta:4.0f}s left")
            if done >= total:
                self.stream.write("\n")
        elif done >= total or elapsed - self.last >= self.interval_s:
            self.last = elapsed
            left = "" if done >= total or done == 0 else f", ~{eta:.0f} s left"
            self.stream.write(f"{self.label}: {done}/{total} ({100 * frac:.0f} %) after {elapsed:.0f} s{left}\n")
        self.stream.flush()


def add_chunk_option(p) -> None:
    """``--chunk-points``, the size of the chunks of a command that runs them and resumes from them."""
    from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS  # plain numbers: jax does not start

    p.add_argument("--chunk-points", type=positive_int, default=DEFAULT_CHUNK_POINTS, metavar="P",
                   help="(design, load) points per chunk, the unit of work and of resuming (default "
                   f"{DEFAULT_CHUNK_POINTS}; at least one chunk a worker)")


def add_worker_options(p) -> None:
    """``--workers`` and ``--fresh``, the options of every command that runs chunks on worker processes."""
    p.add_argument("--workers", type=positive_int, default=None, metavar="K",
                   help="worker processes, each pinned to one core (default: every core this process may use)")
    p.add_argument("--fresh", action="store_true", help="ignore finished chunks of an earlier run and start over")


def worker_count(args) -> int:
    """``--workers``, or every core this process may use when it is not given."""
    from jaxworm.parallel.workers import available_cores

    return args.workers if args.workers is not None else len(available_cores())


def note_interrupted(out: Path) -> None:
    """Say so (stderr) when an earlier run stopped while writing the output set in ``out``."""
    from jaxworm.io import outputs

    if outputs.OutputSet.interrupted(out):
        print(f"note: an earlier run stopped while writing the files in {out} ({outputs.OutputSet.MARKER}); "
              "writing them all again", file=sys.stderr)


def parse_bounds(items):
    """``--bounds FACTOR=LO:HI`` items as {factor: (lo, hi)}, each refused (one line) unless two finite numbers."""
    out = {}
    for text in items:
        name, sep, rng = text.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            out[name.strip().replace("-", "_")] = (float(lo), float(hi))
        except ValueError:
            raise UsageError(f"a bound is FACTOR=LO:HI, got {text!r}") from None
        if not sep or not sep2:
            raise UsageError(f"a bound is FACTOR=LO:HI, got {text!r}")
        if not all(math.isfinite(v) for v in out[name.strip().replace("-", "_")]):
            raise UsageError(f"a bound needs finite numbers, got {text!r}")
    return out
