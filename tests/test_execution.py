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
