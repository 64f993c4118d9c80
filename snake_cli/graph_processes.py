"""The processes of a ROS 2 graph, started and stopped one way: by `snake launch`, `snake traverse`, the tests
(tests/conftest.py) and the benchmarks (bench/graph.py, bench/bag.py).

Each process gets its own session (a terminal's Ctrl-C reaches only the launcher, which stops the nodes in
order) and SIGTERM when the launcher dies (SIGKILL, the OOM killer, a closed terminal: the nodes stop as on
Ctrl-C, the recorder closes its bag, instead of living on as orphans; Linux only: prctl PR_SET_PDEATHSIG). A
launcher also starts its nodes with SIGINT and SIGTERM blocked until the node's own handler is in
(snake_ros.shutdown.install unblocks them): a signal during Python's start-up is then held, not a
KeyboardInterrupt traceback from `site`. Stopping is by pid: SIGINT to every process (the last started first),
one shared deadline, then SIGKILL to what is left of each process's group."""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from typing import Any

from snake_ros import shutdown


def child_options(hold_signals: bool = True) -> dict:
    """Popen options of a graph's process: its own session, SIGTERM when this process dies, and (with
    `hold_signals`, for the package's nodes) SIGINT, SIGTERM and SIGHUP blocked until its handler is in."""
    prctl = None
    if sys.platform.startswith("linux"):
        try:
            prctl = ctypes.CDLL(None, use_errno=True).prctl
        except (OSError, AttributeError):
            prctl = None
    parent = os.getpid()

    def in_child() -> None:   # runs in the child between fork and exec (the signal mask survives the exec)
        if hold_signals:
            signal.pthread_sigmask(signal.SIG_BLOCK, shutdown.SIGNALS)
        if prctl is None:
            return
        prctl(1, int(signal.SIGTERM), 0, 0, 0)   # PR_SET_PDEATHSIG
        if os.getppid() != parent:          # the launcher died before prctl: we are already orphaned
            os.kill(os.getpid(), signal.SIGTERM)   # (held until the node's handler is in, or it ends the child)
    return {"start_new_session": True, "preexec_fn": in_child}


class GraphProcesses:
    """The processes of one graph, in start order, each (name, Popen); `stop_all()` ends them all by pid.
    `env`: their environment (None: this one's); `who` starts the line naming a process that had to be killed."""

    def __init__(self, env: dict[str, str] | None = None, who: str = "snake launch", hold_signals: bool = True):
        self.env, self.who, self.hold_signals = env, who, hold_signals
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, argv: list[str], **popen: Any) -> subprocess.Popen:
        """Start `argv` as the graph's process `name` (Popen options `popen`: cwd, stdout, env, ...; they win
        over child_options')."""
        popen.setdefault("env", self.env)
        proc = subprocess.Popen(list(argv), **{**child_options(self.hold_signals), **popen})
        self.procs.append((name, proc))
        return proc

    def exited(self) -> str | None:
        """The name of the first process that has exited, or None while all run."""
        return next((name for name, proc in self.procs if proc.poll() is not None), None)

    def stop_all(self, timeout: float = 10.0) -> dict[str, int]:
        """SIGINT every running process by pid (the last started first), wait for all up to `timeout` s in
        all, SIGKILL those still running (saying so on stderr), then whatever is left of each one's process
        group (a worker it started); their exit codes by name."""
        for _, proc in reversed(self.procs):
            if proc.poll() is None:
                try:
                    os.kill(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        codes = {}
        for name, proc in self.procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                sys.stderr.write(f"{self.who}: {name} (pid {proc.pid}) did not stop in {timeout:g} s: killing it\n")
                proc.kill()
                proc.wait(timeout=5)
            codes[name] = proc.returncode
        for _, proc in self.procs:
            try:   # its own session: the group is the process's, and what it started is in it
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        return codes

    def __enter__(self) -> "GraphProcesses":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> int:
    """One process: SIGINT by pid, then SIGKILL to its group if it does not exit in `timeout` s; its exit code."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGINT)
            proc.wait(timeout=timeout)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=timeout)
    return proc.returncode
