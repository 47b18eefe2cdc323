"""Result tables that carry their provenance: Parquet with metadata, or CSV with a sidecar.

Every table jaxworm writes says how it was made, in one record (:func:`provenance`): the jaxworm,
jax, numpy, pandas and pyarrow versions, the git commit of the checkout jaxworm was imported from
(and whether its package differs from it), the device, the command line, the settings and spec, the
seed, the UTC time, the budget the command checked and what the run did (``run``: points, chunks,
simulated steps, times; never which worker process took which chunk). A Parquet file
(``F.parquet``, via pandas and pyarrow) keeps it as JSON in its schema metadata under the key
``jaxworm``; a CSV file (``F.csv``) gets it in a sidecar ``F.csv.meta.json``; a set of files (an
:class:`~jaxworm.io.outputs.OutputSet`) in its manifest too. Both are written atomically (a temporary
file beside the target, then renamed), so a killed run never leaves half a table. :func:`read_table`
reads either back with its provenance.

Two runs of the same request differ in a record only in :data:`VOLATILE` (when, the command line
with its output paths, how long it took and how much it resumed): :func:`stable` leaves those out,
so that a killed and resumed run can be compared with a straight one. CSV numbers are written with
:data:`CSV_DIGITS` significant digits (``0.82``, not the ``0.8199999999999997`` of a sum).
"""

from __future__ import annotations

import functools
import json
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

#: The key of the provenance in a Parquet file's schema metadata.
METADATA_KEY = "jaxworm"
#: Suffixes :func:`write_table` understands.
TABLE_SUFFIXES = (".parquet", ".csv")
#: Significant digits of the numbers in a CSV table (float64 holds 15-17; a result's last digits are
#: rounding).
CSV_DIGITS = 10
#: What a record holds that two runs of one request do not share: top-level keys, and keys of ``run``.
VOLATILE = ("time_utc", "command")
VOLATILE_RUN = ("wall_s", "compute_s", "chunks_computed", "chunks_resumed", "computed_steps")
#: What a run's ``info`` holds that is no provenance: which worker took which chunk, and each chunk's time.
RUN_LEFT_OUT = ("chunk_workers", "chunk_seconds")


def _plain(x):
    """``x`` as JSON-able data (:func:`jaxworm.io.outputs.json_safe`; other objects as their ``repr``)."""
    from . import outputs

    return outputs.json_safe(x, other=repr)


@functools.lru_cache(maxsize=1)
def git_commit() -> dict | None:
    """The git commit of the checkout jaxworm is imported from and whether its ``jaxworm/`` differs
    from it (``{"commit": ..., "dirty": ...}``); None when jaxworm is no checkout (an installed wheel)
    or git is missing. Read once a process: the command line reads it as a command starts, so a run's
    record names the code it started with even when the checkout changes while it runs."""
    package = Path(__file__).resolve().parents[1]
    root = package.parent
    if not (root / ".git").exists():
        return None
    try:
        def git(*args):
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10,
                                  check=True).stdout.strip()

        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no", "--", package.name))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty}


def run_record(info: dict | None) -> dict | None:
    """What a run did (its ``info``: points, chunks, steps, times) without :data:`RUN_LEFT_OUT`.

    ``simulated_steps`` is the steps behind every row of the table; a resumable run's own
    ``simulated_steps`` (the chunks it computed, not those it resumed) becomes ``computed_steps``."""
    if info is None:
        return None
    out = {k: v for k, v in info.items() if k not in RUN_LEFT_OUT}
    if "table_steps" in out:
        out["computed_steps"] = out.pop("simulated_steps", None)
        out["simulated_steps"] = out.pop("table_steps")
    return out


def provenance(settings: dict | None = None, spec=None, seed: int | None = None, *, budget=None,
               run: dict | None = None) -> dict:
    """How a table was made: versions, git commit, device, command, settings, spec, seed, UTC time, the
    budget checked (a :class:`jaxworm.studies.sweeps.budget.Budget` or its numbers) and what the run did
    (:func:`run_record` of its ``info``), as JSON-able data."""
    import jax
    import numpy as np

    from jaxworm._version import __version__

    try:
        import pandas

        pandas_version = pandas.__version__
    except ImportError:  # pragma: no cover
        pandas_version = None
    try:
        import pyarrow

        pyarrow_version = pyarrow.__version__
    except ImportError:  # pragma: no cover
        pyarrow_version = None
    devices = jax.devices()
    return _plain({
        "jaxworm_version": __version__,
        "git": git_commit(),
        "jax_version": jax.__version__,
        "numpy_version": np.__version__,
        "pandas_version": pandas_version,
        "pyarrow_version": pyarrow_version,
        "python_version": sys.version.split()[0],
        "platform": platform.platform(),
        "device": {"platform": devices[0].platform, "kind": devices[0].device_kind, "count": len(devices)},
        "float64": bool(jax.config.jax_enable_x64),
        "command": " ".join(sys.argv),
        "settings": settings or {},
        "spec": spec,
        "seed": seed,
        "time_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "budget": budget,
        "run": run_record(run),
    })


