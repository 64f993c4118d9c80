"""planner_node's plan lifecycle (core.plan_lifecycle) without ROS: every transition, the refusal messages,
a cancel before, during and after a plan, and the races of the service callbacks with the plan threads."""
from __future__ import annotations

import threading

import pytest

from snake_planner_node.core.plan_lifecycle import CANCELLING, ENDING, IDLE, RUNNING, WAITING, PlanLifecycle

WHAT = "greedy, depth 4"
BUSY_1 = "already planning (plan 1); call planner/cancel first"


def started(lifecycle: PlanLifecycle) -> PlanLifecycle:
    """`lifecycle` with plan 1 accepted and running."""
    answer = lifecycle.request(WHAT)
    assert answer.ok and answer.plan_id == 1 and answer.after is None, answer
    return lifecycle


def test_before_any_plan_it_is_idle_and_there_is_nothing_to_cancel():
    lifecycle = PlanLifecycle()
    assert lifecycle.state() == IDLE and lifecycle.plan_id == 0
    answer = lifecycle.cancel_plan()
    assert not answer.ok and answer.message == "nothing to cancel" and answer.plan_id == 0
    assert lifecycle.cancel.is_set()   # (nothing runs that would see it; the next plan clears it)
    assert lifecycle.state() == IDLE


def test_a_request_starts_plan_1_and_a_second_one_is_refused_while_it_runs():
    lifecycle = PlanLifecycle()
    answer = lifecycle.request(WHAT)
    assert answer.ok and answer.message == "plan 1 started (greedy, depth 4)" and answer.after is None
    assert lifecycle.state() == RUNNING and lifecycle.plan_id == 1 and not lifecycle.cancel.is_set()
    again = lifecycle.request(WHAT)
    assert not again.ok and again.message == BUSY_1 and again.plan_id == 1
    assert lifecycle.plan_id == 1 and lifecycle.state() == RUNNING


def test_a_refusal_of_bad_settings_is_given_when_nothing_runs_and_already_planning_wins_when_a_plan_runs():
    lifecycle = PlanLifecycle()
    bad = lifecycle.request("", refusal="bad planner parameters: depth 0")
    assert not bad.ok and bad.message == "bad planner parameters: depth 0" and lifecycle.plan_id == 0
    assert lifecycle.state() == IDLE
    started(lifecycle)
    busy = lifecycle.request("", refusal="bad planner parameters: depth 0")
    assert not busy.ok and busy.message == BUSY_1


def test_a_cancel_during_a_plan_cancels_it_and_the_next_plan_waits_for_its_thread():
    lifecycle = started(PlanLifecycle())
    cancel = lifecycle.cancel_plan()
    assert cancel.ok and cancel.message == "plan 1 cancelled" and lifecycle.cancel.is_set()
    assert lifecycle.state() == CANCELLING
    # accepted at once (not "already planning"): it waits for plan 1's thread, the event stays set for it
    second = lifecycle.request(WHAT)
    assert second.ok and second.plan_id == 2 and second.after == 1
    assert second.message == "plan 2 started (greedy, depth 4, after plan 1 has wound down)"
    assert lifecycle.state() == WAITING and lifecycle.cancel.is_set()
    # a third request while plan 2 waits is refused, before plan 2's thread has done anything
    third = lifecycle.request(WHAT)
    assert not third.ok and third.message == "already planning (plan 2); call planner/cancel first"
    lifecycle.ended(1)   # plan 1's thread says "cancelled", resumes the simulator, returns
    lifecycle.finished(1)
    assert lifecycle.state() == WAITING
    assert lifecycle.begin(2) and not lifecycle.cancel.is_set() and lifecycle.state() == RUNNING
    assert lifecycle.request(WHAT).message == "already planning (plan 2); call planner/cancel first"


def test_a_plan_cancelled_while_it_waits_does_not_run():
    lifecycle = started(PlanLifecycle())
    lifecycle.cancel_plan()
    assert lifecycle.request(WHAT).after == 1
    cancel = lifecycle.cancel_plan()
    assert cancel.ok and cancel.message == "plan 2 cancelled"
    lifecycle.finished(1)
    assert not lifecycle.begin(2) and lifecycle.cancel.is_set()
    assert lifecycle.state() == CANCELLING   # until its thread says so and returns
    lifecycle.ended(2)
    assert lifecycle.state() == ENDING
    lifecycle.finished(2)
    assert lifecycle.state() == IDLE


