"""The execution protocol (snake_planner_node.core.execution) without DDS: an executor thread fed by `send`
answers started / done (or a rejection) the way executor_node does, and publishes the joint state and body
poses stamped at each done; results are measured with the core's reward at exactly that stamp."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import queue
from snake_planner_node.core.execution import ExecutionMonitor
from snake_planner_node.core.receding import PlanCancelled, PlanFailed
from snake_sim_node.core.reward import measure
from snake_sim_node.core.spec import WorldSpec


START = np.zeros((3, 3))


@pytest.fixture(scope="module")
def reward_settings():
    return WorldSpec.load("flat", 0).reward


class ThreadExecutor:
    """Takes ids from `send` into a queue and runs them one after the other: `started`, then, after the
    action's `duration` s (or as soon as the next id is queued, whichever is later), the state at the
    done stamp (a decoy one tick before it) and `done`. `reject` ids are answered `rejected`."""

    def __init__(self, monitor: ExecutionMonitor, duration: float = 0.15, reject: set[int] = frozenset(),
                 silent: bool = False):
        self.monitor, self.duration, self.reject, self.silent = monitor, duration, reject, silent
        self.queue: queue.Queue = queue.Queue()
        self.sent: list[int] = []
        self.queued_at_done: list[bool] = []   # was the next id already sent when an action ended?
        self.stamp = 0.0
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def send(self, action_id: int) -> None:
        self.sent.append(action_id)
        self.queue.put(action_id)

    def state(self, action_id: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        positions = START + [0.0, 0.1 * (k + 1), 0.0]
        return positions, np.full(4, 0.1 * action_id)

    def run(self) -> None:
        k = 0
        while True:
            action_id = self.queue.get()
            if action_id is None or self.silent:
                return
            if action_id in self.reject:
                self.monitor.add_event({"event": "rejected", "id": action_id, "reason": "unknown id", "stamp": self.stamp})
                continue
            self.monitor.add_event({"event": "started", "id": action_id, "reason": "", "stamp": self.stamp})
            time.sleep(self.duration)
            self.queued_at_done.append(not self.queue.empty())
            self.stamp += 1.0
            x, q = self.state(action_id, k)
            self.monitor.add_joint_state(self.stamp - 1 / 60, q + 1.0)        # a tick early: not the result
            self.monitor.add_poses(self.stamp - 1 / 60, x + 1.0)
            self.monitor.add_joint_state(self.stamp, q)
            self.monitor.add_poses(self.stamp, x)
            self.monitor.add_event({"event": "done", "id": action_id, "reason": "", "stamp": self.stamp})
            k += 1

    def stop(self) -> None:
        self.queue.put(None)
        self.thread.join(timeout=5.0)


def monitor_for(reward_settings) -> ExecutionMonitor:
    monitor = ExecutionMonitor(threading.Event())
    monitor.set_reference(START, reward_settings)
    return monitor


@pytest.mark.parametrize("lookahead", [True, False])
def test_ids_go_one_at_a_time_and_each_result_is_measured_at_its_done_stamp(reward_settings, lookahead):
    monitor = monitor_for(reward_settings)
    executor = ThreadExecutor(monitor)
    done, started = [], []
    monitor.execute([3, 7, 5], executor.send, 5.0, lookahead, done.append, on_started=lambda: started.append(len(done)))
    executor.stop()
    assert executor.sent == [3, 7, 5] and started == [0]
    # lookahead: the next id waits in the executor's queue when the previous one ends (back to back)
    assert executor.queued_at_done == ([True, True, False] if lookahead else [False, False, False])
    states = [executor.state(a, k) for k, a in enumerate([3, 7, 5])]
    expected = [measure(x, START, q, reward_settings) for x, q in states]
    assert done == expected and done[0].mean_y == pytest.approx(0.1)


def test_a_rejected_halted_or_lost_id_fails_with_the_executors_reason(reward_settings):
    monitor = monitor_for(reward_settings)
    executor = ThreadExecutor(monitor, reject={9})
    done = []
    with pytest.raises(PlanFailed, match="action 9 rejected by the executor: unknown id"):
        monitor.execute([3, 9], executor.send, 5.0, False, done.append)
    executor.stop()
    assert len(done) == 1
    for event, match in [({"event": "halted", "id": 0, "reason": "joint states lost"}, "action 4 halted by the executor"),
                         ({"event": "lost", "id": 0, "reason": "2 ids"}, "lost ids before it took them: 2 ids")]:
        monitor = monitor_for(reward_settings)
        monitor.add_event({"event": "started", "id": 4, "reason": "", "stamp": 0.0})
        monitor.add_event({"event": "done", "id": 5, "reason": "", "stamp": 0.0})   # another id's: not this one's
        monitor.add_event(event)
        with pytest.raises(PlanFailed, match=match):
            monitor.wait_event(4, "done", 1, time.monotonic() + 5.0)
    with pytest.raises(PlanCancelled):   # a plain PlanFailed for a non-rejection is not a cancel
        c = monitor_for(reward_settings)
        c.cancel.set()
        c.wait_event(4, "done", 0, time.monotonic() + 5.0)


def test_cancel_wakes_a_wait_at_once_and_a_silent_executor_times_out(reward_settings):
    monitor = monitor_for(reward_settings)
    executor = ThreadExecutor(monitor, silent=True)
    threading.Timer(0.2, lambda: (monitor.cancel.set(), monitor.wake())).start()
    t0 = time.monotonic()
    with pytest.raises(PlanCancelled):
        monitor.execute([3], executor.send, 30.0, True, lambda m: None)
    assert time.monotonic() - t0 < 1.0
    monitor = monitor_for(reward_settings)
    executor = ThreadExecutor(monitor, silent=True)
    with pytest.raises(PlanFailed, match="action 3 not started after the action timeout"):
        monitor.execute([3], executor.send, 0.3, True, lambda m: None)


class CoreExecutor:
    """The executor's own core (snake_sim_node.core.executor.ActionExecutor) behind a transport that delivers an
    id `transit` s after it was sent, ticked by a simulator thread at `speed` x real time; while `paused`, the frozen
    state is sent again and again with its stamp (as sim_node's heartbeat), so an action starts and never ends."""

    DT = 1 / 60
    speed = 10.0   # x real time

    def __init__(self, monitor: ExecutionMonitor, transit: float = 0.0):
        from snake_sim_node.core.actions import ActionSet
        from snake_sim_node.core.executor import ActionExecutor
        from snake_sim_node.core.robot import RobotModel

        robot = RobotModel.load(None)
        self.core = ActionExecutor(robot, ActionSet.load(None, robot.pair_count), 1 / self.DT)
        self.monitor, self.transit = monitor, transit
        self.q, self.x = np.zeros(robot.joint_count), np.zeros((robot.body_count, 3))
        self.lock = threading.Lock()
        self.stamp, self.paused, self.running = 0.0, False, True
        self.stops = 0
        self.thread = threading.Thread(target=self.tick, daemon=True)
        self.thread.start()

    def events(self, events: list[dict]) -> None:
        for event in events:
            self.monitor.add_event(event)

    def tick(self) -> None:
        while self.running:
            time.sleep(self.DT / self.speed)
            with self.lock:
                if not self.paused:
                    self.stamp += self.DT
                self.monitor.add_joint_state(self.stamp, self.q)
                self.monitor.add_poses(self.stamp, self.x)
                self.events(self.core.on_state(self.q, self.stamp)[1])

    def send(self, action_id: int) -> None:
        def take() -> None:
            with self.lock:
                self.events(self.core.submit(action_id, self.stamp))
        threading.Timer(self.transit, take).start()

    def stop(self) -> None:
        """executor/stop."""
        with self.lock:
            self.stops += 1
            self.events(self.core.stop(self.stamp, "stopped on executor/stop"))

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=5.0)


