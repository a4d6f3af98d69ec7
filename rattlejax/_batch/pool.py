"""Local worker processes for the lane runner: one single-threaded JAX process per CPU core.

In one process with one JAX device per core, XLA:CPU's thunk executor spreads the ~500
small kernels of a sweep step over a thread pool that all devices share, and the
hand-offs between threads cost more CPU time than the kernels themselves (2 cores: about
1.8 us of CPU per lane-step at 128 lanes per device, 0.8 us in a process pinned to one
core; see BENCHMARKS.md). A process pinned to one core runs its kernels back to back. So
`run_lanes(executor="auto")` (the sweep's default) sends a batch of two or more chunks to a
pool of such processes, one per core; a smaller batch, a GPU, several JAX processes, or an
explicit `devices=` stay in the calling process.

The pool starts on first use and stays up for the session (its processes keep their
compiled programs), and is stopped at exit. A worker is `python -m rattlejax._batch.worker`
(a fresh interpreter: nothing of the caller's script is re-run in it) with one JAX CPU
device, the caller's compile caches, and SIGINT ignored (Ctrl-C is the caller's to
handle). A worker that dies fails its chunk (reported by the runner with the chunk's
lanes) and is restarted for the next. `RATTLEJAX_WORKERS=N` sets the number of processes;
`0` or `1` turns the pool off.

This module imports nothing heavy.
"""

from __future__ import annotations

import atexit
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
from concurrent.futures import Executor, Future

_lock = threading.Lock()
_pool: WorkerPool | None = None
_pool_key = None

#: The least expected work (lane-steps) of a batch for which `executor="auto"` starts the
#: pool; a pool already running takes any batch of two or more chunks. 0 in the library (a
#: session's later batches reuse the workers); the command line, one batch per process,
#: sets `CLI_START_WORK` through `set_start_work`.
start_work: float = 0.0
#: Where starting the workers pays off in a one-batch process (2-core Zen 3, warm caches:
#: two workers start in about 2.5 s more than the calling process needs, and then run a
#: fixed-step sweep about 0.3 us per lane-step faster): ~8e6 lane-steps, some five default
#: 1024-lane sweeps. See BENCHMARKS.md.
CLI_START_WORK = 1e7


def set_start_work(work: float) -> float:
    """Start the pool in this process only for a batch of at least `work` expected lane-steps
    (`start_work`); returns the previous setting, to restore it."""
    global start_work
    previous, start_work = start_work, float(work)
    return previous


def cpu_cores() -> list[int]:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def default_workers() -> int:
    """Worker processes of `run_lanes(executor="auto")`: `RATTLEJAX_WORKERS` if set, else one
    per core; 1 means no pool."""
    want = os.environ.get("RATTLEJAX_WORKERS", "").strip()
    if not want:
        return len(cpu_cores())
    try:
        n = int(want)
    except ValueError:
        n = -1
    if n < 0:
        raise ValueError(f"RATTLEJAX_WORKERS must be an integer >= 0 (0 or 1: no worker processes), got {want!r}")
    return max(n, 1)


# ---------------------------------------------------------------------------------
# Messages: 8-byte length, then a pickle