def test_after_a_plan_has_ended_there_is_nothing_to_cancel_and_a_request_waits_for_its_thread():
    lifecycle = started(PlanLifecycle())
    lifecycle.ended(1)   # it has published "failed"; its thread still resumes the simulator
    assert lifecycle.state() == ENDING
    cancel = lifecycle.cancel_plan()
    assert not cancel.ok and cancel.message == "nothing to cancel (plan 1 has ended)"
    second = lifecycle.request(WHAT)
    assert second.ok and second.after == 1 and "after plan 1 has wound down" in second.message
    lifecycle.finished(1)
    # the cancel above was of plan 1 only: plan 2 runs
    assert lifecycle.begin(2) and not lifecycle.cancel.is_set()


def test_once_the_plan_thread_has_returned_it_is_idle_and_the_next_plan_starts_at_once():
    lifecycle = started(PlanLifecycle())
    lifecycle.ended(1)
    lifecycle.finished(1)
    assert lifecycle.state() == IDLE
    assert lifecycle.cancel_plan().message == "nothing to cancel (plan 1 has ended)"
    assert lifecycle.cancel.is_set()
    second = lifecycle.request(WHAT)
    assert second.ok and second.after is None and second.message == "plan 2 started (greedy, depth 4)"
    assert not lifecycle.cancel.is_set() and lifecycle.state() == RUNNING


def test_a_thread_that_returns_without_saying_it_ended_leaves_nothing_running():
    lifecycle = started(PlanLifecycle())
    lifecycle.finished(1)
    assert lifecycle.state() == IDLE and lifecycle.cancel_plan().message == "nothing to cancel (plan 1 has ended)"


def test_closing_sets_the_cancel_event_of_the_running_plan():
    lifecycle = started(PlanLifecycle())
    lifecycle.close()
    assert lifecycle.cancel.is_set() and lifecycle.state() == CANCELLING
    # the wind-down's cancel is not planner/cancel's: the plan still counts as not cancelled on it
    assert lifecycle.cancel_plan().message == "plan 1 cancelled"


def test_an_event_given_is_the_one_set_and_cleared():
    event = threading.Event()
    lifecycle = PlanLifecycle(event)
    started(lifecycle).cancel_plan()
    assert event.is_set() and lifecycle.cancel is event


@pytest.mark.parametrize("trial", range(3))
def test_a_cancel_racing_the_end_of_a_plan_answers_consistently(trial):
    """A cancel at the moment the plan publishes its end answers "plan 1 cancelled" (it came first: the
    executor is stopped) or "nothing to cancel (plan 1 has ended)", never both or neither; either way the
    next request is accepted and waits for the plan's thread."""
    answers = []
    for _ in range(300):
        lifecycle = started(PlanLifecycle())
        barrier = threading.Barrier(2)
        out: list = []

        def end() -> None:
            barrier.wait()
            lifecycle.ended(1)

        def cancel() -> None:
            barrier.wait()
            out.append(lifecycle.cancel_plan())
        threads = [threading.Thread(target=end), threading.Thread(target=cancel)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        answer = out[0]
        assert (answer.ok, answer.message) in ((True, "plan 1 cancelled"), (False, "nothing to cancel (plan 1 has ended)"))
        assert lifecycle.state() == ENDING and lifecycle.cancel.is_set()
        assert lifecycle.request(WHAT).after == 1
        answers.append(answer.ok)
    assert answers   # (which one comes first is the scheduler's: both are right)


def test_requests_racing_each_other_start_one_plan():
    for _ in range(200):
        lifecycle = PlanLifecycle()
        barrier = threading.Barrier(4)
        out: list = []

        def request() -> None:
            barrier.wait()
            out.append(lifecycle.request(WHAT))
        threads = [threading.Thread(target=request) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(a.ok for a in out) == [False, False, False, True]
        assert lifecycle.plan_id == 1 and all(a.message == BUSY_1 for a in out if not a.ok)
