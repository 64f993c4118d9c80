"""The planner's wait on a service call (sim_client.answered, used by SimClient.call and ExecutorLink's
executor/stop) on a real rclpy client in its own domain: an answer comes back; an unanswered call gives up at
its deadline, or at once when told to stop, and leaves no pending request behind."""
from __future__ import annotations

import threading
import time

import pytest
from std_srvs.srv import Trigger

from snake_planner_node.ros.sim_client import answered

pytestmark = pytest.mark.timeout(60)


def _pending(client) -> int:
    return len(client._pending_requests)   # rclpy's own book of calls awaiting an answer


def test_a_call_is_answered_or_given_up_without_a_pending_request(probe):
    node = probe.node
    node.create_service(Trigger, "answers", lambda request, response: Trigger.Response(success=True, message="yes"))
    served, silent = node.create_client(Trigger, "answers"), node.create_client(Trigger, "nobody_serves_this")
    assert served.wait_for_service(timeout_sec=10.0)

    future = served.call_async(Trigger.Request())
    assert answered(served, future, lambda: time.monotonic() + 10.0)
    assert future.result().message == "yes" and _pending(served) == 0

    start = time.monotonic()
    future = silent.call_async(Trigger.Request())
    assert not answered(silent, future, lambda: start + 0.3)
    assert 0.3 <= time.monotonic() - start < 5.0 and _pending(silent) == 0 and not future.done()

    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    start = time.monotonic()
    future = silent.call_async(Trigger.Request())
    assert not answered(silent, future, lambda: start + 30.0, stop.is_set)
    assert time.monotonic() - start < 5.0 and _pending(silent) == 0