def send(fd: int, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(struct.pack("<Q", len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def recv(fd: int):
    """The next message, or raise EOFError when the other side has gone."""
    (n,) = struct.unpack("<Q", _read(fd, 8))
    return pickle.loads(_read(fd, n))


def _read(fd: int, n: int) -> bytes:
    chunks = []
    while n:
        b = os.read(fd, min(n, 1 << 24))
        if not b:
            raise EOFError
        chunks.append(b)
        n -= len(b)
    return b"".join(chunks)


class WorkerDied(RuntimeError):
    """A worker process exited while it ran a task."""


class _Worker:
    """One worker process and the thread that feeds it tasks from the pool's queue."""

    def __init__(self, pool: WorkerPool, core: int | None):
        self.pool, self.core, self.proc = pool, core, None
        self.thread = threading.Thread(target=self._serve, daemon=True, name="rattlejax-worker")
        self.thread.start()

    def _start(self):
        r_task, w_task = os.pipe()
        r_res, w_res = os.pipe()
        env = {**os.environ, **self.pool.env}
        if self.core is not None:
            env["RATTLEJAX_WORKER_CORE"] = str(self.core)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rattlejax._batch.worker", str(r_task), str(w_res)],
            env=env,
            pass_fds=(r_task, w_res),
            stdin=subprocess.DEVNULL,
        )
        os.close(r_task)
        os.close(w_res)
        self.to_worker, self.from_worker = w_task, r_res

    def _stop(self):
        """End the process (called by the serving thread only)."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        for fd in (self.to_worker, self.from_worker):
            try:
                os.close(fd)
            except OSError:
                pass
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def _serve(self):
        try:
            self._start()  # at once: the worker imports jax while the caller prepares
            while True:
                item = self.pool.tasks.get()
                if item is None:
                    break
                fut, fn, args = item
                if not fut.set_running_or_notify_cancel():
                    continue
                if self.proc is None or self.proc.poll() is not None:
                    self._stop()
                    self._start()
                try:
                    send(self.to_worker, (fn, args))
                    ok, value = recv(self.from_worker)
                except (EOFError, OSError):
                    proc = self.proc
                    code = proc.wait() if proc is not None else None
                    self._stop()
                    fut.set_exception(
                        WorkerDied(f"a rattlejax worker process exited (code {code}) while it ran a task")
                    )
                    continue
                except BaseException as e:  # noqa: BLE001 - e.g. a result that cannot be unpickled
                    fut.set_exception(e)
                    continue
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
        finally:
            self._stop()


class WorkerPool(Executor):
    """A `concurrent.futures.Executor` of `n` local worker processes (see the module)."""

    def __init__(self, n: int, env: dict):
        self.n, self.env = int(n), dict(env)
        self._max_workers = self.n  # as concurrent.futures' executors (read by provenance)
        self.tasks: queue.SimpleQueue = queue.SimpleQueue()
        cores = cpu_cores()
        pin = len(cores) >= self.n  # one core each, when there are enough
        self._workers = [_Worker(self, cores[i] if pin else None) for i in range(self.n)]
        self._shutdown = False

    def submit(self, fn, /, *args, **kwargs):
        if self._shutdown:
            raise RuntimeError("cannot submit to a rattlejax worker pool that was shut down")
        if kwargs:
            raise TypeError("WorkerPool.submit takes positional arguments only")
        fut: Future = Future()
        self.tasks.put((fut, fn, args))
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False):
        self._shutdown = True
        if cancel_futures:
            while True:
                try:
                    item = self.tasks.get_nowait()
                except queue.Empty:
                    break
                if item is not None:
                    item[0].cancel()
        for _ in self._workers:
            self.tasks.put(None)
        if wait:
            for w in self._workers:
                w.thread.join()

    def close(self, timeout: float = 10.0):
        """Stop at once: cancel what has not started, end the processes (a running task
        fails), and join the threads that fed them."""
        self.shutdown(wait=False, cancel_futures=True)
        for w in self._workers:
            proc = w.proc
            if proc is not None and proc.poll() is None:
                proc.terminate()
        for w in self._workers:
            w.thread.join(timeout)


def _worker_env() -> dict:
    """Environment of a worker: one JAX CPU device, no pool of its own, the caller's caches."""
    env = {"JAX_NUM_CPU_DEVICES": "1", "RATTLEJAX_CPU_DEVICES": "1", "RATTLEJAX_WORKERS": "1"}
    xla_flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" in xla_flags:
        env["XLA_FLAGS"] = " ".join(f for f in xla_flags.split() if "xla_force_host_platform_device_count" not in f)
    jax = sys.modules.get("jax")
    try:  # the caller's JAX persistent cache, also when set through jax.config
        d = jax.config.read("jax_compilation_cache_dir") if jax is not None else None
    except Exception:  # noqa: BLE001 - no cache then
        d = None
    d = d or os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if d:
        env["JAX_COMPILATION_CACHE_DIR"] = str(d)
        env.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
        env.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    from . import cache as program_cache

    where = program_cache.folder()
    env["RATTLEJAX_PROGRAM_CACHE"] = "off" if where is None else where
    return env


def worker_pool(n: int | None = None) -> WorkerPool:
    """The session's pool of `n` worker processes (default `default_workers()`), started on
    first use; different settings (count, caches, flags) replace it."""
    global _pool, _pool_key
    n = default_workers() if n is None else int(n)
    env = _worker_env()
    key = (n, tuple(sorted(env.items())))
    with _lock:
        if _pool is not None and _pool_key == key:
            return _pool
        if _pool is not None:
            _pool.close()
        _pool, _pool_key = WorkerPool(n, env), key
        return _pool


def running(n: int | None = None) -> bool:
    """Whether this session's pool (of `n` workers, default `default_workers()`) is up."""
    n = default_workers() if n is None else int(n)
    with _lock:
        return _pool is not None and _pool.n == n and not _pool._shutdown


def shutdown() -> None:
    """Stop the worker processes (done at exit; a later `worker_pool()` starts new ones)."""
    global _pool, _pool_key
    with _lock:
        if _pool is not None:
            _pool.close()
        _pool, _pool_key = None, None


atexit.register(shutdown)
