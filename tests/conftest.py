"""Shared fixtures. Worlds are real PyBullet worlds (DIRECT mode); nothing physical is mocked."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture
def flat_spec():
    from snake_sim_node.core.spec import WorldSpec
    return WorldSpec.load("flat", 0)


@pytest.fixture
def flat_world(flat_spec):
    from snake_sim_node.core.world import World
    with World(flat_spec) as world:
        yield world


def run_snake(*args: str, timeout: float = 120, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the `snake` command as a user would (same interpreter, from the source tree)."""
    full_env = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "snake_cli.main", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, env=full_env)


# --- ROS graphs in tests --------------------------------------------------------------------------------
# Every test that starts a ROS graph gets its own DDS domain and localhost-only discovery, so two test
# runs (or two tests) on one machine never see each other; every process it starts is stopped by its id.

import json
import time
from typing import Iterator

from snake_cli.common import isolated_ros_env
from snake_cli.graph_processes import GraphProcesses, stop_process

_used_domains: set[int] = set()


def fresh_ros_env() -> dict[str, str]:
    """os.environ plus an unused ROS_DOMAIN_ID (1..100, none twice until all 100 were given out) and localhost-only discovery
    (snake_cli.common.isolated_ros_env: the benchmarks use it too)."""
    return isolated_ros_env(_used_domains)


class Processes(GraphProcesses):
    """Processes started by one test (snake_cli.graph_processes, as `snake launch` starts its nodes, without
    holding their signals: as by hand); all are stopped by their pid at teardown."""

    def __init__(self, env: dict[str, str]):
        super().__init__(env, who="test teardown", hold_signals=False)

    @property
    def started(self) -> list[subprocess.Popen]:
        return [proc for _, proc in self.procs]

    def start(self, *args: str, cwd: Path = REPO, **kwargs) -> subprocess.Popen:
        kwargs.setdefault("stdout", subprocess.PIPE)
        kwargs.setdefault("stderr", subprocess.PIPE)
        return super().start(" ".join(map(str, args))[:120], list(args), cwd=cwd, text=True, **kwargs)

    def snake(self, *args: str, **kwargs) -> subprocess.Popen:
        """Start `snake ARGS` (from the source tree, same interpreter)."""
        return self.start(sys.executable, "-m", "snake_cli.main", *args, **kwargs)

    stop = staticmethod(stop_process)   # one process: SIGINT, then SIGKILL to its group; its exit code

    def stop_all(self, show_logs: bool = False) -> None:
        """Stop every process; with `show_logs` (a failed test), print the end of each one's stderr that the
        test left unread, so that a failure on CI says what the nodes said."""
        try:
            super().stop_all()
        finally:
            for (name, proc) in self.procs:
                if show_logs and proc.stderr and not proc.stderr.closed:
                    try:
                        tail = proc.stderr.read()[-LOG_TAIL_CHARS:]
                    except (OSError, ValueError):   # read by the test already
                        tail = ""
                    print(f"--- {name} (pid {proc.pid}, exit {proc.returncode}): the end of its stderr ---\n{tail}")
                for stream in (proc.stdout, proc.stderr):
                    if stream:
                        stream.close()


@pytest.fixture
def ros_env() -> dict[str, str]:
    return fresh_ros_env()


@pytest.fixture
def probe(ros_env):
    """A probe node (tools.probe.Probe) on the test's own domain, closed after the test."""
    from tools.probe import Probe   # (rclpy only for the tests that start a graph)
    p = Probe(ros_env)
    yield p
    p.close()


