"""Execution backends of the search: in the calling process, a local process pool, or Ray actors.

Every backend holds `workers` WorkerCore instances (one world each, built once per root), sends each a
job, then hands out work units as workers become free and returns the results in task order, so the
answer never depends on arrival order. The local pool uses the "spawn" start method (PyBullet and fork do
not mix); a cancel request reaches running work units through a shared event checked between node
simulations (local pool, inline) or between work units (Ray)."""
from __future__ import annotations

import signal

import multiprocessing as mp
import os
import socket
import threading
import traceback
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Callable, Sequence

from snake_planner_node.core.search.settings import SearchError
from snake_planner_node.core.search.tree import (BranchTask, GotoTask, Job, NodeTask, RankTask, SubtreeTask,
                                                TaskResult, WorkerCore)

Task = SubtreeTask | RankTask | NodeTask | BranchTask | GotoTask
OnResult = Callable[[int, TaskResult], None]
More = Callable[[int, Task, TaskResult], Sequence[Task]]   # the tasks a result makes necessary (a beam tier's next level)


class _Schedule:
    """The tasks of one Backend.run: handed out in order, except that a worker takes first a task whose
    node state it keeps (a BranchTask below a first-level node it simulated), then a task that needs no
    state, and only then one that makes it replay a node (the node with the most tasks still waiting, so
    the replay serves several). `more` appends the tasks a result makes necessary. Results are kept in
    the order the tasks were made; which worker runs what changes no result (a replay is bit-identical)."""

    def __init__(self, tasks: Sequence[Task], more: More | None):
        self.tasks: list[Task] = list(tasks)
        self.results: list[TaskResult | None] = [None] * len(self.tasks)
        self.pending: list[int] = list(range(len(self.tasks)))
        self.more = more
        self._held: dict[int, set] = {}   # id(worker) -> the first-level nodes it simulated or replayed

    def take(self, worker: Any) -> int:
        """The index of the next task for `worker` (pending must not be empty), removed from pending."""
        held = self._held.setdefault(id(worker), set())
        needs = [getattr(self.tasks[i], "needs", None) for i in self.pending]
        pick = next((k for k, n in enumerate(needs) if n is not None and n in held), None)
        if pick is None:
            pick = next((k for k, n in enumerate(needs) if n is None), None)
        if pick is None:
            waiting = {n: needs.count(n) for n in needs}
            pick = max(range(len(needs)), key=lambda k: (waiting[needs[k]], -k))
        i = self.pending.pop(pick)
        task = self.tasks[i]
        key = getattr(task, "provides", None) or getattr(task, "needs", None)
        if key is not None:
            held.add(key)
        return i

    def done(self, i: int, result: TaskResult) -> None:
        """Record task i's result and append the tasks it makes necessary."""
        self.results[i] = result
        if self.more is not None:
            for task in self.more(i, self.tasks[i], result):
                self.tasks.append(task)
                self.results.append(None)
                self.pending.append(len(self.tasks) - 1)


class Cancelled(Exception):
    """The search was cancelled between work units."""


class Backend:
    """Runs work units on its workers; reusable across searches; `close()` stops every worker."""

    name = "backend"
    workers = 1

    def setup(self, job: Job) -> None:
        """Send every worker the job (root, ranker, settings) of the coming tasks."""
        raise NotImplementedError

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Run the tasks; results in task order, `on_result(i, result)` as each arrives; Cancelled on `cancel`.
        `more(i, task, result)`, if given, returns tasks to run too (appended: results in the order made)."""
        raise NotImplementedError

    def close(self) -> None:
        """Stop the workers (a no-op where there are none)."""
        pass

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InlineBackend(Backend):
    """One worker in the calling process (library use without processes; the fake worlds of the tests)."""

    name = "inline"

    def __init__(self) -> None:
        self._cancel = threading.Event()
        self.core = WorkerCore(self._cancel)

    def setup(self, job: Job) -> None:
        """Backend.setup, in this process."""
        self.core.setup(job)

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Backend.run: the tasks one after the other in this process."""
        schedule = _Schedule(tasks, more)
        while schedule.pending:
            if cancel is not None and cancel.is_set():
                raise Cancelled()
            i = schedule.take(0)
            # The caller's event is the one checked between node simulations.
            self.core.cancel_flag = cancel
            result = self.core.run(schedule.tasks[i])
            if result.cancelled:
                raise Cancelled()
            schedule.done(i, result)
            if on_result:
                on_result(i, result)
        return schedule.results  # type: ignore[return-value]

    def close(self) -> None:
        """Close the in-process worker's world."""
        self.core.close()


# --- local process pool --------------------------------------------------------------------------------

