"""The local process-pool backend: one spawned process per search worker, each with its own world.

The pool uses the "spawn" start method (PyBullet and fork do not mix); a cancel request reaches running
work units through a shared event checked between node simulations, and a worker that does not see it
within a grace period is killed and replaced at the next setup."""
from __future__ import annotations

import signal

import multiprocessing as mp
import os
import threading
import time
import traceback
from multiprocessing import resource_tracker
from multiprocessing.connection import wait
from typing import Any, Sequence

from snake_planner_node.core.search.settings import SearchError
from snake_planner_node.core.search.tasks import Job, TaskResult
from snake_planner_node.core.search.tree import WorkerCore
from snake_planner_node.core.search.backend import Backend, Cancelled, More, OnResult, Task, _Schedule


ORPHAN_CHECK_S = 0.5    # how often a worker looks whether its owner is still its parent
CANCEL_GRACE_S = 2.0    # a worker that has not seen a cancel after this long is killed (stuck in a long call)


def _exit_when_orphaned(owner: int) -> None:
    """A daemon thread that ends this worker the moment its owner is no longer its parent (the owner was
    killed or died: a worker left behind would burn a core under PID 1 for as long as its search lasts)."""
    def watch() -> None:
        while os.getppid() == owner:
            time.sleep(ORPHAN_CHECK_S)
        os._exit(0)
    threading.Thread(target=watch, name="orphan-watch", daemon=True).start()


def _worker_main(conn: Any, cancel_flag: Any) -> None:
    """A pool process: answer ("setup", job), ("task", i, task) and ("stop",) on its pipe."""
    # A terminal's Ctrl-C reaches the whole foreground process group: the pool's owner stops its workers
    # itself (a "stop" message, then terminate), so a worker ignores SIGINT rather than print a traceback.
    # It was started with SIGINT blocked (LocalPool._spawn): one that came while the interpreter was still
    # importing is pending, and is discarded here, once ignored.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)   # a closed terminal: the owner stops its workers as on Ctrl-C
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGHUP})
    _exit_when_orphaned(os.getppid())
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
        # multiprocessing's resource tracker (a helper process in our process group) ignores SIGINT and SIGTERM
        # but dies of a SIGHUP to the group (a closed terminal), and its replacement prints KeyError tracebacks
        # at exit: started with SIGHUP blocked, which it never unblocks, it lives until its owner exits.
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})
        try:
            resource_tracker.ensure_running()
            self._cancel = self._ctx.Event()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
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
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGHUP})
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

    def _kill(self, conns: Sequence[Any]) -> None:
        """Kill the workers of these pipes (stuck: they did not see the cancel) and mark them for replacing."""
        for conn in conns:
            proc = self._procs[self._conns.index(conn)]
            proc.kill()
            proc.join(timeout=5)
            self._broken.add(conn)

    def _wait_cancellable(self, conns: Sequence[Any], timeout: float, cancel: threading.Event | None) -> list[Any]:
        """The pipes of `conns` with an answer within `timeout` s; Cancelled (the workers still busy killed
        once the grace has passed: a world being built does not look at the cancel flag) on `cancel`."""
        end, cancelled_at, pending = time.monotonic() + timeout, None, list(conns)
        while pending and time.monotonic() < end:
            ready = wait(pending, timeout=0.1)
            pending = [c for c in pending if c not in ready]
            if cancel is not None and cancel.is_set():
                cancelled_at = cancelled_at or time.monotonic()
                self._cancel.set()
                if time.monotonic() > cancelled_at + CANCEL_GRACE_S or not pending:
                    for conn in ready:
                        self._drain(conn)
                    self._kill(pending)
                    self._cancel.clear()
                    raise Cancelled()
        return [c for c in conns if c not in pending]

    def _drain(self, conn: Any) -> None:
        try:
            conn.recv()
        except (EOFError, OSError):
            self._broken.add(conn)

    def setup(self, job: Job, cancel: threading.Event | None = None) -> None:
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
        answered = self._wait_cancellable(self._conns, self._timeout, cancel)
        for conn in answered:
            self._recv(conn)
        if len(answered) < len(self._conns):
            self._kill([c for c in self._conns if c not in answered])
            raise SearchError(f"a search worker did not start within {self._timeout:.0f} s")

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Backend.run: tasks handed to idle worker processes as they free up."""
        schedule = _Schedule(tasks, more)
        idle = list(self._conns)
        busy: dict[Any, int] = {}
        cancelled, cancelled_at = False, 0.0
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
                    cancelled, cancelled_at = True, time.monotonic()
                    self._cancel.set()      # running work units stop at their next node
                if cancelled and busy and time.monotonic() > cancelled_at + CANCEL_GRACE_S:
                    self._kill(list(busy))  # stuck in one long simulation: killed, replaced at the next setup
                    busy.clear()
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