LOG_TAIL_CHARS = 4000


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the test item (the `processes` fixture shows the nodes' logs on a failure)."""
    report = yield
    setattr(item, f"report_{report.when}", report)
    return report


@pytest.fixture
def processes(ros_env, request) -> Iterator[Processes]:
    procs = Processes(ros_env)
    try:
        yield procs
    finally:
        report = getattr(request.node, "report_call", None)
        procs.stop_all(show_logs=report is not None and report.failed)


def process_gone(pid: int) -> bool:
    """Whether process `pid` has exited (a zombie, waiting for its parent to reap it, has)."""
    try:
        state = open(f"/proc/{pid}/status").read().split("State:")[1].split()[0]
    except (FileNotFoundError, IndexError):
        return True
    return state in ("Z", "X")


def still_running(pids: list[int]) -> str:
    """What a test reports about processes that should have exited: each one's state, kernel wait channel,
    threads and command line (from /proc), for the failure message."""
    out = []
    for pid in pids:
        if process_gone(pid):
            continue
        try:
            status = dict(line.split(":", 1) for line in open(f"/proc/{pid}/status").read().splitlines() if ":" in line)
            wchan = open(f"/proc/{pid}/wchan").read().strip() or "-"
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode(errors="replace")[:160]
        except OSError:
            continue
        out.append(f"pid {pid} state {status.get('State', '?').strip()} wchan {wchan} threads "
                   f"{status.get('Threads', '?').strip()}: {cmd}")
    return "; ".join(out) or "none"


def wait_for(predicate, timeout: float, interval: float = 0.05, message: str = "condition"):
    """Poll predicate() until it returns a truthy value or `timeout` seconds pass (then AssertionError)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.1f} s waiting for {message}")


# --- what the tests watch: the planner's plans, a process's children -----------------------------------
PLAN_ENDS = ("done", "failed", "cancelled")


def plans(probe) -> list[dict]:
    """Every payload the probe received on the planner's `plan` topic, in order."""
    return [json.loads(m.data) for m in probe.received("plan")]


def plan_end(probe, after: int, timeout: float) -> dict:
    """The first plan payload after the `after`-th that has ended (done / failed / cancelled)."""
    return wait_for(lambda: next((p for p in plans(probe)[after:] if p["state"] in PLAN_ENDS), None), timeout,
                    message="the plan's end")


def plan_once(probe, timeout: float = 60.0, start: float = 60.0) -> dict:
    """Ask planner/plan until it is accepted (a failed plan may still be winding down: "already planning"),
    then the plan's end (plan_end)."""
    from std_srvs.srv import Trigger
    n = len(plans(probe))
    answer = wait_for(lambda: (a := probe.call("planner/plan", Trigger, timeout=start)).success
                      or "already planning" not in a.message and a, 10, interval=0.2,
                      message="planner/plan (a failed plan winds down)")
    assert answer is True or answer.success, answer.message
    return plan_end(probe, n, timeout)


def _process_table() -> dict[int, tuple[int, str]]:
    """{pid: (parent pid, state)} of every process (from /proc)."""
    table = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            table[int(stat.parent.name)] = (int(fields[1]), fields[0])
        except (OSError, IndexError, ValueError):
            continue
    return table


def children(pid: int) -> set[int]:
    """The pids whose parent is `pid`."""
    return {p for p, (parent, _) in _process_table().items() if parent == pid}


def descendants(pid: int) -> set[int]:
    """Every live (not zombie) process below `pid`."""
    below: dict[int, list[int]] = {}
    for p, (parent, state) in _process_table().items():
        if state != "Z":
            below.setdefault(parent, []).append(p)
    out, todo = set(), [pid]
    while todo:
        for child in below.get(todo.pop(), []):
            out.add(child)
            todo.append(child)
    return out


# --- docs/reliability.md: the reliability cases, from the tests themselves ---------------------------------
# A test of bad input, a fault or load carries @pytest.mark.reliability(area, expected). The table of every
# case is written only where asked: SNAKE_RELIABILITY_DOC=PATH (at collection: `make docs` writes
# docs/reliability.md, and tests/test_docs.py checks that the committed one is current) and
# SNAKE_RELIABILITY_REPORT=PATH (at the end of a run, with each case's outcome). A test run never rewrites
# a tracked file. (Environment variables, not options: tests/ is not the rootdir, so a conftest option
# would be unknown when pytest parses the command line.)

_reliability_cases: dict[str, dict] = {}
_reliability_markers: dict[str, tuple[str, str]] = {}


def pytest_configure(config):
    config.addinivalue_line("markers", "reliability(area, expected): a bad-input / fault / load case for docs/reliability.md")


def pytest_runtest_logreport(report):
    if report.when != "call" and not (report.when == "setup" and report.outcome != "passed"):
        return
    marker = _reliability_markers.get(report.nodeid)
    if marker is not None:
        area, expected = marker
        _reliability_cases[report.nodeid] = {"area": area, "expected": expected, "outcome": report.outcome,
                                             "seconds": getattr(report, "duration", 0.0)}


def pytest_collection_modifyitems(session, config, items):
    for item in items:
        marker = item.get_closest_marker("reliability")
        if marker is not None:
            area = marker.kwargs.get("area", marker.args[0] if marker.args else "other")
            expected = marker.kwargs.get("expected", marker.args[1] if len(marker.args) > 1 else "")
            _reliability_markers[item.nodeid] = (area, expected)
    path = os.environ.get("SNAKE_RELIABILITY_DOC")
    if path:
        files = {str(p.relative_to(REPO)) for p in (REPO / "tests").glob("test_*.py")}
        collected = {item.nodeid.split("::")[0] for item in items}
        if not files <= collected or config.getoption("-k") or config.getoption("-m"):
            raise pytest.UsageError("SNAKE_RELIABILITY_DOC needs every test file collected (no -k, -m or file arguments)")
        Path(path).write_text(reliability_table({n: {"area": a, "expected": e} for n, (a, e) in _reliability_markers.items()}))


def reliability_table(cases: dict[str, dict], outcomes: bool = False) -> str:
    """docs/reliability.md: every case with its area and expected behaviour (and, for a run's report, its
    outcome), then the figures the fault and load tests measured (docs/reliability_figures.md)."""
    rows = sorted(cases.items(), key=lambda kv: (kv[1]["area"], kv[0]))
    lines = ["# Reliability", "",
             "Generated from the tests (`make docs`; tests/test_docs.py checks that this page is current): every",
             "bad-input, fault and load case the suite tries, with the behaviour it must show. Each is a test of",
             "`make test` (= CI), so a landed main passes all of them; `SNAKE_RELIABILITY_REPORT=FILE pytest` writes",
             "this table with the outcome of a run. Figures measured by the fault and load tests are below the table.", ""]
    if outcomes:
        passed = sum(1 for _, c in rows if c["outcome"] == "passed")
        lines += [f"**{passed} of {len(rows)} cases passed.**", "",
                  "| area | case (test) | expected behaviour | outcome |", "|---|---|---|---|"]
    else:
        lines += [f"**{len(rows)} cases.**", "", "| area | case (test) | expected behaviour |", "|---|---|---|"]
    for nodeid, case in rows:
        name = nodeid.split("::", 1)[1].replace("|", "\\|")
        lines.append(f"| {case['area']} | `{name}` | {case['expected']} |" + (f" {case['outcome']} |" if outcomes else ""))
    figures = REPO / "docs" / "reliability_figures.md"
    if figures.exists():
        lines += ["", figures.read_text().strip()]
    return "\n".join(lines) + "\n"


def pytest_sessionfinish(session, exitstatus):
    path = os.environ.get("SNAKE_RELIABILITY_REPORT")
    if path and _reliability_cases:
        Path(path).write_text(reliability_table(_reliability_cases, outcomes=True))
