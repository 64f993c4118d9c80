"""How every process of snake_atomic stops on SIGINT, SIGTERM and SIGHUP (a closed terminal: the same stop as
a Ctrl-C, so a recorder finishes its bag): the signal sets a flag, it never raises.

rclpy's default handler shuts the context down from its signal thread at any moment (a timer, a thread or
the sim's run loop then publishes on an invalid context), and a handler that raises KeyboardInterrupt in the
main thread lands wherever that thread is, inside rclpy too (once in rclpy's Task.__init__: a half-built
Future whose __del__ failed at exit; once in its C++ take: pybind11's "Unable to convert call argument").
So a signal only sets `requested()`; snake_ros.node_runner.spin, the sim's run loop, the planner's wind-down and the
traverse client look at it between two short waits and stop in order, the context valid until the end.

Standard library only: a node's module installs it before its own imports (`install_if_entry`; rclpy's take
seconds), and so does `snake_cli.main`, so that a Ctrl-C during a node's start-up is recorded too and the node
exits 0 before it starts (issue 15, R5)."""
from __future__ import annotations

import atexit
import faulthandler
import os
import signal
import sys
import threading
import time

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)   # SIGHUP: the terminal was closed (issue 28)
# s: a signalled node still running this long is stuck in a library call (a DDS entity's destruction, a
# server's stop) and exits anyway (exit_within); a node whose own wind-down may take longer says so
STOP_BOUND_S = 10.0
_requested = threading.Event()
_received: list[int] = []   # the signals received, in order (the first names the stop in a log line)


class Interrupted(Exception):
    """Raised, synchronously, by a loop that found a stop requested (`check()`): the caller winds down."""


def _on_signal(signum: int, frame: object) -> None:
    # Only a flag (and an Event for threads that wait on it): nothing is raised where the main thread is.
    _received.append(signum)
    _requested.set()


def install() -> None:
    """SIGINT, SIGTERM and SIGHUP set the stop flag from now on (idempotent; an earlier signal stays recorded), and
    are unblocked: a launcher starts its nodes with them blocked (snake_cli.graph_processes.child_options), so
    that one sent during Python's own start-up waits for this handler."""
    for s in SIGNALS:
        signal.signal(s, _on_signal)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)


def install_if_entry(module_name: str, program: str) -> None:
    """install() when this process runs node `program` itself - its console script (`sim_node`) or its module
    with `python -m` (what `ros2 run snake_atomic sim_node` starts) - and not when the module is imported as a
    library (a test, `snake record`). Called at the top of the node's module, before its imports."""
    if module_name == "__main__" or os.path.basename(sys.argv[0]) == program:
        install()


def installed() -> bool:
    """Whether SIGINT is handled by this module now."""
    return signal.getsignal(signal.SIGINT) is _on_signal


def restore() -> None:
    """Python's own handling again: SIGINT raises KeyboardInterrupt, SIGTERM ends the process (for commands
    that are not long-running nodes; the stop flag is cleared)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    clear()


def requested() -> bool:
    """Whether SIGINT or SIGTERM arrived since install() (or the last clear())."""
    return _requested.is_set()


def event() -> threading.Event:
    """The stop flag as an Event (a thread can wait on it)."""
    return _requested


def signal_name() -> str:
    """The first signal received ('SIGINT', 'SIGTERM'), or '' when none."""
    return signal.Signals(_received[0]).name if _received else ""


def check() -> None:
    """Interrupted when a stop is requested."""
    if _requested.is_set():
        raise Interrupted(signal_name())


def clear() -> None:
    """Forget the signals received so far."""
    _requested.clear()
    _received.clear()


# The exit code of a process its stop bound forced out (as coreutils' timeout): not 0, so that `snake launch`
# and `snake traverse` name the node that did not stop by itself.
FORCED_EXIT_CODE = 124


def exit_within(seconds: float, name: str, code: int = FORCED_EXIT_CODE) -> threading.Thread:
    """From the first SIGINT / SIGTERM on, give the process `seconds` to stop by itself, then end it: a library
    call that never returns (a DDS entity's destruction, a server's stop) must not keep a stopped node alive
    (issue 15: foxglove_node once outlived a SIGTERM by 30 s under load; a recorder_node once outlived its
    SIGKILLed `snake traverse` by 30 s, its main thread never back in Python to run the signal's handler). Says
    so on stderr, with every thread's stack for the bug report, and exits with `code`. A watcher thread
    (daemon) that only waits: on the signal's byte on the interpreter's wakeup fd (written by the C-level
    handler the moment the signal arrives, whatever the main thread is doing; main thread only), else on the
    stop flag. The interpreter's exit has the same bound (at_exit_within)."""
    wakeup = None
    if threading.current_thread() is threading.main_thread():
        wakeup, write_end = os.pipe()
        os.set_blocking(write_end, False)
        signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)

    def signalled() -> str:
        """The name of the first SIGINT / SIGTERM, once it came."""
        if wakeup is None:
            _requested.wait()
            return signal_name()
        while True:
            for byte in os.read(wakeup, 64):
                if byte in SIGNALS:
                    return signal.Signals(byte).name
            # another signal with a Python handler (none today): keep waiting

    def watch() -> None:
        which = signalled()
        time.sleep(seconds)
        sys.stderr.write(f"{name}: still stopping {seconds:g} s after {which}: exiting with code {code}; "
                         f"where each thread was:\n")
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(code)
    watcher = threading.Thread(target=watch, name=f"{name} exit-within", daemon=True)
    watcher.start()
    atexit.register(at_exit_within, seconds)
    return watcher


def at_exit_within(seconds: float) -> None:
    """From here on (the last atexit handler: the interpreter is about to finalize) the process has `seconds`
    to end, then faulthandler's watchdog ends it with every thread's stack on stderr and exit code 1. Once
    the interpreter finalizes no daemon thread runs Python again, so exit_within's watcher cannot end a
    destructor that never returns then (an rclpy handle's, DDS's, collected at the exit); this watchdog is a
    thread of C that needs no interpreter."""
    faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
