"""The resumable chunk store of a sweep: finished chunks on disk, one file each."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


class ChunkStore:
    """Finished chunks of one sweep, one ``.npz`` file each, under a folder.

    The folder holds a manifest with the sweep's fingerprint (every input that changes its results);
    a store with another fingerprint is from another sweep and is cleared. Files are written to a
    temporary name and renamed, so a chunk is either complete on disk or absent.
    """

    MANIFEST = "manifest.json"

    def __init__(self, folder: str | Path, fingerprint: str, n_chunks: int):
        self.folder = Path(folder)
        self.fingerprint = fingerprint
        self.n_chunks = n_chunks
        self.folder.mkdir(parents=True, exist_ok=True)
        manifest = self.folder / self.MANIFEST
        old = None
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text()).get("fingerprint")
            except (OSError, ValueError):
                old = None
        if old != fingerprint:
            for f in self.folder.glob("chunk_*.npz"):
                f.unlink()
            tmp = manifest.with_suffix(".tmp")
            tmp.write_text(json.dumps({"fingerprint": fingerprint, "n_chunks": n_chunks}))
            os.replace(tmp, manifest)
        self.resumed = sorted(self.done())

    @classmethod
    def attach(cls, folder: str | Path, fingerprint: str, n_chunks: int) -> ChunkStore:
        """The store of a run that another process opened (a sweep's worker): reads and writes chunks,
        never clears the folder or takes the run's lock."""
        self = cls.__new__(cls)
        self.folder, self.fingerprint, self.n_chunks, self.resumed = Path(folder), fingerprint, n_chunks, []
        return self

    def _path(self, i: int) -> Path:
        return self.folder / f"chunk_{i:05d}.npz"

    def done(self) -> set[int]:
        out = set()
        for f in self.folder.glob("chunk_*.npz"):
            try:
                out.add(int(f.stem.split("_")[1]))
            except ValueError:
                continue
        return {i for i in out if i < self.n_chunks}

    def save(self, i: int, result: dict) -> None:
        tmp = self.folder / f".chunk_{i:05d}.{os.getpid()}.tmp.npz"
        np.savez(tmp, **result)
        os.replace(tmp, self._path(i))

    def load(self, i: int) -> dict:
        with np.load(self._path(i)) as z:
            return {k: z[k] for k in z.files}

    def remove(self) -> None:
        for f in self.folder.glob("*"):
            if f.is_file():
                f.unlink()
        try:
            self.folder.rmdir()
        except OSError:
            pass


