"""The Ray executor on a real two-node cluster on this machine (``ray.cluster_utils.Cluster``,
one CPU a node): a worker node removed mid-sweep, its job is retried on the head node from its
checkpoint, and the sweep ends with the files of an in-process sweep."""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import ray
from processes import alive
from ray.cluster_utils import Cluster
from test_executors import (
    LONG,
    _lock_holder,
    _run_in_thread,
    _wait_for,
    assert_every_iteration_once,
    folder_contents,
)

from htspg.engine.executors import InProcessExecutor, RayExecutor
from htspg.engine.grid import Grid

#: the smallest object store Ray accepts: the jobs pass only small dicts
OBJECT_STORE_BYTES = 80 * 2**20


def _node_args() -> dict[str, Any]:
    """One CPU, a small object store, and the node's agent ports chosen here: with port 0 the
    raylet waits a fixed time for each agent to write the port it took, which a loaded
    machine overruns (the node then fails to start)."""
    sockets = [socket.socket() for _ in range(4)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    names = ("metrics_agent_port", "metrics_export_port", "dashboard_agent_listen_port")
    return {
        "num_cpus": 1,
        "object_store_memory": OBJECT_STORE_BYTES,
        **dict(zip((*names, "runtime_env_agent_port"), ports, strict=True)),
    }


#: how long a node may take to register with the GCS, and its workers with the node: Ray
#: allows 30 and 60 s, which a machine shared by many processes can overrun
NODE_REGISTER_S, WORKER_REGISTER_S = 120, 300
#: attempts at starting a node: its raylet gives the dashboard agent a fixed 15 s to write
#: the port it listens on, and ends when the agent is slower
NODE_ATTEMPTS = 6


@pytest.fixture
def patient_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ray's startup waits stretched: the node's registration is polled for
    :data:`NODE_REGISTER_S` (``ray._private.node.Node`` gives up after a fixed 30 s of polls,
    but not while one poll is still waiting), and the raylets wait
    :data:`WORKER_REGISTER_S` for their workers."""
    from ray._private import services

    real_get_node = services.get_node

    def get_node(*args: Any, **kwargs: Any) -> Any:
        deadline = time.monotonic() + NODE_REGISTER_S
        while True:
            try:
                return real_get_node(*args, **kwargs)
            except RuntimeError:
                if time.monotonic() > deadline or _raylet_ended():
                    raise
                time.sleep(0.5)

    monkeypatch.setattr(services, "get_node", get_node)
    monkeypatch.setenv("RAY_worker_register_timeout_seconds", str(WORKER_REGISTER_S))


def _raylet_ended() -> bool:
    """Whether the raylet this process started last has ended (its node will not come up)."""
    import psutil

    raylets = [p for p in psutil.Process().children() if p.name() == "raylet"]
    if not raylets:
        return False
    newest = max(raylets, key=lambda p: p.create_time())
    return newest.status() == psutil.STATUS_ZOMBIE


def _started(start: Any) -> Any:
    """``start()`` (a node), tried again when the node did not come up; the processes of an
    attempt that failed are ended first."""
    import psutil

    for attempt in range(NODE_ATTEMPTS):
        before = {child.pid for child in psutil.Process().children(recursive=True)}
        try:
            return start()
        except Exception as exc:
            if "timed out during startup" not in str(exc) or attempt == NODE_ATTEMPTS - 1:
                raise
        for child in psutil.Process().children(recursive=True):
            if child.pid not in before:
                with contextlib.suppress(psutil.Error):
                    child.kill()
    raise AssertionError("unreachable")


@pytest.fixture
def two_nodes(patient_ray: None) -> Iterator[tuple[Cluster, Any]]:
    """A head node and a worker node of one CPU each, this process connected as the driver."""
    cluster = _started(
        lambda: Cluster(
            initialize_head=True, head_node_args={**_node_args(), "include_dashboard": False}
        )
    )
    try:
        worker = _started(lambda: cluster.add_node(**_node_args()))
        ray.init(address=cluster.address, log_to_driver=False)
        yield cluster, worker
    finally:
        ray.shutdown()
        cluster.shutdown()


def _raylet_child(holder: list[int], raylet: int) -> list[int]:
    """``holder`` (a run folder's lock holder) when the raylet ``raylet`` started it."""
    if not holder:
        return []
    try:
        stat = Path(f"/proc/{holder[0]}/stat").read_text()
    except OSError:
        return []
    return holder if int(stat.rsplit(")", 1)[1].split()[1]) == raylet else []


@pytest.mark.slow
def test_a_sweep_that_loses_a_worker_node_finishes_with_the_in_process_numbers(
    two_nodes: tuple[Cluster, Any], tmp_path: Path
) -> None:
    cluster, worker = two_nodes
    grid = Grid.from_dict(LONG)  # two jobs of one seed: one a node
    reference = InProcessExecutor().run(grid.expand(tmp_path / "inprocess"), progress=False)
    assert [r.status for r in reference] == ["done", "done"]
    jobs = grid.expand(tmp_path / "ray")
    thread, box = _run_in_thread(lambda: RayExecutor().run(jobs, progress=False))
    raylet = worker.all_processes["raylet"][0].process.pid
    folders = [job.seed_dirs()[0] for job in jobs]

    def on_the_worker_node() -> list[tuple[Path, int]]:
        found = [(f, _raylet_child(_lock_holder(f), raylet)) for f in folders]
        return [(f, pids[0]) for f, pids in found if pids]

    [(victim, pid)] = _wait_for(on_the_worker_node, 300, "a job on the worker node")
    _wait_for(lambda: (victim / "checkpoint.npz").exists(), 300, f"a checkpoint in {victim}")
    cluster.remove_node(worker)
    assert not (victim / "summary.json").exists(), "the job finished before its node was removed"
    _wait_for(lambda: not alive(pid), 60, "the removed node's worker to end")
    thread.join(timeout=600)
    assert not thread.is_alive() and "error" not in box, box.get("error")
    results = box["results"]
    assert [r.status for r in results] == ["done", "done"], [r.error for r in results]
    assert_every_iteration_once(tmp_path / "ray", grid)
    assert folder_contents(tmp_path / "ray") == folder_contents(tmp_path / "inprocess")
