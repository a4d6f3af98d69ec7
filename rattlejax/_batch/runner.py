r"""The one lane runner: every batched feature hands it a per-lane function and its lanes.

A *lane* is one independent integration (one body at one base frequency, one load, ...).
`run_lanes` sorts the lanes by their expected cost, cuts them into fixed-size chunks (the
last one padded by repeating its last lane, the padding discarded; a batch smaller than
the chunk size is one chunk of its own size), runs each chunk as one `vmap`ped, jitted
program compiled once per static configuration (split over a one-axis device mesh with
`jax.shard_map` when there are several devices, so each device runs its own adaptive
loop), keeps finished chunks in an optional resumable `ChunkStore`, drives a tqdm
progress bar counting finished lanes, and can hand chunks to any
`concurrent.futures.Executor` (a `dask.distributed.Client` included).

A per-lane function has the signature `lane_fn(cfg, lane, shared, per_chunk) -> dict` of
scalars, where `cfg` is a hashable static configuration, `lane` one lane's inputs (a
pytree), `shared` what all lanes share (a pytree of arrays), and `per_chunk` a small
unbatched pytree computed on the host for each chunk (e.g. a loop length). It must be a
module-level function (so that executors can send it by reference).

A lane function with the attribute `sequential = True` runs its chunk's lanes one after
the other (`lax.map`) instead of as one `vmap`: for lanes whose loops diverge and branch a
lot (the event-driven contact lanes), a `vmap` steps every lane until the slowest ends and
turns each `lax.cond` into a select that computes both branches, which cost more than the
vectorisation saves (measured in docs/sweeps.md, "Sweeps past g").
"""

from __future__ import annotations

import functools
import sys
import time
import typing
from collections.abc import Callable

import equinox as eqx
import jax
import numpy as np

from .._integrate import NOT_COMPUTED
from . import cache


class LaneFailure(RuntimeError):
    """A chunk of lanes raised (not a solver failure, which is a lane status): names its lanes."""

    def __init__(self, lanes, cause):
        self.lanes = np.asarray(lanes)
        super().__init__(f"lanes {self.lanes.tolist()} raised {type(cause).__name__}: {cause}")


@functools.lru_cache(maxsize=64)
def _jit_chunk(lane_fn: Callable, cfg: typing.Hashable, ndev: int):
    """The jitted program of one chunk for a static configuration (cached per process)."""

    def chunk(lanes, shared, per_chunk):
        if getattr(lane_fn, "sequential", False):  # one lane after the other (see the module docstring)
            return jax.lax.map(lambda ln: lane_fn(cfg, ln, shared, per_chunk), lanes)
        return jax.vmap(lambda ln: lane_fn(cfg, ln, shared, per_chunk))(lanes)

    if ndev > 1:
        from jax.sharding import PartitionSpec as P

        mesh = jax.make_mesh((ndev,), ("lanes",), axis_types=(jax.sharding.AxisType.Auto,))
        chunk = jax.shard_map(chunk, mesh=mesh, in_specs=(P("lanes"), P(), P()), out_specs=P("lanes"), check_vma=False)
    return eqx.filter_jit(chunk)


def chunk_program(lane_fn: Callable, cfg: typing.Hashable, ndev: int):
    """The program of one chunk: jitted once per process, and kept on disk between processes
    while the program cache is on (`rattlejax._batch.cache`)."""
    return cache.chunk_program(_jit_chunk, lane_fn, cfg, ndev)


def compute_chunk(lane_fn, cfg, ndev, lanes, shared, per_chunk) -> dict:
    """Run one chunk and bring its results to the host (also the task an executor runs)."""
    if ndev is None:  # on an executor's worker: its own devices
        ndev = _fit_devices(len(jax.local_devices()), jax.tree_util.tree_leaves(lanes)[0].shape[0])
    out = chunk_program(lane_fn, cfg, ndev)(lanes, shared, per_chunk)
    return {k: np.asarray(v) for k, v in out.items()}