def _worker_main(conn: Any, cancel_flag: Any) -> None:
    """A pool process: answer ("setup", job), ("task", i, task) and ("stop",) on its pipe."""
    # A terminal's Ctrl-C reaches the whole foreground process group: the pool's owner stops its workers
    # itself (a "stop" message, then terminate), so a worker ignores SIGINT rather than print a traceback.
    # It was started with SIGINT blocked (LocalPool._spawn): one that came while the interpreter was still
    # importing is pending, and is discarded here, once ignored.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    core = WorkerCore(cancel_flag)
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            if message[0] == "stop":
                break
            try:
                if message[0] == "setup":
                    core.setup(message[1])
                    conn.send(("ok", None, None))
                else:
                    conn.send(("ok", message[1], core.run(message[2])))
            except (BrokenPipeError, ConnectionResetError):
                break          # the owner is gone (killed, or stopped the pool): nobody to answer, exit quietly
            except Exception as exc:   # reported to the coordinator as one line, with the traceback kept
                try:
                    conn.send(("error", message[1] if len(message) > 2 else None,
                               f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
                except (BrokenPipeError, ConnectionResetError):
                    break
    finally:
        core.close()
        conn.close()


class LocalPool(Backend):
    """One process per worker (spawn), each with its own world; tasks go to whichever worker is free."""

    name = "local"

    def __init__(self, workers: int, start_timeout: float = 60.0):
        self.workers = int(workers)
        self._ctx = mp.get_context("spawn")
        self._cancel = self._ctx.Event()
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        self._timeout = start_timeout
        self._broken: set[Any] = set()   # pipes of workers found dead (EOF / broken pipe)
        for _ in range(self.workers):
            self._procs.append(None)
            self._conns.append(None)
            self._spawn(len(self._procs) - 1)

    def _spawn(self, i: int) -> None:
        """Start (or replace) worker i."""
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(child, self._cancel), daemon=True,
                                 name="snake-search-worker")
        # The child inherits this thread's signal mask: with SIGINT blocked from its first instruction, a
        # Ctrl-C that reaches the process group while the new interpreter imports numpy and PyBullet cannot
        # raise KeyboardInterrupt there (a traceback on the terminal); _worker_main then ignores it.
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        child.close()
        if self._conns[i] is not None:
            self._conns[i].close()
        self._procs[i], self._conns[i] = proc, parent

    def _send(self, conn: Any, message: tuple) -> None:
        try:
            conn.send(message)
        except (OSError, BrokenPipeError):
            self._broken.add(conn)
            raise SearchError("a search worker process died") from None

    def _recv(self, conn: Any) -> tuple:
        try:
            status, index, payload = conn.recv()
        except (EOFError, OSError):
            self._broken.add(conn)
            raise SearchError("a search worker process died") from None
        if status == "error":
            raise SearchError(f"a search worker failed: {payload.splitlines()[0]}")
        return index, payload

    def setup(self, job: Job) -> None:
        """Backend.setup on every worker process (a dead worker is replaced first)."""
        if not self._procs:
            raise SearchError("the local pool is closed")
        for i, proc in enumerate(self._procs):
            # A worker that died in an earlier search is replaced. Its pipe can report the death before the
            # kernel lets waitpid see it (is_alive() still True for a moment on a loaded machine), so a
            # broken pipe counts as dead too: the process is reaped (killed if it somehow lives) and replaced.
            if not proc.is_alive() or self._conns[i] in self._broken:
                proc.join(timeout=5)
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)
                self._broken.discard(self._conns[i])
                self._spawn(i)
        for conn in self._conns:
            self._send(conn, ("setup", job))
        for conn in self._conns:
            if not conn.poll(self._timeout):
                raise SearchError(f"a search worker did not start within {self._timeout:.0f} s")
            self._recv(conn)

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Backend.run: tasks handed to idle worker processes as they free up."""
        schedule = _Schedule(tasks, more)
        idle = list(self._conns)
        busy: dict[Any, int] = {}
        cancelled = False
        try:
            while schedule.pending or busy:
                while idle and schedule.pending and not cancelled:
                    conn = idle.pop(0)
                    i = schedule.take(conn)
                    self._send(conn, ("task", i, schedule.tasks[i]))
                    busy[conn] = i
                if not busy:
                    break
                for conn in wait(list(busy), timeout=0.1):
                    del busy[conn]
                    idle.append(conn)
                    index, result = self._recv(conn)
                    if result.cancelled:
                        cancelled = True
                        continue
                    if not cancelled:
                        schedule.done(index, result)
                    if on_result and not cancelled:
                        on_result(index, result)
                if cancel is not None and cancel.is_set() and not cancelled:
                    cancelled = True
                    self._cancel.set()      # running work units stop at their next node
        except BaseException:
            # Collect what the other workers are still computing, so no stale answer reaches the next search.
            self._cancel.set()
            for conn in busy:
                try:
                    if conn.poll(30):
                        conn.recv()
                except (EOFError, OSError):
                    pass
            raise
        finally:
            self._cancel.clear()
        if cancelled:
            raise Cancelled()
        return schedule.results  # type: ignore[return-value]

    def close(self) -> None:
        """Stop every worker: a stop message, then terminate by process object if it does not exit."""
        for conn in self._conns:
            try:
                conn.send(("stop",))
            except (OSError, BrokenPipeError):
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5)
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []


# --- Ray ------------------------------------------------------------------------------------------------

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

    def setup(self, job: Job) -> None:
        """Backend.setup on every Ray actor (the job put in the object store once)."""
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


def make_backend(name: str, workers: int, ray_address: str | None = None,
                 ray_options: dict[str, Any] | None = None) -> Backend:
    """A backend by name: inline, local (process pool) or ray."""
    if name == "inline":
        return InlineBackend()
    if name == "local":
        return LocalPool(workers)
    if name == "ray":
        opts = ray_options or {}
        return RayPool(workers, ray_address, object_store_memory=opts.get("object_store_memory"),
                       start_timeout=float(opts.get("start_timeout_s", 60.0)),
                       probe_timeout=float(opts.get("connect_probe_timeout_s", 3.0)))
    raise SearchError(f"unknown backend {name!r}: choose one of local, ray")
