"""The resumable chunk store of a batched run: finished chunks on disk beside the final
output, so that an interrupted run keeps what it finished (`ChunkStore`), and the check of
an output path before anything runs (`check_output`)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
import warnings

import numpy as np
import xarray as xr

from .._io import write_csv, write_netcdf


class ChunkStore:
    """Finished chunks of one batched run, one small NetCDF file each, beside the final output.

    `out.nc` is written at the end; while the run goes on its chunks live in
    `out.nc.parts/` with a manifest holding the run's key and chunk layout. A rerun with
    the same key loads them and computes only the missing chunks; a rerun with other
    arguments raises unless `resume=False`. A chunk file that cannot be read (a crash
    while it was written elsewhere, a truncated copy) is deleted and recomputed, with a
    warning; a corrupt manifest or final file is named in the error.

    Finished chunks are written at most every `checkpoint_s` seconds, all those still in
    memory when the run stops early (`flush`: an interruption, a failed chunk, a result
    left incomplete); a run that completes writes only its final file. A process killed
    outright loses at most the last `checkpoint_s` seconds of work.
    """

    #: seconds between writes of finished chunks (0: each chunk as soon as it is finished)
    checkpoint_s: float = 10.0

    def __init__(self, path, key: str, *, resume: bool = True):
        path = os.fspath(path)
        if not path.endswith((".nc", ".csv")):
            raise ValueError(f"output must end in .nc (resumable NetCDF) or .csv, got {path!r}")
        parent = os.path.dirname(os.path.abspath(path))
        if os.path.exists(parent) and not os.path.isdir(parent):
            raise ValueError(f"output {path!r}: {parent!r} is a file, not a directory")
        if os.path.isdir(path):
            raise ValueError(f"output {path!r} is a directory; give a file name ending in .nc or .csv")
        self.path = path
        self.csv = path.endswith(".csv")
        self.key = key
        self.parts = path + ".parts"
        self.n_chunks = 0
        self._final = False
        self._pending: dict[int, dict] = {}  # finished chunks not yet on disk
        self._flushed = time.monotonic()
        if self.csv:
            return
        if not resume:
            shutil.rmtree(self.parts, ignore_errors=True)
            if os.path.exists(path):
                os.remove(path)
        if os.path.exists(path) and not os.path.exists(self.parts):
            old_key = self._read_final_key()
            if old_key != key:
                raise ValueError(
                    f"output {path!r} holds a result computed with other arguments (key {old_key}); "
                    "remove it, choose another path, or pass resume=False to overwrite"
                )
            self._final = True

    def _read_final_key(self):
        try:
            with xr.open_dataset(self.path, engine="h5netcdf") as old:
                return old.attrs.get("sweep_key")
        except Exception as e:  # truncated, foreign or not NetCDF at all
            raise ValueError(
                f"output {self.path!r} exists but cannot be read as NetCDF ({type(e).__name__}: {e}); "
                "it may be truncated or another file: remove it, or choose another path"
            ) from None

    def open(self, n_chunks: int, chunk: int) -> None:
        """Create (or check) the parts directory and manifest for `n_chunks` chunks of `chunk` lanes."""
        self.n_chunks = n_chunks
        self._flushed = time.monotonic()
        if self.csv or self._final:
            return
        manifest = os.path.join(self.parts, "manifest.json")
        if os.path.exists(manifest):
            try:
                with open(manifest) as f:
                    m = json.load(f)
                if not isinstance(m, dict):
                    raise ValueError("not a JSON object")
            except (ValueError, OSError) as e:
                raise ValueError(
                    f"the chunk-store manifest {manifest!r} is corrupt ({e}); remove {self.parts!r} to start over"
                ) from None
            if m.get("key") != self.key or m.get("n_chunks") != n_chunks or m.get("chunk") != chunk:
                raise ValueError(
                    f"{self.parts!r} holds chunks of a run with other arguments; "
                    "remove it or pass resume=False to start over"
                )
        else:
            os.makedirs(self.parts, exist_ok=True)
            tmp = manifest + f".{os.getpid()}.tmp"
            with open(tmp, "w") as f:
                json.dump({"key": self.key, "n_chunks": n_chunks, "chunk": chunk}, f)
            os.replace(tmp, manifest)

    def final_ready(self) -> bool:
        """True when the final NetCDF of this run already exists (nothing to compute)."""
        return self._final

    def load_final(self) -> xr.Dataset:
        with xr.open_dataset(self.path, engine="h5netcdf") as ds:
            return ds.load()

    def _chunk_path(self, c: int) -> str:
        return os.path.join(self.parts, f"chunk_{c:06d}.nc")

    def load_done(self) -> dict:
        if self.csv or not os.path.isdir(self.parts):
            return {}
        done = {}
        for c in range(self.n_chunks):
            p = self._chunk_path(c)
            if not os.path.exists(p):
                continue
            try:
                with xr.open_dataset(p, engine="h5netcdf") as ds:
                    done[c] = {k: ds[k].values for k in ds.data_vars}
            except Exception as e:
                warnings.warn(f"chunk file {p!r} cannot be read ({type(e).__name__}); it is recomputed", stacklevel=2)
                os.remove(p)
        return done

    def write(self, c: int, out: dict) -> None:
        """Keep finished chunk `c`; write the kept chunks when `checkpoint_s` has passed."""
        if self.csv:
            return
        self._pending[c] = out
        if time.monotonic() - self._flushed >= self.checkpoint_s:
            self.flush()

    def flush(self) -> None:
        """Write every finished chunk that is not on disk yet."""
        while self._pending:
            c = min(self._pending)
            self._write_chunk(c, self._pending[c])
            del self._pending[c]
        self._flushed = time.monotonic()

    def _write_chunk(self, c: int, out: dict) -> None:
        ds = xr.Dataset(
            {
                k: (("lane_in_chunk",) + tuple(f"d{i}" for i in range(1, np.ndim(v))), np.asarray(v))
                for k, v in out.items()
            }
        )
        p = self._chunk_path(c)
        tmp = f"{p}.{os.getpid()}.tmp"
        ds.to_netcdf(tmp, engine="h5netcdf")
        os.replace(tmp, p)  # atomic: a chunk file is either complete or absent

    def finish(self, ds: xr.Dataset, complete: bool) -> None:
        if not complete:
            self.flush()
            return
        if self.csv:
            write_csv(ds, self.path)
            return
        tmp = f"{self.path}.{os.getpid()}.tmp"
        write_netcdf(ds, tmp)
        os.replace(tmp, self.path)
        self._pending.clear()  # they are in the final file
        shutil.rmtree(self.parts, ignore_errors=True)


def check_output(path) -> None:
    """An output path a batch can write, checked before the run: a `.nc` or `.csv` name, its
    folder created if missing, and writable.

    **Raises:**

    `TypeError` for a path that is not a string or path-like; `ValueError` naming the path and
    what is wrong with it.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"output must be a path ending in .nc or .csv, got {path!r} ({type(path).__name__})")
    path = os.fspath(path)
    if not path.endswith((".nc", ".csv")):
        raise ValueError(f"output must end in .nc (resumable NetCDF) or .csv, got {path!r}")
    if os.path.isdir(path):
        raise ValueError(f"output {path!r} is a directory; give a file name ending in .nc or .csv")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.exists(parent) and not os.path.isdir(parent):
        raise ValueError(f"output {path!r}: {parent!r} is a file, not a directory")
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as e:
        raise ValueError(f"output {path!r}: its folder {parent!r} cannot be created ({e.strerror or e})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"output {path!r}: its folder {parent!r} is not writable")
    try:  # a real write, for file systems that let access() pass and refuse the file (/proc, read-only mounts)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".rattlejax-write-check-")
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        raise ValueError(f"output {path!r}: cannot write in {parent!r} ({e.strerror or e})") from None