def choose_executor(executor, n_lanes: int, chunk_size: int, devices: int | None = None, work: float | None = None):
    """What `executor="auto"` means for a batch: the local worker pool (`rattlejax._batch.pool`,
    one single-threaded process per core) when JAX runs on a multi-core CPU in one process,
    the batch has two or more chunks and `devices` is not given; else `None` (this process,
    on its local devices). A pool that is not running yet is started only if the batch's
    expected `work` (lane-steps; None: unknown) reaches `pool.start_work` (0 in the
    library; the command line raises it, see `rattlejax._batch.pool`). Any other value is
    returned as it is."""
    if not (isinstance(executor, str) and executor == "auto"):
        if isinstance(executor, str):
            raise ValueError(f"executor must be 'auto', None or a concurrent.futures.Executor, got {executor!r}")
        return executor
    if devices is not None or n_lanes <= max(int(chunk_size), 2):
        return None
    if jax.default_backend() != "cpu" or jax.process_count() > 1:
        return None
    from . import pool

    n = pool.default_workers()
    if n <= 1:
        return None
    if work is not None and work < pool.start_work and not pool.running(n):
        return None  # starting the workers would cost more than they save
    return pool.worker_pool(n)


def _fit_devices(ndev: int, size: int) -> int:
    """Most devices (<= `ndev`) that split a chunk of `size` lanes evenly, two or more lanes
    each: a vmap of one lane compiles to scalar code whose last bits can differ from the
    vectorised code of wider chunks, and a lane's result must not depend on its chunk."""
    while ndev > 1 and (size % ndev or size // ndev < 2):
        ndev -= 1
    return max(ndev, 1)


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[idx], tree)


