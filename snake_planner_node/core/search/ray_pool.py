"""The Ray backend: Ray actors each holding a search worker's world, on a local or remote Ray instance."""
from __future__ import annotations

import os
import socket
import threading
from pathlib import Path
from typing import Any, Sequence

from snake_planner_node.core.search.settings import SearchError
from snake_planner_node.core.search.tasks import Job, TaskResult
from snake_planner_node.core.search.tree import WorkerCore
from snake_planner_node.core.search.backend import Backend, Cancelled, More, OnResult, Task, _Schedule


def _probe(address: str, timeout: float) -> None:
    """Fail fast on an unreachable HOST:PORT (Ray itself retries for a long time)."""
    text = address.removeprefix("ray://")
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise SearchError(f"Ray address {address!r} is not HOST:PORT")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise SearchError(f"cannot reach Ray at {address}: {exc.strerror or exc}") from None


class RayWorker(WorkerCore):
    """A Ray actor's state: the same worker as a pool process."""

    def ping(self) -> bool:
        """Answer once the actor is up (a liveness check)."""
        return True


class RayPool(Backend):
    """Ray actors each holding a world. Without an address a local Ray instance is started in-process."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None, object_store_memory: int | None = None,
                 start_timeout: float = 60.0, probe_timeout: float = 3.0):
        try:
            import ray
        except ModuleNotFoundError:
            raise SearchError("the ray backend needs Ray: pip install 'snake_atomic[ray]'") from None
        self._ray = ray
        self.workers = int(workers)
        self._started_ray = False
        if address not in (None, "", "auto") and not str(address).startswith("ray://"):
            _probe(str(address), probe_timeout)
        if not ray.is_initialized():
            kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
            if address:
                kwargs["address"] = address
            else:
                # A local instance runs the code this process runs (the source tree in tests, too).
                source = str(Path(__file__).resolve().parents[3])
                kwargs.update(num_cpus=max(self.workers, os.cpu_count() or 1), object_store_memory=object_store_memory,
                              runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(
                                  p for p in (source, os.environ.get("PYTHONPATH", "")) if p)}})
            try:
                ray.init(**kwargs)
            except Exception as exc:   # Ray raises ConnectionError, RuntimeError, ValueError...
                raise SearchError(f"cannot start or connect to Ray{' at ' + address if address else ''}: "
                                  f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
            self._started_ray = True
        actor = ray.remote(num_cpus=1)(RayWorker)
        self._actors = [actor.remote() for _ in range(self.workers)]
        try:
            ray.get([a.ping.remote() for a in self._actors], timeout=start_timeout)
        except Exception as exc:
            self.close()
            raise SearchError(f"Ray actors did not start within {start_timeout:.0f} s: {type(exc).__name__}") from None

    def setup(self, job: Job, cancel: threading.Event | None = None) -> None:
        """Backend.setup on every Ray actor (the job put in the object store once)."""
        if cancel is not None and cancel.is_set():
            raise Cancelled()
        ray = self._ray
        ref = ray.put(job)
        try:
            ray.get([a.setup.remote(ref) for a in self._actors])
        except ray.exceptions.RayError as exc:
            raise SearchError(f"a Ray worker failed to set up: {str(exc).splitlines()[0]}") from None

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Backend.run: tasks handed to idle Ray actors as they free up."""
        ray = self._ray
        schedule = _Schedule(tasks, more)
        idle = list(self._actors)
        busy: dict[Any, tuple[Any, int]] = {}
        while schedule.pending or busy:
            if cancel is not None and cancel.is_set():
                # Running units finish on their actors; their results are dropped.
                raise Cancelled()
            while idle and schedule.pending:
                actor = idle.pop(0)
                i = schedule.take(actor)
                busy[actor.run.remote(schedule.tasks[i])] = (actor, i)
            done, _ = ray.wait(list(busy), num_returns=1, timeout=0.1)
            for ref in done:
                actor, i = busy.pop(ref)
                idle.append(actor)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    raise SearchError(f"a Ray worker failed: {str(exc).splitlines()[0]}") from None
                schedule.done(i, result)
                if on_result:
                    on_result(i, result)
        return schedule.results  # type: ignore[return-value]

    def close(self) -> None:
        """Kill the Ray actors, and shut down the local Ray instance if this pool started it."""
        ray = self._ray
        for actor in getattr(self, "_actors", []):
            try:
                ray.kill(actor)
            except Exception:
                pass
        self._actors = []
        if self._started_ray and ray.is_initialized():
            ray.shutdown()
        self._started_ray = False