def stable(meta: dict) -> dict:
    """``meta`` without what two runs of the same request do not share (:data:`VOLATILE`)."""
    out = {k: v for k, v in meta.items() if k not in VOLATILE}
    if isinstance(out.get("run"), dict):
        out["run"] = {k: v for k, v in out["run"].items() if k not in VOLATILE_RUN}
    if isinstance(out.get("source_provenance"), dict):
        out["source_provenance"] = stable(out["source_provenance"])
    return out


def sidecar_path(path: str | Path) -> Path:
    """Where the provenance of a CSV table lives: ``F.csv.meta.json``."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def _check_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise ValueError(f"{path}: a table is written as .parquet or .csv, not {suffix or 'no suffix'!r}")
    return suffix


def _atomic(path: Path, write) -> None:
    from .outputs import write_with

    write_with(path, write)


def write_sidecar(path: str | Path, meta: dict | None) -> Path:
    """The provenance of the CSV table ``path`` into ``F.csv.meta.json`` (written after the table)."""
    from .outputs import write_text

    return write_text(sidecar_path(path), json.dumps(_plain(meta or {}), indent=1, sort_keys=True,
                                                     allow_nan=False) + "\n")


def write_table(frame, path: str | Path, meta: dict | None = None, *, float_format: str | None = None) -> Path:
    """Write a pandas DataFrame as Parquet (provenance in its metadata) or CSV (provenance beside it,
    numbers with ``float_format``, default :data:`CSV_DIGITS` significant digits, NaN as empty)."""
    path = Path(path)
    suffix = _check_suffix(path)
    text = json.dumps(_plain(meta or {}), sort_keys=True, allow_nan=False)
    if suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), METADATA_KEY.encode(): text.encode()})
        _atomic(path, lambda tmp: pq.write_table(table, tmp))
    else:
        fmt = float_format or f"%.{CSV_DIGITS}g"
        _atomic(path, lambda tmp: _plain_numbers(frame).to_csv(tmp, index=False, float_format=fmt))
        write_sidecar(path, meta)
    return path


def _plain_numbers(frame):
    """``frame`` with the floats of its text columns (a sweep's ``factor_value`` holds numbers and
    names) rounded to :data:`CSV_DIGITS` digits, as ``float_format`` rounds the float columns."""
    out = None
    for c in frame.columns:
        col = frame[c]
        if col.dtype == object and col.map(lambda v: isinstance(v, float)).any():
            out = frame.copy() if out is None else out
            out[c] = col.map(lambda v: float(f"{v:.{CSV_DIGITS}g}") if isinstance(v, float) else v)
    return frame if out is None else out


def read_metadata(path: str | Path) -> dict:
    """The provenance of a table written by :func:`write_table` (``{}`` if it has none)."""
    path = Path(path)
    if _check_suffix(path) == ".parquet":
        import pyarrow.parquet as pq

        raw = (pq.read_schema(path).metadata or {}).get(METADATA_KEY.encode())
        where = f"{path} (its {METADATA_KEY!r} metadata)"
    else:
        side = sidecar_path(path)
        raw = side.read_bytes() if side.exists() else None
        where = str(side)
    if not raw:
        return {}
    try:  # a damaged provenance is named, not a bare JSON error
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{where}: not the JSON provenance of a table ({exc})") from None
    return meta if isinstance(meta, dict) else {}


def read_table(path: str | Path):
    """A table (.parquet or .csv) as a pandas DataFrame, and its provenance."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no such table: {path}")
    try:
        frame = pd.read_parquet(path) if _check_suffix(path) == ".parquet" else pd.read_csv(path)
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:  # a damaged or foreign file
        raise ValueError(f"cannot read the table {path}: {exc}") from None
    if _check_suffix(path) == ".csv":  # an empty cell of a text column is an empty text (a buildable
        for col in frame.columns:      # design's binding_limit), as Parquet keeps it, not a missing number
            values = frame[col].dropna()
            if len(values) and frame[col].isna().any() and all(isinstance(v, str) for v in values):
                frame[col] = frame[col].fillna("")
            elif len(values) == 0 and col in _TEXT_COLUMNS:
                frame[col] = ""
    return frame, read_metadata(path)


#: Text columns of the sweep tables that may be empty in every row (no design failed a limit).
_TEXT_COLUMNS = ("binding_limit", "violated_limits", "nearest_limit")
