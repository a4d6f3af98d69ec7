"""The lane runner on Dask distributed: equality with a local run, a killed worker, resume."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import rattlejax as rj

distributed = pytest.importorskip("distributed")

FREQS = np.linspace(6.0, 30.0, 8)
KW = dict(t1=0.3, method="tsit5", chunk_size=2, progress=False)


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def local(paper1):
    return rj.sweep(paper1, FREQS, **KW)


def _same(a, b):
    a, b = a.copy(), b.copy()
    for ds in (a, b):  # provenance: where and when it ran
        ds.attrs.pop("computed_with")
        ds.attrs.pop("history")
    diff = [(k, float(abs(a[k] - b[k]).max())) for k in a.data_vars if not a[k].identical(b[k])]
    diff += [k for k in set(a.attrs) | set(b.attrs) if str(a.attrs.get(k)) != str(b.attrs.get(k))]
    assert a.identical(b), diff  # every variable, coordinate and attribute, bit for bit


def test_cluster_equals_local(paper1, client, local):
    ds = rj.sweep(paper1, FREQS, executor=client, **KW)
    _same(ds, local)
    prov = ds.attrs["computed_with"]
    assert "distributed" in prov and '"workers": 2' in prov
    assert '"executor": "local"' in local.attrs["computed_with"]


def test_thread_pool_executor_equals_local(paper1, local):
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:
        _same(rj.sweep(paper1, FREQS, executor=ex, **KW), local)


def test_killed_worker_loses_nothing(paper1, client, local, tmp_path, monkeypatch):
    """SIGKILL one worker process once the first chunk is stored: its chunk is recomputed."""
    from rattlejax._batch import store as _io

    monkeypatch.setattr(_io.ChunkStore, "checkpoint_s", 0.0)  # each chunk on disk as it finishes
    out = tmp_path / "k.nc"
    parts = str(out) + ".parts"
    pids = list(client.run(os.getpid).values())
    killed = []

    def killer():
        t0 = time.time()
        while time.time() - t0 < 120:
            if os.path.isdir(parts) and any(f.startswith("chunk_") for f in os.listdir(parts)):
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            time.sleep(0.01)

    th = threading.Thread(target=killer)
    th.start()
    ds = rj.sweep(paper1, FREQS, executor=client, output=out, **KW)
    th.join()
    assert killed, "no worker was killed"
    _same(ds, local)
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it


def test_cluster_chunks_resumed_locally(paper1, client, local, tmp_path, monkeypatch):
    """Interrupt a cluster sweep after two stored chunks; the rerun here computes the rest."""
    from rattlejax._batch import runner as _runner
    from rattlejax._batch import store as _io

    out = tmp_path / "r.nc"
    real = _io.ChunkStore.write
    writes = []

    def interrupting(self, c, res):
        if len(writes) == 2:
            raise KeyboardInterrupt
        writes.append(c)
        real(self, c, res)

    monkeypatch.setattr(_io.ChunkStore, "write", interrupting)
    with pytest.raises(KeyboardInterrupt):
        rj.sweep(paper1, FREQS, executor=client, output=out, **KW)
    monkeypatch.setattr(_io.ChunkStore, "write", real)
    assert not out.exists() and len([f for f in os.listdir(str(out) + ".parts") if f.startswith("chunk_")]) == 2
    computed = []
    orig = _runner.compute_chunk
    monkeypatch.setattr(_runner, "compute_chunk", lambda *a: (computed.append(1), orig(*a))[1])
    ds = rj.sweep(paper1, FREQS, output=out, **KW)
    assert len(computed) == 2  # 4 chunks, 2 came from the cluster's store
    _same(ds, local)


def test_failing_chunk_is_reported_with_its_lanes(paper1, client):
    """A chunk that raises on a worker (deterministically) is reported, not retried forever."""
    from rattlejax import _sweep

    lanes = dict(bad=np.zeros((4, 5)))  # not the sweep's lane structure: raises on the worker
    with pytest.raises(rj.LaneFailure) as info:
        rj.run_lanes(_sweep._lane, None, lanes, None, n_lanes=4, chunk_size=2, executor=client, progress=False)
    assert set(info.value.lanes.tolist()) <= {0, 1, 2, 3} and info.value.lanes.size == 2