@pytest.mark.reliability("services", "an id still in transit when a cancel's executor/stop reaches the executor "
                                     "is stopped once the executor has taken it (the executor's own core, a 0.3 s "
                                     "transport): the next plan runs on the simulator it paused; without the second "
                                     "stop its first id waits behind the cancelled plan's")
@pytest.mark.parametrize("stopped_after", [True, False])
def test_an_id_in_transit_at_a_cancel_never_runs_after_the_plan(reward_settings, stopped_after):
    """planner_node's cancel sends executor/stop at once; an id still on its way is queued after that stop.
    The cancelled execution stops it once the executor has taken it; without that, the next plan's first id
    waits behind it, on the simulator that plan paused for its search: until the action timeout (CI, 25 Dec),
    now a failure at once that says so."""
    monitor = ExecutionMonitor(threading.Event())
    monitor.set_reference(np.zeros((10, 3)), reward_settings)
    executor = CoreExecutor(monitor, transit=0.3)
    try:
        def send_then_cancel(action_id: int) -> None:
            executor.send(action_id)
            executor.stop()   # the cancel's executor/stop overtakes the id
            monitor.cancel.set()
            monitor.wake()
        with pytest.raises(PlanCancelled):
            monitor.execute([3, 7], send_then_cancel, 5.0, True, lambda m: None,
                            stop=executor.stop if stopped_after else None)
        if not stopped_after:   # what the planner did before: the id starts after the plan has ended
            wait = time.monotonic() + 5.0
            while executor.core.active is None and time.monotonic() < wait:
                time.sleep(0.01)
            assert executor.core.active is not None and executor.core.active.id == 3
        else:
            assert executor.stops == 2 and executor.core.active is None and not executor.core.queue
        # the next plan: the simulator paused for its search, resumed when its first action starts
        monitor.cancel.clear()
        with executor.lock:
            executor.paused = True
        executor.transit = 0.0
        done: list = []

        def resume() -> None:
            with executor.lock:
                executor.paused = False
        if stopped_after:
            monitor.execute([5], executor.send, 5.0, True, done.append, on_started=resume, stop=executor.stop)
            assert len(done) == 1 and executor.stops == 2
        else:
            with pytest.raises(PlanFailed, match=r"action 5 was queued behind action 3, which another client's id "
                                                 r"started after the round's snapshot"):
                monitor.execute([5], executor.send, 5.0, True, done.append, on_started=resume)
    finally:
        executor.close()


