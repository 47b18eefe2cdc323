"""Argument types and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np


class UsageError(Exception):
    """A mistake in the command line, reported as one line and exit status 2."""


def number_list(text: str, *, name: str = "value") -> np.ndarray:
    """Parse ``300,500,700`` or ``start:stop:step`` (stop included) into a float array."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise UsageError(f"a {name} range is start:stop:step, got {text!r}")
            start, stop, step = parts
            if step <= 0 or stop < start:
                raise UsageError(f"a {name} range needs step > 0 and stop >= start, got {text!r}")
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            return start + step * np.arange(count)
        values = np.array([float(p) for p in text.split(",") if p.strip()])
    except ValueError:
        raise UsageError(f"cannot read {name}s from {text!r}: use 300,500,700 or start:stop:step") from None
    if values.size == 0:
        raise UsageError(f"no {name}s given")
    return values


def _listed(text: str, name: str) -> np.ndarray:
    try:
        return number_list(text, name=name)
    except UsageError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def loads_arg(text: str) -> np.ndarray:
    """``--loads``: loads in N, each >= 0."""
    values = _listed(text, "load")
    if np.any(values < 0) or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"loads must be >= 0 N, got {text!r}")
    return values


def frequencies_arg(text: str) -> np.ndarray:
    """``--frequencies``: drive frequencies in Hz, each > 0."""
    values = _listed(text, "frequency")
    if np.any(values <= 0) or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"frequencies must be > 0 Hz, got {text!r}")
    return values


def _scalar(text: str, kind, strict: bool):
    """Parse one number of type ``kind``; > 0 when ``strict``, else >= 0; finite."""
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None
    if not np.isfinite(value) or not (value > 0 if strict else value >= 0):
        raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _scalar(text, float, strict=True)


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    return _scalar(text, float, strict=False)


def positive_int(text: str) -> int:
    """An integer > 0."""
    return _scalar(text, int, strict=True)


def output_path(text: str) -> Path:
    """An output file whose folder exists (or can be made) and is writable."""
    path = Path(text)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot create folder {folder}: {exc.strerror}") from None
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, not a file")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"cannot write {path}")
    return path


def add_direction(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--direction", choices=("push", "pull"), default="push",
                        help="push a compressive load or pull a tensile one (default: push)")


def add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dt", type=positive_float, default=None, metavar="S",
                        help="largest integration step in seconds (default: 0.55 of the stability limit "
                        "of the stiffest mode, about 1.7e-6 s for the prototype); a step above the "
                        "limit is refused")
    parser.add_argument("--settle", type=nonnegative_float, default=0.4, metavar="S",
                        help="simulated seconds of settling before speed is measured (default 0.4)")
    parser.add_argument("--measure-periods", type=positive_int, default=8, metavar="K",
                        help="even number of drive periods over which steady speed is measured (default 8)")


def run_config(args):
    from jaxworm.simulate import RunConfig

    if args.measure_periods % 2:
        raise UsageError("--measure-periods must be even")
    return RunConfig(settle_s=args.settle, n_measure=args.measure_periods, dt_s=args.dt)


class Progress:
    """A one-line progress bar on stderr for long batched runs (silent when stderr is not a tty)."""

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        frac = done / max(total, 1)
        bar = "#" * int(30 * frac)
        elapsed = time.perf_counter() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        self.stream.write(f"\r{self.label} [{bar:<30}] {done}/{total} {elapsed:5.0f}s, ~{eta:4.0f}s left")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()