def chunk_layout(cost, n_lanes: int, chunk_size: int, ndev: int, sort_lanes: bool = True):
    """Lane order, chunk size, chunk count and devices: lanes sorted by `cost`, chunks of `C`
    lanes (a multiple of the devices used, at most `chunk_size` unless that is 1, and no
    larger than the batch needs), two or more lanes per device."""
    order = np.argsort(np.asarray(cost), kind="stable") if sort_lanes else np.arange(n_lanes)
    C = max(min(int(chunk_size), n_lanes), 2)  # at least two lanes a chunk (see `_fit_devices`)
    ndev = _fit_devices(ndev, int(-(-C // ndev) * ndev))
    C = int(-(-C // ndev) * ndev)
    return order, C, -(-n_lanes // C), ndev


def run_lanes(
    lane_fn: Callable,
    cfg: typing.Hashable,
    lanes,
    shared,
    *,
    n_lanes: int,
    cost=None,
    per_chunk: Callable[[np.ndarray], typing.Any] | None = None,
    chunk_size: int = 256,
    sort_lanes: bool = True,
    devices: int | None = None,
    store=None,
    progress: bool = True,
    desc: str = "lanes",
    executor=None,
) -> tuple[dict, np.ndarray]:
    """Run `lane_fn` over every lane; return `(results, computed)`.

    **Arguments:**

    - `lane_fn`, `cfg`: the per-lane function and its static configuration (see the
        module docstring).
    - `lanes`: pytree of numpy arrays with a leading lane axis of length `n_lanes`.
    - `shared`: pytree shared by all lanes (arrays: new values never recompile).
    - `cost`: expected cost per lane (sorting key), default all equal.
    - `per_chunk`: `per_chunk(idx)` -> unbatched pytree for the chunk of lane indices `idx`.
    - `chunk_size`, `sort_lanes`, `devices`: chunking and sharding (`devices` default all).
    - `store`: a `ChunkStore` (finished chunks are kept, written to disk at its
        `checkpoint_s` and whenever the run stops early, and reused on a rerun), or `None`.
    - `progress`, `desc`: tqdm bar counting finished lanes.
    - `executor`: a `concurrent.futures.Executor` (or `dask.distributed.Client`) that
        runs the chunks; `None` runs them here; `"auto"`: `choose_executor` (worker
        processes on a multi-core CPU for two or more chunks).

    **Returns:**

    `results`: dict of arrays of length `n_lanes` (lane order as given); lanes not
    computed hold NaN (integers: -1) and a `status` of `not_computed`. `computed`: mask.

    **Raises:**

    `LaneFailure` naming the lanes of a chunk whose program raised (bad input that the
    validation did not catch); `KeyboardInterrupt` passes through after the finished
    chunks are stored.
    """
    executor = choose_executor(executor, n_lanes, chunk_size, devices)
    nd_avail = len(jax.local_devices())
    ndev = nd_avail if devices is None else int(devices)
    if not 1 <= ndev <= nd_avail:
        raise ValueError(f"devices must be between 1 and {nd_avail} (local devices), got {devices!r}")
    cost = np.zeros(n_lanes) if cost is None else cost
    order, C, n_chunks, ndev = chunk_layout(cost, n_lanes, chunk_size, ndev, sort_lanes)
    if store is not None:
        store.open(n_chunks, C)
    results = dict(store.load_done()) if store is not None else {}
    todo = [c for c in range(n_chunks) if c not in results]
    pidx, pcount = jax.process_index(), jax.process_count()
    todo = [c for c in todo if c % pcount == pidx]

    def chunk_inputs(c):
        idx = order[c * C : (c + 1) * C]
        pad = np.concatenate([idx, np.full(C - idx.size, idx[-1])])
        return idx, _take(lanes, pad), (per_chunk(pad) if per_chunk is not None else None)

    bar = None
    prior = n_lanes - sum(min(C, n_lanes - c * C) for c in todo)  # finished before this call (a resumed run)
    if progress and todo:
        # until the first chunk is back the time goes into compiling (or loading) the program:
        # say so, and start the bar after it, so that its rate and ETA are the lanes' own
        print(
            f"{desc}: {n_lanes - prior} lanes in {len(todo)} chunk(s); compiling or loading the program "
            "(cached for later runs) ...",
            file=sys.stderr,
            flush=True,
        )
    done_now = 0

    def finish(c, idx, out):
        nonlocal done_now, bar
        out = {k: v[: idx.size] for k, v in out.items()}
        out["lane"] = idx
        results[c] = out
        if store is not None:
            store.write(c, out)
            if pcount > 1:
                store.flush()  # the other processes merge it at their end
        done_now += idx.size
        if progress:
            if bar is None:
                from tqdm.auto import tqdm

                bar = tqdm(total=n_lanes, initial=prior + done_now, unit="lane", desc=desc)
            else:
                bar.update(idx.size)

    try:
        if executor is None:
            for c in todo:
                idx, ln, pc = chunk_inputs(c)
                try:
                    out = compute_chunk(lane_fn, cfg, ndev, ln, shared, pc)
                except Exception as e:  # noqa: BLE001 - reported with the chunk's lanes
                    raise LaneFailure(idx, e) from e
                finish(c, idx, out)
        else:
            # the costliest chunks first, so that the last ones to finish are short (the
            # lanes are sorted by cost: chunk c's last lane bounds its loop)
            chunk_cost = {c: float(np.max(cost[order[c * C : (c + 1) * C]])) for c in todo}
            todo = sorted(todo, key=lambda c: -chunk_cost[c])
            _run_on_executor(executor, todo, chunk_inputs, lane_fn, cfg, shared, finish)
    except BaseException:
        if store is not None:
            store.flush()  # an interrupted or failed run keeps what it finished
        raise
    finally:
        if bar is not None:
            bar.close()
    if store is not None and any(c not in results for c in range(n_chunks)):
        store.flush()  # multi-process: the others read this process's chunks
        results.update(store.load_done())  # and this one theirs

    names = [k for k in (next(iter(results.values())) if results else {}) if k != "lane"]
    flat, computed = {}, np.zeros(n_lanes, bool)
    for out in results.values():
        computed[out["lane"]] = True
    for k in names:
        first = next(iter(results.values()))[k]
        arr = np.full((n_lanes,) + first.shape[1:], np.nan if first.dtype.kind == "f" else -1, dtype=first.dtype)
        for out in results.values():
            arr[out["lane"]] = out[k]
        flat[k] = arr
    if "status" in flat:
        flat["status"] = np.where(computed, flat["status"], NOT_COMPUTED).astype(np.int32)
    return flat, computed


def _run_on_executor(executor, todo, chunk_inputs, lane_fn, cfg, shared, finish):
    """Submit every chunk, store them as they complete (any order)."""
    is_dask = type(executor).__module__.startswith("distributed")
    futures = {}
    for c in todo:
        idx, ln, pc = chunk_inputs(c)
        kw = {"pure": False, "key": f"rattlejax-chunk-{c}-{time.time_ns()}"} if is_dask else {}
        fut = executor.submit(compute_chunk, lane_fn, cfg, None, ln, shared, pc, **kw)
        futures[fut] = (c, idx)
    if is_dask:
        from distributed import as_completed
    else:
        from concurrent.futures import as_completed
    try:
        for fut in as_completed(list(futures)):
            c, idx = futures[fut]
            try:
                out = fut.result()
            except Exception as e:  # noqa: BLE001 - a deterministic failure, or a worker lost too often
                raise LaneFailure(idx, e) from e
            finish(c, idx, out)
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