@pytest.mark.reliability("services", "a round's snapshot waits until the executor is idle: another client's action "
                                     "(the executor's own core) ends first; an executor busy past the wait fails it, "
                                     "naming what runs; a silent one (killed, or its clock frozen) is not waited for")
def test_a_round_waits_for_another_clients_action_to_end(reward_settings, monkeypatch):
    from snake_planner_node.core import execution

    monkeypatch.setattr(execution, "QUIET_S", 1.0)   # (5 s in the node; the test's waits scale with it)
    monitor = ExecutionMonitor(threading.Event())
    executor = CoreExecutor(monitor)
    try:
        monitor.wait_idle(0.1)   # nothing heard from the executor yet: idle
        executor.send(3)         # another client's id
        while executor.core.active is None:
            time.sleep(0.01)
        monitor.wait_idle(10.0)
        assert executor.core.active is None and [e["event"] for _, e in monitor.events][-1] == "done"
        executor.speed = 1.0     # real time: 12 actions of 0.5 s
        for _ in range(12):
            executor.send(4)
        while executor.core.active is None:
            time.sleep(0.01)
        t0 = time.monotonic()
        with pytest.raises(PlanFailed, match=r"the executor is still busy after 1.5 s \(action 4 running, \d+ queued"):
            monitor.wait_idle(0.3)   # (at least QUIET_S + 0.5)
        assert 1.5 <= time.monotonic() - t0 < 2.5
        threading.Timer(0.2, lambda: (monitor.cancel.set(), monitor.wake())).start()
        with pytest.raises(PlanCancelled):
            monitor.wait_idle(30.0)
        monitor.cancel.clear()
        with executor.lock:
            executor.paused = True   # an action that never ends, and no event
        t0 = time.monotonic()
        monitor.wait_idle(30.0)
        assert executor.core.active is not None and time.monotonic() - t0 < 2.0
        assert time.monotonic() - monitor.last_event_at >= 1.0   # waited for the silence since the last event
    finally:
        executor.close()


def test_an_execution_that_ends_early_stops_only_what_it_left_running(reward_settings):
    """Every id ended (a failure after the last done): no stop; an executor that never answers: the stop
    comes after SETTLE_S, not never."""
    from snake_planner_node.core import execution

    monitor = ExecutionMonitor(threading.Event())
    monitor.set_reference(np.zeros((10, 3)), reward_settings)
    executor = CoreExecutor(monitor)
    try:
        def fail_after_done(metrics) -> None:
            raise PlanFailed("the robot left the field")
        with pytest.raises(PlanFailed, match="left the field"):
            monitor.execute([3], executor.send, 5.0, True, fail_after_done, stop=executor.stop)
        assert executor.stops == 0
    finally:
        executor.close()
    silent = ExecutionMonitor(threading.Event())
    stops: list[float] = []
    t0 = time.monotonic()
    with pytest.raises(PlanFailed, match=r"not started after the action timeout \(no action_status event since"):
        silent.execute([3], lambda a: None, 0.2, True, lambda m: None, stop=lambda: stops.append(time.monotonic()))
    assert len(stops) == 1 and execution.SETTLE_S <= stops[0] - t0 - 0.2 < execution.SETTLE_S + 1.0
    heard = ExecutionMonitor(threading.Event())   # a timeout says what the executor said last
    heard.add_event({"event": "started", "id": 8, "reason": "", "stamp": 0.0, "active": 8, "queue_length": 0})
    with pytest.raises(PlanFailed, match=r"action 8 not done after the action timeout \(the executor's last event, "
                                         r"started of 8, had action 8 running, 0 queued: is executor_node running\?\)"):
        heard.wait_event(8, "done", 0, time.monotonic() + 0.1)


