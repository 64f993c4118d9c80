"""planner_node through the real graph: plans from a snapshot and executes them, cancels, refuses bad run-time
parameters, survives hostile answers and payloads, and accepts the next plan as soon as one has ended."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import Processes, plan_once, plans, wait_for  # noqa: E402
from tools.probe import Probe  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from snake_ros import graph_names  # noqa: E402


pytestmark = pytest.mark.timeout(300)


START = 90.0


def start_plan(probe, plan_id: int, timeout: float = START) -> str:
    """planner/plan, answered as plan `plan_id` started; its answer. The probe sends a request again when an
    answer is late (Fast DDS drops some to a just-made client on a loaded machine): the repeat of a request that
    did start the plan reads "already planning (plan <plan_id>)", which is the same start."""
    from std_srvs.srv import Trigger

    message = probe.call("planner/plan", Trigger, timeout=timeout).message
    assert f"plan {plan_id} started" in message or f"already planning (plan {plan_id})" in message, message
    return message


def fake_simulator(node, snapshot_success: bool, snapshot_message: str, resume_s: float = 0.0,
                   release: threading.Event | None = None) -> dict[str, list]:
    """sim/snapshot (always this answer) and sim/pause (its resume answered `resume_s` late, or when `release`
    is set) on `node`; the calls each received, as (time.monotonic(), request data)."""
    from std_srvs.srv import SetBool, Trigger

    release = release or threading.Event()
    calls: dict[str, list] = {"sim/snapshot": [], "sim/pause": []}

    def snapshot(request, response):
        calls["sim/snapshot"].append((time.monotonic(), None))
        response.success, response.message = snapshot_success, snapshot_message
        return response

    def pause(request, response):
        calls["sim/pause"].append((time.monotonic(), request.data))
        if not request.data:
            release.wait(resume_s)
        response.success, response.message = True, "paused" if request.data else "running"
        return response
    node.create_service(Trigger, "sim/snapshot", snapshot)
    node.create_service(SetBool, "sim/pause", pause)
    return calls


@pytest.mark.reliability("payload: JSON", "'[' * 100000 on /snake/action_status: planner_node logs it and keeps serving")
def test_planner_survives_deeply_nested_json_on_action_status(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline")
    probe = Probe(ros_env)
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        probe.publish("action_status", String(data="[" * 100_000), graph_names.QOS["action_status"])
        probe.wait_for_subscriber("action_status")
        for _ in range(3):
            probe.publish("action_status", String(data="[" * 100_000), graph_names.QOS["action_status"])
        time.sleep(2.0)
        assert planner.poll() is None, planner.stderr.read()[-3000:]
        assert probe.call("planner/cancel", Trigger, timeout=20).message == "nothing to cancel"
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "Traceback" not in err and "RecursionError" not in err
    assert "levels deep" in err


@pytest.mark.reliability("services: hostile answer", "a sim/snapshot answer nested 100,000 levels deep: the plan fails "
                                                   "with 'bad snapshot ... levels deep', the planner stays up, plans "
                                                   "again, exits 0 on SIGINT, no traceback")
def test_planner_survives_a_deeply_nested_snapshot_answer(processes, ros_env):

    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    probe = Probe(ros_env)
    calls = fake_simulator(probe.node, True, "[" * 100_000)   # a foreign or broken simulator's answer
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        for attempt in (1, 2):
            start_plan(probe, attempt)

            def failed() -> list[dict]:
                return [d for m in probe.received("planner_status") if (d := json.loads(m.data))["state"] == "failed"]
            wait_for(lambda: len(failed()) >= attempt, START, message=f"plan {attempt} failed")
            reason = failed()[-1]["reason"]
            assert "bad snapshot" in reason and "levels deep" in reason, reason
        assert len(calls["sim/snapshot"]) >= 2 and planner.poll() is None
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "Traceback" not in err and "RecursionError" not in err, err[-3000:]


# --- planner parameters at set time (item 11) -------------------------------------------------------------
@pytest.mark.reliability("parameters: run time", "ros2 param set planner search bogus / candidates [99] / beam 0 / "
                                                 "model missing: refused at set time with the plan's reason, value unchanged")
def test_planner_parameters_rejected_at_set_time(processes, ros_env):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from tools.probe import Probe

    def value(kind: str, v) -> ParameterValue:
        if kind == "string":
            return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
        if kind == "ints":
            return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)

    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline")
    probe = Probe(ros_env)
    try:
        def set_one(name: str, kind: str, v):
            request = SetParameters.Request(parameters=[Parameter(name=name, value=value(kind, v))])
            return probe.call("/snake/planner_node/set_parameters", SetParameters, timeout=START, request=request).results[0]
        for name, kind, v, reason in [("search", "string", "bogus", "unknown search 'bogus'"),
                                      ("candidates", "ints", [99], "candidate actions must be distinct ids 0..34"),
                                      ("ranker", "string", "psychic", "unknown ranker"),
                                      ("model", "string", "/nonexistent.npz", "no such model file")]:
            result = set_one(name, kind, v)
            assert not result.successful and reason in result.reason, (name, result.reason)
        assert set_one("depth", "int", 9).successful
        got = probe.call("/snake/planner_node/get_parameters", GetParameters, timeout=20,
                         request=GetParameters.Request(names=["search", "candidates", "ranker", "depth"])).values
        assert got[0].string_value == "beam" and list(got[1].integer_array_value) == [-1]
        assert got[2].string_value == "all" and got[3].integer_value == 9
    finally:
        probe.close()
    assert planner.poll() is None


# --- plan right after cancel (item 12), plan logs (item 15) -----------------------------------------------
@pytest.mark.reliability("services", "plan, cancel after 1.5 s, plan again: accepted at once (not 'already planning'), "
                                     "plan 2 runs to its end; the planner logs start, each round and the end at INFO")
def test_plan_accepted_right_after_cancel_and_logged(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    processes.snake("sim_node")
    processes.snake("executor_node")
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=4", "-p", "receding_horizon:=true")
    probe = Probe(ros_env)
    try:
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
        probe.call("executor/stop", Trigger, timeout=START)
        probe.call("sim/snapshot", Trigger, timeout=START)
        probe.call("planner/cancel", Trigger, timeout=START)
        first = probe.call("planner/plan", Trigger, timeout=20)
        assert first.success, first.message
        time.sleep(1.5)
        # cancelled while searching, the simulator paused: the cancelled plan must resume it as it ends
        wait_for(lambda: any(json.loads(m.data)["state"] == "searching" for m in probe.received("planner_status")),
                 60, message="plan 1 searching")
        assert probe.call("planner/cancel", Trigger, timeout=20).success
        t = time.monotonic()
        second = probe.call("planner/plan", Trigger, timeout=20)
        answered = time.monotonic() - t
        assert second.success and "plan 2 started" in second.message, second.message
        assert answered < 1.0, f"planner/plan took {answered:.2f} s"
        plans = lambda: [json.loads(m.data) for m in probe.received("plan")]   # noqa: E731
        end = wait_for(lambda: next((p for p in plans() if p["plan_id"] == 2 and p["state"] in ("done", "failed", "cancelled")),
                                    None), 180, message="plan 2's end")
        assert end["state"] == "done" and len(end["executed"]) == 4, end
        assert any(p["plan_id"] == 1 and p["state"] == "cancelled" for p in plans())
    finally:
        probe.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    err = planner.stderr.read()
    assert "plan 2 started: greedy depth 4" in err, err[-3000:]
    # Every round at INFO, in order, from the step the previous ones reached, with the actions the plan holds.
    rounds = [(int(k), int(start), [int(a) for a in re.findall(r"-?\d+", ids)]) for k, start, ids in
              re.findall(r"\[INFO\] .*plan 2 round (\d+) from step (\d+): \d+ simulations in [\d.]+ s -> actions \[([^\]]*)\]", err)]
    assert [k for k, _, _ in rounds] == list(range(1, end["replans"] + 2)), err[-3000:]
    assert [start for _, start, _ in rounds] == [sum(len(a) for _, _, a in rounds[:i]) for i in range(len(rounds))]
    assert [a for _, _, ids in rounds for a in ids] == end["actions"], (rounds, end["actions"])
    # The end at INFO with the result line: the plan's own figures.
    final = end["final"]
    assert (f"plan 2 done: 4 of 4 actions executed, executed reward {final['executed_reward']:+.4f} vs predicted "
            f"{final['predicted_reward']:+.4f}, {end['evaluations']} simulations, {end['replans']} replans") in err, err[-3000:]
    assert re.search(r"\[INFO\] .*plan 2 done: ", err) and re.search(r"\[INFO\] .*plan 1 cancelled", err), err[-3000:]
    assert "Traceback" not in err


@pytest.mark.reliability("services", "an id sent by hand, then planner/plan at once: the plan's snapshot waits until "
                                     "that action has ended (paused for the search, the simulator froze it and the "
                                     "plan's first id waited behind it until the action timeout) and the plan runs to "
                                     "its end, its actions after it")
def test_a_plan_waits_for_an_action_sent_by_hand(processes, ros_env):
    from std_msgs.msg import Int32

    processes.snake("sim_node")
    processes.snake("executor_node")
    processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
                    "-p", "depth:=2", "-p", "action_timeout:=10.0")
    probe = Probe(ros_env)
    try:
        probe.subscribe("action_status", String, graph_names.QOS["action_status"])
        probe.subscribe("plan", String, graph_names.QOS["plan"])
        probe.call("executor/stop", Trigger, timeout=START)
        probe.call("planner/cancel", Trigger, timeout=START)
        # the planner hears the executor's events (the graph shows its subscription; DDS matches just after)
        wait_for(lambda: any(i.node_name == "planner_node"
                             for i in probe.node.get_subscriptions_info_by_topic("/snake/action_status")), 30,
                 message="the planner's action_status subscription")
        probe.publish("atomic_action", Int32(data=-1), graph_names.QOS["atomic_action"])   # (rejected if it goes)
        probe.wait_for_subscriber("atomic_action")
        probe.wait_for_publisher("action_status")
        time.sleep(1.0)
        probe.publish("atomic_action", Int32(data=3), graph_names.QOS["atomic_action"])
        events = lambda: [json.loads(m.data) for m in probe.received("action_status")]   # noqa: E731
        wait_for(lambda: any(e["event"] == "started" for e in events()), 30, message="the action sent by hand started")
        start_plan(probe, 1)
        end = wait_for(lambda: next((p for p in plans(probe) if p["state"] in ("done", "failed", "cancelled")), None),
                       120, message="the plan's end")
        assert end["state"] == "done" and len(end["executed"]) == 2, end
        runs = [(e["event"], e["id"]) for e in events() if e["event"] in ("started", "done")]
        assert runs == [("started", 3), ("done", 3)] + [(kind, a) for a in end["actions"] for kind in ("started", "done")], runs
    finally:
        probe.close()


@pytest.mark.reliability("services", "a plan that has published its end (failed) while its thread still resumes a slow "
                                     "simulator: planner/plan at once is accepted (not 'already planning') and starts "
                                     "after that resume; exit 0 on SIGINT, no traceback")
def test_plan_accepted_as_soon_as_the_previous_one_has_said_it_ended(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    resume_s = 3.0   # the fake simulator's resume answers this late: the plan thread outlives its "failed"
    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)   # own executors: a slow answer blocks only sim
    pauses = fake_simulator(sim.node, False, "no clone here", resume_s)["sim/pause"]
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1", "-p", f"snapshot_timeout:={resume_s + 10}")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        start_plan(probe, 1)
        ended = lambda plan_id: [d for m in probe.received("planner_status")   # noqa: E731
                                 if (d := json.loads(m.data))["plan_id"] == plan_id and d["state"] == "failed"]
        wait_for(lambda: ended(1), START, message="plan 1 failed", interval=0.01)
        seen = time.monotonic()
        start_plan(probe, 2)
        wait_for(lambda: ended(2), START, message="plan 2 failed")
        resumes = [t for t, paused in pauses if not paused]
        # The race is real: plan 2 was asked for while plan 1's resume was still being answered.
        assert resumes and seen < resumes[0] + resume_s, (seen, resumes)
        # And plan 2 began (its first status) only once plan 1's resume was answered: it waited for the thread.
        began = min(t for t, m in probe.timed("planner_status") if json.loads(m.data)["plan_id"] == 2)
        assert began >= resumes[0] + resume_s, (began, resumes)
        assert "no clone here" in ended(2)[0]["reason"] and planner.poll() is None
    finally:
        probe.close()
        sim.close()
    os.kill(planner.pid, signal.SIGINT)
    assert planner.wait(timeout=30) == 0
    assert "Traceback" not in planner.stderr.read()


@pytest.mark.reliability("shutdown", "SIGINT while the plan thread waits for a simulator's resume that never comes: "
                                     "exit 0 within 8 s (it took the 10 s wind-down and a 5 s join, then destroyed the "
                                     "node under the waiting thread: once a SIGSEGV), no traceback")
def test_planner_signalled_while_its_resume_hangs_exits_promptly(processes, ros_env):
    from tools.probe import Probe
    from std_srvs.srv import Trigger

    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    release = threading.Event()   # the fake simulator's resume answers only at the end of the test
    pauses = fake_simulator(sim.node, False, "no clone here", 300.0, release)["sim/pause"]
    planner = processes.snake("planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline",
                              "-p", "search:=greedy", "-p", "depth:=1", "-p", "snapshot_timeout:=10.0")
    try:
        assert probe.call("planner/cancel", Trigger, timeout=START).message == "nothing to cancel"
        start_plan(probe, 1)
        wait_for(lambda: any(not paused for _, paused in pauses), START, message="the resume asked for")
        time.sleep(0.5)   # the plan thread is inside the call
        signalled = time.monotonic()
        os.kill(planner.pid, signal.SIGINT)
        code = planner.wait(timeout=60)
        took = time.monotonic() - signalled
    finally:
        release.set()
        probe.close()
        sim.close()
    err = planner.stderr.read()
    assert code == 0 and "Traceback" not in err and "Fatal Python error" not in err, (code, err[-3000:])
    assert took < 8.0, f"planner_node took {took:.1f} s to stop: {err[-2000:]}"


@pytest.mark.reliability("services: hostile answer", "planner/cancel after the plan has failed (its thread still resuming "
                                                     "the simulator): 'nothing to cancel', not 'cancelled'")
def test_cancel_after_a_failed_plan_says_there_is_nothing_to_cancel(processes, ros_env):
    from tools.probe import Probe
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from snake_ros import graph_names

    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    fake_simulator(sim.node, False, "no clone here", resume_s=5.0)
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    processes.snake("planner_node", "--ros-args", "-p", "backend:=inline", "-p", "search:=greedy", "-p", "depth:=1")
    try:
        start_plan(probe, 1)
        wait_for(lambda: [m for m in probe.received("planner_status") if json.loads(m.data)["state"] == "failed"],
                 START, message="plan 1 failed")
        answer = probe.call("planner/cancel", Trigger, timeout=START)
        assert answer.message == "nothing to cancel (plan 1 has ended)", answer.message
    finally:
        sim.close()
        probe.close()


@pytest.mark.reliability("services: hostile answer", "a snapshot whose physics.time_step is 1e-8 s (a world that would "
                                                     "take days to build): the plan fails at once naming the key")
def test_a_snapshot_with_a_tiny_time_step_fails_the_plan_naming_it(processes, ros_env):
    from snake_sim_node.core import clone
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    from tools.probe import Probe
    from std_msgs.msg import String

    from snake_ros import graph_names

    with World(WorldSpec.load("flat", 0)) as world:
        data = clone.snapshot(world)
    data["spec"]["physics"]["time_step"] = 1e-8
    sim, probe = Probe(ros_env, name="fake_sim"), Probe(ros_env)
    fake_simulator(sim.node, True, json.dumps(data))
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    processes.snake("planner_node", "--ros-args", "-p", "search:=greedy", "-p", "depth:=1", "-p", "workers:=1")
    try:
        start_plan(probe, 1)
        ended = lambda: [d for m in probe.received("planner_status")   # noqa: E731
                         if (d := json.loads(m.data))["state"] in ("failed", "done", "cancelled")]
        wait_for(ended, START, message="plan 1 ended")
        end = ended()[0]
        assert end["state"] == "failed" and "time_step" in end["reason"], end
    finally:
        sim.close()
        probe.close()


def planner_cmd(*extra: str) -> list[str]:
    return ["planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=inline", "-p", "search:=greedy",
            "-p", "depth:=1", "-p", "candidates:=[3,4]", "-p", "snapshot_timeout:=2.0", *extra]


@pytest.mark.reliability("payload: snapshot over ROS",
                         "a sim/snapshot answer that is malformed / too large / of a future version: the plan fails "
                         "with 'bad snapshot: <reason>', the planner runs on")
def test_bad_snapshot_payloads_fail_the_plan_with_the_reason(processes, probe):
    answers = iter(["{truncated", "x" * (4 * 1024 * 1024 + 1), json.dumps({"schema": "snake_atomic/snapshot@9"})])
    reasons = ["not valid JSON", "exceeds the", "snapshot@9"]

    def fake_snapshot(request, response):   # a broken simulator
        response.success, response.message = True, next(answers)
        return response
    def fake_pause(request, response):      # its pause works (the planner pauses the sim before a snapshot)
        response.success, response.message = True, "paused" if request.data else "running"
        return response
    probe.node.create_service(Trigger, "sim/snapshot", fake_snapshot)
    probe.node.create_service(SetBool, "sim/pause", fake_pause)
    planner = processes.snake(*planner_cmd())
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    for reason in reasons:
        plan = plan_once(probe, 30)
        assert plan["state"] == "failed" and plan["reason"].startswith("bad snapshot:") and reason in plan["reason"], plan
    assert planner.poll() is None


def snapshot(probe: Probe) -> dict:
    answer = probe.call("sim/snapshot", Trigger, timeout=START)
    assert answer.success, answer.message
    return json.loads(answer.message)


def stop_ok(proc: subprocess.Popen) -> str:
    """Ctrl-C the process; it must exit 0. Returns its stderr."""
    code = Processes.stop(proc)
    err = proc.stderr.read()
    assert code == 0, err[-2000:]
    return err


def planner_args(*extra: str) -> list[str]:
    return ["planner_node", "--ros-args", "-p", "ranker:=all", "-p", "backend:=local", "-p", "workers:=1",
            "-p", "snapshot_timeout:=5.0", *extra]


def final_plan(probe: Probe, timeout: float) -> dict:
    return wait_for(lambda: next((p for p in reversed(plans(probe)) if p["state"] in ("done", "failed", "cancelled")), None),
                    timeout, message="the plan's end")


def test_planner_plans_from_a_snapshot_and_executes_with_the_predicted_reward(processes, probe):
    # Quarter real time: 67 ms per tick for each command to reach the sim, on a busy 2-core machine (at half real
    # time, beside a CI run, late set-points cost a four-quarter gait up to 11 cm of its 16).
    processes.snake("sim_node", "--ros-args", "-p", "real_time_factor:=0.25")
    processes.snake("executor_node")
    # Tiered, one tier of 4 over the four sidewinding quarters: on the hinge reward and the physics as configured
    # (issue 31) a shallower tier over these and the head turns settles on head turns (y_min 0.0), and a greedy
    # step never starts a gait (the first quarter-period lowers y_min). Unpruned (340 simulations): from
    # snapshots of the resting snake taken at six sim times it finds 0.26-0.28 m; pruned, 28-76 simulations and
    # 0.02-0.29 m (the snake at rest differs by ~1e-12 m from one snapshot to the next, enough to change which
    # branches are pruned: a run of this test beside a collection found -0.01 m).
    planner = processes.snake(*planner_args("-p", "search:=tiered", "-p", "depth:=4", "-p", "tier:=4",
                                            "-p", "candidates:=[15,16,17,18]", "-p", "prune:=false"))
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    from diagnostic_msgs.msg import DiagnosticArray
    probe.subscribe("/diagnostics", DiagnosticArray, graph_names.QOS["/diagnostics"])

    def late_commands() -> int:
        """The count of late commands sim_node reported so far (the same /diagnostics `snake traverse` reads)."""
        return max([int(kv.value) for m in probe.received("/diagnostics") for s in m.status
                    if s.name == graph_names.SIM_DIAGNOSTIC_NAME for kv in s.values if kv.key == "late_commands"],
                   default=0)
    first = probe.call("planner/plan", Trigger, timeout=START)
    assert first.success, first.message
    again = probe.call("planner/plan", Trigger)
    assert not again.success and "already planning" in again.message
    plan = final_plan(probe, 120)
    assert plan["state"] == "done", plan["reason"]
    assert len(plan["actions"]) == len(plan["executed"]) == 4 and set(plan["actions"]) <= {15, 16, 17, 18}
    predicted, executed = plan["predicted"][-1], plan["executed"][-1]
    assert predicted["y_min"] > 0.1                                  # the search found a way toward +y
    assert plan["final"]["executed_reward"] == executed["reward"] and plan["final"]["predicted_reward"] == predicted["reward"]
    # The sim is paused from the snapshot to the first action and the actions run back to back: the executed run
    # is the searched one, exactly, unless a command reached the sim late (a loaded machine). Then sidewinding
    # amplifies the missed ticks (four gait quarters beside a CI run: 2.1 cm of 16 once, 14 cm once), and
    # sim_node must have counted it: a divergence without a count is the failure.
    late_first = late_commands()
    if late_first == 0:
        assert executed["y_min"] == pytest.approx(predicted["y_min"], abs=0.05), (executed, predicted)
        assert executed["y_min"] > 0.1                               # it moved toward +y
        assert plan["final"]["relative_error"] < 0.25
    else:
        print(f"{late_first} late command(s) counted: executed y_min {executed['y_min']:.3f} m of the predicted "
              f"{predicted['y_min']:.3f} m")
    # (the status "done" follows the plan's last message on its own topic: under load it can come a little later)
    wait_for(lambda: {"snapshot", "searching", "executing", "done"}
             <= {json.loads(m.data)["state"] for m in probe.received("planner_status")}, 10,
             message="the planner's status through snapshot, searching, executing and done")

    # Receding horizon, set at run time: one search per tier (of 1: per action) from a fresh snapshot, from where
    # it got.
    # (tier first: each parameter is checked with the others as they are, and a depth below the tier is refused)
    second = _set_and_plan(probe, "the receding-horizon plan", receding_horizon=True, tier=1, depth=2)
    assert second["state"] == "done" and second["replans"] == 1 and len(second["executed"]) == 2
    if late_commands() == late_first:   # (no command of this plan late: see the first plan)
        assert second["executed"][0]["y_min"] > executed["y_min"] - 0.05   # it started where the first plan ended
        assert second["final"]["relative_error"] < 0.1

    # commit_actions 1: a tier of 2 searched (4 + 16 simulations), only its first action run, then the last
    # action searched alone (4) from the new snapshot
    third = _set_and_plan(probe, "the plan committing one action a round", commit_actions=1, tier=2)
    # (without commit_actions a tier of 2 at depth 2 is one round: replans 0)
    assert third["state"] == "done" and third["replans"] == 1 and len(third["executed"]) == 2, third
    assert third["evaluations"] == 4 + 16 + 4, third   # (unpruned)
    stop_ok(planner)


def _set_and_plan(probe, message: str, **values: bool | int) -> dict:
    """Set planner_node's parameters at run time (in the order given; bools and integers), then one plan: its
    final record (done or failed)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    def value(v: bool | int) -> ParameterValue:
        if isinstance(v, bool):
            return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    request = SetParameters.Request(parameters=[Parameter(name=k, value=value(v)) for k, v in values.items()])
    answer = probe.call("planner_node/set_parameters", SetParameters, request=request)
    assert all(r.successful for r in answer.results), [r.reason for r in answer.results]
    n = len(plans(probe))
    assert probe.call("planner/plan", Trigger).success
    return wait_for(lambda: next((p for p in plans(probe)[n:] if p["state"] in ("done", "failed")), None), 60,
                    message=message)


