"""A disk cache of compiled lane programs, so that a repeated run skips tracing, lowering and
compiling.

JAX's persistent compilation cache (`jax_compilation_cache_dir`) skips only the last of
the three steps: it is keyed by the lowered program, so every process still traces and
lowers the sweep's chunk program (several seconds) before it can look the result up. This
cache is keyed instead by what determines the program before it is traced: the lane
function and its static configuration, the shapes, dtypes and static values of the
arguments, the rattlejax source files, the versions of jax, jaxlib, equinox and diffrax,
the devices, `XLA_FLAGS` and the CPU model. A hit deserialises the compiled executable
(`jax.experimental.serialize_executable`); a miss compiles as usual and writes it. Any
problem with an entry (unreadable, stale, refused by XLA, failing on its first run) is a
miss, never an error. The programs are compiled with JAX's persistent cache off: on XLA:CPU
an executable loaded from that cache serialises without its kernels.

On by default, for the library and the command line alike, in `programs/` under
`cache_dir()`: `$RATTLEJAX_CACHE_DIR` if set (`off`, `0`, `none`, `false` or `no` turn it off),
else `$XDG_CACHE_HOME/rattlejax`, else `~/.cache/rattlejax`. Worker processes (the local pool
and Dask workers on a shared filesystem) resolve the same folder. `use(folder)` overrides it
in this process (`use(None)`: off). The lane
runner asks `chunk_program` for its programs: nothing here replaces another module's
attribute. Stdlib-only at import (the command line imports it before jax).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import pickle
import re
import sys
import tempfile
import threading
import time
import typing

logger = logging.getLogger(__name__)

#: Entries not used for this long are deleted when a new one is written.
MAX_AGE_S = 30 * 24 * 3600
#: The newest entries are kept up to this total size (bytes).
MAX_BYTES = 512 * 2**20
_SUFFIX = ".jaxexe"

_UNSET = object()
_override: typing.Any = _UNSET  # set by `use`: a folder, or None for off
_compile_lock = threading.Lock()
_OFF = ("none", "off", "0", "false", "no")


def cache_dir() -> str | None:
    """Where rattlejax keeps compiled programs between runs (None: no cache).

    `$RATTLEJAX_CACHE_DIR` if set (`off`, `0`, `none`, `false` or `no` turn the cache off;
    `default` names the default), else `$XDG_CACHE_HOME/rattlejax`, else
    `~/.cache/rattlejax`. It holds `programs/` (compiled lane programs, keyed by their
    configuration: a repeated run skips tracing, lowering and compiling) and, for the
    command line, `xla/` (JAX's persistent compilation cache). Deleting it is always safe.
    """
    env = os.environ.get("RATTLEJAX_CACHE_DIR", "").strip()
    if env.lower() in _OFF:
        return None
    if env and env.lower() != "default":
        return os.path.abspath(os.path.expanduser(env))
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rattlejax")


def use(folder: str | None) -> None:
    """Keep compiled programs in `folder` in this process, whatever the environment says
    (None: keep none)."""
    global _override
    _override = os.fspath(folder) if folder is not None else None


def folder() -> str | None:
    """The folder compiled programs are kept in now (None: not caching)."""
    if _override is not _UNSET:
        return _override
    d = cache_dir()
    return os.path.join(d, "programs") if d is not None else None


@functools.lru_cache(maxsize=64)
def chunk_program(build: typing.Callable, lane_fn: typing.Callable, cfg: typing.Hashable, ndev: int):
    """The lane runner's chunk program `build(lane_fn, cfg, ndev)`, kept on disk while
    `folder()` is set (looked up at each call, so a change of setting takes effect at once)."""
    name = f"{getattr(lane_fn, '__module__', '?')}.{getattr(lane_fn, '__qualname__', '?')}"
    return DiskCached(build(lane_fn, cfg, ndev), (name, repr(cfg), ndev), name.rsplit(".", 1)[-1])


@functools.cache
def _source_digest() -> str:
    """A hash of every source file of the package: an edit makes every entry stale."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # rattlejax/, above _batch/
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for f in sorted(filenames):
            if f.endswith(".py"):
                p = os.path.join(dirpath, f)
                h.update(os.path.relpath(p, root).encode())
                with open(p, "rb") as fh:
                    h.update(hashlib.sha256(fh.read()).digest())
    return h.hexdigest()


def _cpu_identity() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features", "CPU part"))]
        return "".join(sorted(set(lines)))
    except OSError:
        import platform

        return platform.processor() or platform.machine()


@functools.cache
def _environment_digest() -> str:
    from importlib.metadata import PackageNotFoundError, version

    import jax

    def ver(p):
        try:
            return version(p)
        except PackageNotFoundError:
            return "-"

    devices = jax.devices()
    parts = [
        sys.version,
        *(f"{p}={ver(p)}" for p in ("rattlejax", "jax", "jaxlib", "equinox", "diffrax")),
        devices[0].client.platform,
        devices[0].client.platform_version,
        repr([(d.id, d.device_kind) for d in devices]),
        repr(bool(jax.config.read("jax_enable_x64"))),
        os.environ.get("XLA_FLAGS", ""),
        _cpu_identity(),
        _source_digest(),
    ]
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()


def _is_array(x) -> bool:
    import jax
    import numpy as np

    return isinstance(x, (jax.Array, np.ndarray, np.generic))


def _signature(leaves) -> str | None:
    """Shapes, dtypes and static values of the arguments; None if a static value has no
    stable text (then the call is not cached)."""
    out = []
    for x in leaves:
        if _is_array(x):
            out.append(f"A{tuple(x.shape)}{x.dtype}{getattr(x, 'weak_type', False)}")
        else:
            r = repr(x)
            if " at 0x" in r:
                return None
            out.append(f"S{type(x).__qualname__}:{r}")
    return "|".join(out)


class DiskCached:
    """`fn(*args)` (jittable, returning arrays) compiled once per argument signature and kept
    on disk under the cache folder: arrays are its inputs, everything else is static."""

    def __init__(self, fn: typing.Callable, key: typing.Hashable, label: str):
        self.fn, self.key, self.label = fn, key, label
        self._compiled: dict[str, typing.Any] = {}

    def __call__(self, *args):
        import jax

        where = folder()
        leaves, treedef = jax.tree_util.tree_flatten(args)
        sig = _signature(leaves)
        if where is None or sig is None:
            return self.fn(*args)
        sig = f"{treedef}|{sig}"
        dynamic = [x for x in leaves if _is_array(x)]
        compiled = self._compiled.get(sig)
        if compiled is None:
            digest = hashlib.sha256(f"{_environment_digest()}\x00{self.key!r}\x00{sig}".encode()).hexdigest()
            path = os.path.join(where, f"{self.label}-{digest[:40]}{_SUFFIX}")
            compiled = _load(path)
            if compiled is not None:
                try:  # an entry that loads can still fail on its first run: then it is a miss
                    out = compiled(dynamic)
                    self._compiled[sig] = compiled
                    return out
                except Exception as e:  # noqa: BLE001 - compiled afresh below; real errors recur there
                    _warn(f"{path} loaded but failed to run ({type(e).__name__}); compiling it again")
                    _remove(path)
            made = self._compile(leaves, treedef)
            if made is None:  # not compilable on its own: run it as it is
                self._compiled[sig] = False
                return self.fn(*args)
            compiled, storable = made
            if storable:
                _store(path, compiled)
            self._compiled[sig] = compiled
        if compiled is False:
            return self.fn(*args)
        return compiled(dynamic)

    def _compile(self, leaves, treedef):
        """`(compiled, storable)`, or None if `fn` cannot be compiled ahead of time."""
        import jax

        is_dyn = [_is_array(x) for x in leaves]
        static = [None if d else x for x, d in zip(leaves, is_dyn)]
        fn = self.fn

        def program(dynamic):
            it = iter(dynamic)
            full = [next(it) if d else s for d, s in zip(is_dyn, static)]
            return fn(*jax.tree_util.tree_unflatten(treedef, full))

        try:
            lowered = jax.jit(program).lower([x for x, d in zip(leaves, is_dyn) if d])
            if "custom_call" in lowered.as_text():
                # A custom call (LAPACK, a Python callback) does not survive serialisation on
                # XLA:CPU: a LAPACK program written and loaded again crashed the process.
                logger.debug("rattlejax program cache: %s has custom calls, not written", self.label)
                return lowered.compile(), False
            with _without_persistent_cache():
                return lowered.compile(), True
        except Exception as e:  # noqa: BLE001 - the plain call reports real errors
            logger.debug("rattlejax program cache: %s not compiled ahead of time: %s", self.label, e)
            return None


@contextlib.contextmanager
def _without_persistent_cache():
    """Compile afresh, not from JAX's persistent cache: on XLA:CPU an executable that was
    itself loaded from that cache serialises without its kernels, and the entry written
    from it fails when it runs ("NOT_FOUND: Function ... not found")."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    was = bool(jax.config.jax_enable_compilation_cache)  # pyright: ignore[reportAttributeAccessIssue]
    with _compile_lock:
        cc.reset_cache()  # JAX decides once per process whether the cache is used
        jax.config.update("jax_enable_compilation_cache", False)
        try:
            yield
        finally:
            jax.config.update("jax_enable_compilation_cache", was)
            cc.reset_cache()  # opened again, from the same folder, by the next compile


def _load(path: str):
    """The compiled program at `path`, or None (absent, unreadable or refused)."""
    try:
        with open(path, "rb") as f:
            entry = pickle.load(f)
    except FileNotFoundError:
        return None
    except Exception as e:  # noqa: BLE001 - a damaged entry is a miss
        _warn(f"{path} is damaged ({type(e).__name__}); compiling it again")
        _remove(path)
        return None
    try:
        import jax
        from jax.experimental.serialize_executable import deserialize_and_load

        ids = entry.get("device_ids")
        devices = [d for d in jax.local_devices() if d.id in ids] if ids else None
        if ids and len(devices) != len(ids):
            raise ValueError(f"compiled for devices {ids}, not all here")
        # on the devices it was compiled for (by default all local ones: a one-device program
        # loaded in a process with two devices expected two shards of every argument)
        with _without_tuning_feature_log():
            compiled = deserialize_and_load(entry["executable"], entry["in_tree"], entry["out_tree"], None, devices)
    except Exception as e:  # noqa: BLE001 - refused by this XLA: compile again
        _warn(f"{path} could not be loaded ({type(e).__name__}: {e}); compiling it again")
        _remove(path)
        return None
    try:
        os.utime(path)  # least recently used goes first
    except OSError:
        pass
    return compiled


#: What XLA:CPU logs (at ERROR level, on file descriptor 2) for every program it loads on a
#: CPU whose compile-time features include a tuning flag the host feature list never names.
#: The flags are tuning hints, not instructions, and an entry is keyed on the CPU's model and
#: flags (`_cpu_identity`), so the line is noise; a real missing feature is logged unchanged.
_TUNING_FEATURE_LOG = re.compile(r"cpu_aot_loader.*Target machine feature \+prefer-no-(gather|scatter) is not")


@contextlib.contextmanager
def _without_tuning_feature_log():
    """Drop `_TUNING_FEATURE_LOG` lines from what the process writes to stderr (file
    descriptor 2, where XLA logs) in this block; everything else written there is passed on."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no usable descriptor 2: nothing to filter
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            try:
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines = tmp.read().splitlines(keepends=True)
            kept = b"".join(ln for ln in lines if not _TUNING_FEATURE_LOG.search(ln.decode("utf-8", "replace")))
            if kept:
                os.write(2, kept)


def _device_ids(compiled) -> list[int]:
    """The ids of the devices a compiled program runs on, in ascending order."""
    import jax

    ids = {d.id for sh in jax.tree_util.tree_leaves(compiled.input_shardings) for d in sh.device_set}
    return sorted(ids)


def _store(path: str, compiled) -> None:
    try:
        from jax.experimental.serialize_executable import serialize

        blob, in_tree, out_tree = serialize(compiled)
        data = pickle.dumps(
            {"executable": blob, "in_tree": in_tree, "out_tree": out_tree, "device_ids": _device_ids(compiled)}
        )
        folder = os.path.dirname(path)
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)  # readers see a whole entry or none
        _prune(folder)
    except Exception as e:  # noqa: BLE001 - a cache that cannot be written is no cache, not an error
        logger.debug("rattlejax program cache: not written %s: %s", path, e)


class ProgramCacheWarning(UserWarning):
    """A cached compiled program could not be used; it is compiled again (never a wrong result)."""


def _warn(msg: str) -> None:
    import warnings

    logger.debug("rattlejax program cache: %s", msg)
    warnings.warn(f"rattlejax program cache: {msg}", ProgramCacheWarning, stacklevel=3)


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _prune(folder: str) -> None:
    """Delete entries unused for `MAX_AGE_S`, then the oldest beyond `MAX_BYTES`."""
    now = time.time()
    entries = []
    for name in os.listdir(folder):
        p = os.path.join(folder, name)
        try:
            st = os.stat(p)
        except OSError:
            continue
        if name.endswith(".tmp") and now - st.st_mtime > 3600:
            _remove(p)  # left by a process that was killed while writing
        elif name.endswith(_SUFFIX):
            entries.append((st.st_mtime, st.st_size, p))
    total = 0
    for mtime, size, p in sorted(entries, reverse=True):
        total += size
        if now - mtime > MAX_AGE_S or total > MAX_BYTES:
            _remove(p)