def test_a_done_without_its_stamped_state_fails_after_the_timeout(reward_settings):
    monitor = monitor_for(reward_settings)
    monitor.add_joint_state(2.0, np.zeros(4))
    monitor.add_poses(2.5, START)          # no pose at 2.0: nothing to measure
    with pytest.raises(PlanFailed, match="no joint_states / body_poses stamped 2.000 s"):
        monitor.measured_at(2.0, time.monotonic() + 0.2)
    monitor.add_poses(2.0, START)
    assert monitor.measured_at(2.0, time.monotonic() + 0.2) == measure(START, START, np.zeros(4), reward_settings)


pytestmark = pytest.mark.timeout(300)


# --- the executor's status events and its count of lost ids (item 14), in the core -----------------------
@pytest.mark.reliability("load: executor queue", "ids overwritten before the executor took them are counted from "
                                                 "the publisher's sequence numbers (one publisher), not guessed with "
                                                 "several; what cannot be counted (numbers before a publisher's first "
                                                 "id taken, ids taken while several publishers were matched) is counted "
                                                 "apart and said; every event kind the core emits is a valid action_status")
def test_sequence_gaps_count_lost_ids_and_every_event_is_valid():
    import numpy as np

    import snake_msgs_json
    from snake_sim_node.core.actions import ActionSet
    from snake_sim_node.core.executor import ActionExecutor, SequenceGaps
    from snake_sim_node.core.robot import RobotModel

    gaps = SequenceGaps()
    assert [gaps.gap(s, 1) for s in (1, 2, 3, 10, 11, 50)] == [0, 0, 0, 6, 0, 38] and gaps.total == 44
    assert gaps.gap(1, 1) == 0 and gaps.gap(5, 1) == 3          # a new publisher (numbers start again)
    assert gaps.before_first == 0 and gaps.note == ""
    assert gaps.gap(5, 1) == 0 and gaps.gap(8, 1) == 2          # another, whose first id taken is its 5th:
    assert gaps.before_first == 4                                # 1..4 not taken here, counted apart, said
    gaps.gap(3, 1)
    assert "its number 3: its 2 earlier id(s) were not taken here" in gaps.note and gaps.before_first == 6
    assert not gaps.uncounted
    assert gaps.gap(9, 2) == 0 and "2 publishers" in gaps.note   # two publishers: not attributed, said once
    assert gaps.gap(20, 2) == 0 and gaps.note == "" and gaps.uncounted and gaps.unattributed == 2
    assert gaps.gap(30, 1) == 0 and gaps.gap(32, 1) == 1         # one again: counting restarts from its next id
    assert gaps.gap(40, 0) == 7                                  # the publisher left: its last ids still count
    assert gaps.gap(None, 1) == 0
    assert (gaps.total, gaps.before_first, gaps.unattributed) == (57, 6, 2)
    assert gaps.summary() == ("not counted: 6 numbered before the first id taken from a publisher, 2 taken while "
                              "several publishers were matched")
    late = SequenceGaps()   # the first id taken is a publisher's 22nd: the 21 before it may have gone to an
    assert late.gap(22, 1) == 0 and late.gap(24, 1) == 1   # executor that ran before this one: not lost, said apart
    assert (late.total, late.before_first) == (1, 21)

    robot = RobotModel.load(None)
    ex = ActionExecutor(robot, ActionSet.load(None, robot.pair_count), 60.0, queue_size=1)
    events = ex.submit(3, 0.0) + ex.submit(4, 0.0) + ex.submit(99, 0.0) + ex.lost(7, 0.0, "7 id(s) overwritten")
    q = np.zeros(robot.joint_count)
    _, started = ex.on_state(q, 0.0)
    _, finished = ex.on_state(q, 100.0)
    events += started + finished + ex.submit(5, 100.0) + ex.lost_states(101.0, 1.5)
    _, resumed = ex.on_state(q, 102.0)
    events += resumed
    kinds = [e["event"] for e in events]
    assert set(kinds) == {"queued", "dropped", "rejected", "lost", "started", "done", "halted", "resumed"}, kinds
    for event in events:   # the executor node publishes them without validating each again (its hot path)
        snake_msgs_json.validate(event, "action_status")
        assert snake_msgs_json.decode(snake_msgs_json.encode(event, "action_status", validate_first=False),
                                      "action_status") == event
    assert ex.lost(0, 0.0, "none") == []
    assert ex.totals["lost"] == 7 and "7 lost before they were taken" in ex.fates()