@pytest.mark.reliability("services: planner", "cancel within 1 s; plan while planning refused; clear errors")
def test_cancel_stops_the_search_within_a_second_and_errors_are_clear(processes, probe):
    probe.subscribe("plan", String, graph_names.QOS["plan"])
    probe.subscribe("planner_status", String, graph_names.QOS["planner_status"])
    # snapshot_timeout 3 s: a quick failure without a simulator, and room for each sim/pause attempt of plan 2 on a
    # loaded machine (with 1 s, run 2 of 5 beside a validation run never reached `searching` in 60 s)
    planner = processes.snake(*planner_args("-p", "search:=exhaustive", "-p", "depth:=3", "-p", "snapshot_timeout:=3.0"))
    # No simulator: a clear failure, and the node stays up.
    assert probe.call("planner/plan", Trigger, timeout=START).success
    failed = final_plan(probe, 30)
    # the first service the plan needs (sim/pause, then sim/snapshot) is named, with what to check
    assert failed["state"] == "failed" and "sim/pause" in failed["reason"] and "is sim_node running?" in failed["reason"], failed["reason"]
    wait_for(lambda: "nothing to cancel" in probe.call("planner/cancel", Trigger).message, 5, message="planner idle")

    processes.snake("sim_node")
    snapshot(probe)
    n = len(plans(probe))
    assert probe.call("planner/plan", Trigger).success          # exhaustive depth 3: 44,135 simulations
    def plan_2(state):
        return [p for p in (json.loads(m.data) for m in probe.received("planner_status"))
                if p["state"] == state and p["plan_id"] == 2]
    wait_for(lambda: plan_2("searching") or plan_2("failed"), 60, message="plan 2 searching")
    assert not plan_2("failed"), plan_2("failed")[0]["reason"]   # (the reason, when the plan could not start)
    time.sleep(1.0)   # well into the tree
    # The goal is 1 s (met on a quiet machine). A running work unit stops at its next node, up to 35 simulations
    # away: on a loaded machine (run 2 of 5, beside a CPU burner: no `cancelled` in 5 s) the bound is 1.5 x that
    # node's time at the search's own pace in this run, measured from its progress (1 s at least).
    searching = [(t, p["progress"]["evaluations"]) for t, p in ((t, json.loads(m.data)) for t, m in probe.timed("planner_status"))
                 if p["state"] == "searching" and p["plan_id"] == 2 and "progress" in p]
    (t_a, e_a), (t_b, e_b) = searching[0], searching[-1]
    per_simulation = (t_b - t_a) / max(e_b - e_a, 1)
    bound = max(1.0, 1.5 * 35 * per_simulation)
    t0 = time.monotonic()
    assert probe.call("planner/cancel", Trigger).success
    cancelled = wait_for(lambda: next((p for p in plans(probe)[n:] if p["state"] == "cancelled"), None),
                         max(5.0, 2 * bound), message="cancelled")
    elapsed = time.monotonic() - t0
    assert elapsed < bound and cancelled["executed"] == [], (elapsed, bound, per_simulation, e_b - e_a)
    stop_ok(planner)
