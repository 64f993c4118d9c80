"""The receding-horizon driver (snake_planner_node.core.receding) without DDS: a fake robot built on the fake
world of test_search.py (the state is the action path) whose snapshots are search roots at the robot's
current path. Rounds, the shrinking last round, the previous action handed to each round's ranker, cancel,
failed executions, and the plan record's JSON (schema `plan`). The in-process traversal on the real
simulator has the same round structure as the driver on the fake world."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import snake_msgs_json
from snake_planner_node.core.plan_record import Plan
from snake_planner_node.core.receding import EXECUTED, PlanCancelled, PlanFailed, drive, round_settings
from snake_planner_node.core.search import Planner, SearchSettings
from test_search import FakeWorld, fake_reward


class SnapshotRoot:
    """A search root at `path` (a world factory with n_actions): its worlds start where the robot was.
    `prune(relative_path)` applies to the paths below this root."""

    def __init__(self, n_actions: int, path: tuple[int, ...], log: list, prune=None):
        self.n_actions, self.path, self.log, self.prune = n_actions, path, log, prune

    def __call__(self) -> FakeWorld:
        rule = None if self.prune is None else (lambda p: self.prune(p[len(self.path):]))
        world = FakeWorld(self.log, prune=rule)
        world.path = self.path
        return world


class FakeRobot:
    """The driver's world (RecedingWorld) on a FakeWorld robot, searched by an inline Planner. Records the
    settings of every search; `fail_after` executed actions it raises PlanFailed (an executor's rejection);
    `prunes[k]` is the pruning rule of round k's search."""

    def __init__(self, n_actions: int = 4, fail_after: int | None = None, prunes: dict | None = None):
        self.n_actions, self.fail_after, self.prunes = n_actions, fail_after, prunes or {}
        self.robot = FakeWorld([])
        self.searched: list[tuple[tuple[int, ...], SearchSettings]] = []
        self.results: list = []
        self.roots: list[SnapshotRoot] = []   # kept alive: the inline backend keys a factory by its id()
        self.planner = Planner("inline")

    def take_snapshot(self) -> SnapshotRoot:
        self.roots.append(SnapshotRoot(self.n_actions, self.robot.path, [], self.prunes.get(len(self.roots))))
        return self.roots[-1]

    def search(self, root, settings, tier_offset, cancel):
        assert tier_offset == len(root.path)
        self.searched.append((root.path, settings))
        self.results.append(self.planner.plan(root, settings, cancel=cancel))
        return self.results[-1]

    def action_name(self, action_id: int) -> str:
        return f"a{action_id}"

    def execute(self, actions, on_done, cancel):
        for action in actions:
            if self.fail_after is not None and len(self.robot.path) >= self.fail_after:
                raise PlanFailed(f"action {action} rejected by the executor: queue full")
            on_done(self.robot.run_action(action))


def search_settings(n_actions: int, **overrides) -> SearchSettings:
    """The settings of a plan over `n_actions` actions searched in this process (the one place the tests
    make them: no pruning unless asked)."""
    return SearchSettings.from_config(n_actions=n_actions, backend="inline", **{"prune": False, **overrides})


def run_driver(robot: FakeRobot, receding: bool = True, cancel=None, progress=None, pipeline_tolerance_m=None,
               commit_actions=None, **overrides) -> Plan:
    settings = search_settings(robot.n_actions, **overrides)
    plan = Plan.new(7, settings, receding)
    with robot.planner:
        return drive(plan, robot, settings, receding, cancel=cancel, progress=progress,
                     pipeline_tolerance_m=pipeline_tolerance_m, commit_actions=commit_actions)


def rounds(plan: Plan) -> list[tuple[int, int, int, int | None]]:
    """(start, depth, tier, previous action) of each round: the round structure."""
    return [(r.start, r.settings.depth, r.settings.tier, r.settings.previous_action) for r in plan.rounds]


def test_rounds_of_one_tier_each_from_the_robots_state_with_the_previous_action():
    robot = FakeRobot()
    plan = run_driver(robot, search="tiered", depth=6, tier=2)
    assert plan.state == "done" and plan.reason == ""
    a = plan.actions
    assert rounds(plan) == [(0, 2, 2, None), (2, 2, 2, a[1]), (4, 2, 2, a[3])]
    assert [root for root, _ in robot.searched] == [(), tuple(a[:2]), tuple(a[:4])]   # each from where the robot got
    assert robot.robot.path == tuple(a)
    assert [e.metrics.reward for e in plan.executed] == [fake_reward(tuple(a[:i])) for i in range(1, 7)]
    # each round's best pair below its root (the fake world is exact: predicted == executed)
    for r in plan.rounds:
        prefix = tuple(a[:r.start])
        best = max(((x, y) for x in range(4) for y in range(4)),
                   key=lambda p: (fake_reward(prefix + p), [-v for v in p]))
        assert r.actions == best
    data = plan.to_dict()
    assert data["replans"] == 2 and data["evaluations"] == 3 * (4 + 16) and data["names"] == [f"a{x}" for x in a]
    assert data["final"]["relative_error"] == 0.0
    snake_msgs_json.encode(data, "plan")   # validates against the schema (raises PayloadError otherwise)


def test_greedy_receding_replans_after_every_action_and_open_loop_searches_once():
    robot = FakeRobot()
    plan = run_driver(robot, search="greedy", depth=3)
    assert [r[:3] for r in rounds(plan)] == [(0, 1, 1), (1, 1, 1), (2, 1, 1)] and plan.replans == 2
    robot = FakeRobot()
    plan = run_driver(robot, receding=False, search="tiered", depth=4, tier=2)
    assert rounds(plan) == [(0, 4, 2, None)] and plan.state == "done" and len(plan.executed) == 4


def test_a_short_round_counts_as_a_whole_round_so_the_plan_has_the_rounds_its_bound_counts():
    # Round 0's third level is pruned: it returns 2 actions. As a short tier in the search's own tier loop it
    # still counts as its 3 steps: round 1 searches the last tier (3) from step 2, and there is no third round
    # (the printed bound counts depth / tier = 2 searches; the plan has 5 actions, and says why).
    from snake_planner_node.core.receding import plan_simulation_bound, searches_at_most
    robot = FakeRobot(prunes={0: lambda rel: "backtrack" if len(rel) == 3 else None})
    plan = run_driver(robot, search="beam", depth=6, tier=3, beam=2, prune=True)
    assert plan.state == "done" and len(plan.executed) == 5
    assert "ended early" in plan.reason and "5 of 6 actions" in plan.reason
    assert [r[:3] for r in rounds(plan)] == [(0, 3, 3), (2, 3, 3)]
    assert plan.rounds[0].stopped and len(plan.rounds[0].actions) == 2
    settings = search_settings(4, search="beam", depth=6, tier=3, beam=2, prune=True)
    assert len(robot.searched) == searches_at_most(settings, True) == 2
    assert sum(r.evaluations for r in robot.results) <= plan_simulation_bound(settings, True)
    # committing 2 a round: a round whose search found 1 action still counts as 2 (rounds from 0, 1, 3, 5 would
    # be 4 searches; the bound counts 3)
    robot = FakeRobot(prunes={0: lambda rel: "backtrack" if len(rel) == 2 else None})
    plan = run_driver(robot, search="beam", depth=6, tier=3, beam=2, prune=True, commit_actions=2)
    assert [r[0] for r in rounds(plan)] == [0, 1, 3] and len(plan.executed) == 5
    assert len(robot.searched) == searches_at_most(settings, True, commit_actions=2) == 3
    # open loop: the short search is the whole plan, said so (its second tier, whose first level is pruned
    # everywhere, ends it: coiled, a rule the backtrack fallback keeps)
    robot = FakeRobot(prunes={0: lambda rel: "coiled" if len(rel) == 3 else None})
    plan = run_driver(robot, receding=False, search="beam", depth=6, tier=3, beam=2, prune=True)
    assert plan.state == "done" and len(plan.executed) == 2 and "ended early" in plan.reason


def test_the_round_rule_per_search():
    def rule(receding, executed, previous, **overrides):
        return round_settings(search_settings(35, **{"depth": 6, "tier": 3, "beam": 5, **overrides}), receding,
                              executed, previous)
    assert rule(True, 0, None, search="greedy").depth == 1
    exhaustive = rule(True, 1, 4, search="exhaustive", depth=2)
    assert (exhaustive.depth, exhaustive.tier, exhaustive.previous_action) == (1, 1, 4)
    last = rule(True, 4, 9, search="beam")
    assert (last.depth, last.tier, last.previous_action) == (2, 2, 9)
    # (a valid search: SearchSettings checks itself on construction)
    assert rule(False, 0, None, search="beam").depth == 6


def test_cancel_between_rounds_within_a_round_and_during_a_search():
    cancel = threading.Event()

    def stop_after(n):
        def progress(plan, event):
            if event == EXECUTED and len(plan.executed) == n:
                cancel.set()
        return progress
    plan = run_driver(FakeRobot(), cancel=cancel, progress=stop_after(2), search="tiered", depth=6, tier=2)
    assert plan.state == "cancelled" and plan.reason == "cancelled" and len(plan.executed) == 2 and len(plan.rounds) == 1

    class CheckingRobot(FakeRobot):   # checks the event between actions, as the in-process robot does
        def execute(self, actions, on_done, cancel):
            for action in actions:
                if cancel.is_set():
                    raise PlanCancelled()
                on_done(self.robot.run_action(action))
    cancel = threading.Event()
    plan = run_driver(CheckingRobot(), cancel=cancel, progress=stop_after(3), search="tiered", depth=6, tier=2)
    assert plan.state == "cancelled" and len(plan.executed) == 3 and plan.to_dict()["actions"][:3] == plan.actions[:3]

    cancel = threading.Event()

    class CancelledInSearch(FakeRobot):
        def search(self, root, settings, tier_offset, cancel):
            if tier_offset == 2:
                cancel.set()   # the search sees it at once
            return super().search(root, settings, tier_offset, cancel)
    plan = run_driver(CancelledInSearch(), cancel=cancel, search="tiered", depth=6, tier=2)
    assert plan.state == "cancelled" and len(plan.rounds) == 1 and len(plan.executed) == 2   # no half search kept
    snake_msgs_json.encode(plan.to_dict(), "plan")


def test_a_failed_execution_ends_the_plan_failed_with_the_reason():
    robot = FakeRobot(fail_after=3)
    plan = run_driver(robot, search="tiered", depth=6, tier=2)
    assert plan.state == "failed" and plan.reason == f"action {plan.actions[3]} rejected by the executor: queue full"
    assert len(plan.executed) == 3 and len(plan.rounds) == 2
    data = plan.to_dict()
    assert data["state"] == "failed" and len(data["executed"]) == 3 and len(data["predicted"]) == 4
    snake_msgs_json.encode(data, "plan")


def test_a_first_search_that_finds_nothing_fails_and_a_later_one_ends_the_plan():
    # (coiled: a rule the backtrack fallback keeps; a search pruned everywhere as backtracking is searched again)
    plan = run_driver(FakeRobot(prunes={0: lambda rel: "coiled"}), search="greedy", depth=3, prune=True)
    assert plan.state == "failed" and "found no action" in plan.reason and plan.executed == []
    plan = run_driver(FakeRobot(prunes={1: lambda rel: "coiled"}), search="greedy", depth=3, prune=True)
    assert plan.state == "done" and len(plan.executed) == 1 and "from step 1 found no action" in plan.reason


def test_a_round_searched_again_without_the_backtrack_rule_is_in_the_plan_record_and_the_summary():
    """A round whose every first action slides back: its search falls back, and the plan, its JSON and the
    traversal's summary say so (they said nothing before: only `snake plan` did)."""
    from snake_planner_node.core.traverse import summarize
    plan = run_driver(FakeRobot(prunes={1: lambda rel: "backtrack" if len(rel) == 1 else None}),
                      search="greedy", depth=3, prune=True)
    assert plan.state == "done" and len(plan.executed) == 3
    assert [r.fallback_tiers for r in plan.rounds] == [0, 1, 0] and plan.fallback_tiers == 1
    data = snake_msgs_json.decode(snake_msgs_json.encode(plan.to_dict(), "plan"), "plan")
    assert data["fallback_tiers"] == 1 and data["widened_tiers"] == 0
    summary = summarize(data, "flat", 0, 0.0, 1.0, None, [], "in process")
    assert summary["fallback_tiers"] == 1 and summary["widened_tiers"] == 0
    off = run_driver(FakeRobot(prunes={1: lambda rel: "backtrack" if len(rel) == 1 else None}),
                     search="greedy", depth=3, prune=True, backtrack_fallback=False)
    assert len(off.executed) == 1 and off.fallback_tiers == 0 and "found no action" in off.reason


def dict_record(plan_id, settings, receding, results, executed):
    """The plan record as planner_node built it before the typed record (new_plan / add_round /
    final_fidelity on a dict, copied from commit df27de7): the JSON contract to keep."""
    plan = {"schema": "snake_atomic/plan@1", "plan_id": plan_id, "state": "planned", "reason": "", "actions": [],
            "names": [], "predicted": [], "executed": [], "evaluations": 0, "pruned": {},
            "widened_tiers": 0, "fallback_tiers": 0,   # (added since: the tiers widened or searched again)
            "search_wall_time_s": 0.0, "replans": 0, "settings": {**settings.to_dict(), "receding_horizon": receding}}
    for result in results:
        if plan["actions"]:
            plan["replans"] += 1
        plan["actions"] += result.actions
        plan["names"] += [f"a{a}" for a in result.actions]
        plan["predicted"] += [{k: float(v) for k, v in step.items()} for step in result.steps]
        plan["evaluations"] += result.evaluations
        for reason, count in result.pruned.items():
            plan["pruned"][reason] = plan["pruned"].get(reason, 0) + count
        plan["widened_tiers"] += result.widened_tiers
        plan["fallback_tiers"] += result.fallback_tiers
        plan["search_wall_time_s"] += result.wall_time_s
    plan["executed"] = executed
    if executed:
        p, e = plan["predicted"][len(executed) - 1]["reward"], executed[-1]["reward"]
        plan["final"] = {"predicted_reward": p, "executed_reward": e, "relative_error": abs(e - p) / max(abs(p), 1e-9)}
    return plan


@pytest.mark.parametrize("fail_after", [None, 4])
def test_the_plan_json_is_what_the_dict_record_was(fail_after):
    """to_dict() is the /snake/plan payload of before, key for key and in the same order."""
    robot = FakeRobot(fail_after=fail_after, prunes={0: lambda rel: "backtrack" if len(rel) == 3 else None})
    plan = run_driver(robot, search="beam", depth=6, tier=3, beam=2, prune=True)
    data = plan.to_dict()
    settings = search_settings(robot.n_actions, search="beam", depth=6, tier=3, beam=2, prune=True)
    expected = dict_record(7, settings, True, robot.results, [e.metrics.to_dict() for e in plan.executed])
    expected["state"], expected["reason"] = plan.state, plan.reason
    assert data == expected and list(data) == list(expected)
    assert data["pruned"]["backtrack"] > 0 and (data["state"] == "done") == (fail_after is None)
    snake_msgs_json.encode(data, "plan")
    assert "final" not in Plan.new(1, search_settings(4), False).to_dict()
    with pytest.raises(ValueError, match="unknown plan state"):
        plan.end("finished")


@pytest.mark.parametrize("overrides", [dict(search="tiered", depth=4, tier=2), dict(search="greedy", depth=2),
                                       dict(search="beam", depth=4, tier=2, beam=2)])
def test_the_in_process_traversal_has_the_drivers_round_structure(overrides):
    """traverse --no-ros on the real simulator: the same rounds as the driver on the fake world (the
    per-round rule is the driver's only), and a plan record that validates."""
    from snake_sim_node.core.spec import WorldSpec
    from snake_planner_node.core.traverse import traverse_in_process

    spec = WorldSpec.load("flat", 0)
    candidates = (3, 4, 15)
    settings = search_settings(len(spec.actions), candidates=candidates, **overrides)
    with Planner("inline") as planner:
        real, recording = traverse_in_process(spec, settings, planner, receding=True)
    fake = run_driver(FakeRobot(n_actions=len(spec.actions)), candidates=candidates, **overrides)
    assert real.state == fake.state == "done"
    assert [r[:3] for r in rounds(real)] == [r[:3] for r in rounds(fake)]
    assert [r.settings.previous_action for r in real.rounds] == [None] + [real.actions[r.start - 1] for r in real.rounds[1:]]
    assert set(real.actions) <= set(candidates) and len(recording.times) > 2
    snake_msgs_json.encode(real.to_dict(), "plan")


# --- plan while moving (drive's pipeline_tolerance_m) ---------------------------------------------------
class PredictingRobot(FakeRobot):
    """A FakeRobot that predicts (receding.PredictingWorld): the model says the bodies move 1 m per action
    along x; the robot moves 1 m plus `slips[k]` in round k (an error of exactly slips[k] at its end). Every
    execution and search is timed (`timeline`), and each is slowed (`execute_s` per action, `search_s`)."""

    def __init__(self, slips: list[float], execute_s: float = 0.0, search_s: float = 0.0, **kwargs):
        super().__init__(**kwargs)
        self.slips, self.execute_s, self.search_s = slips, execute_s, search_s
        self.x, self.round = 0.0, 0
        self.timeline: list[tuple[str, float, float]] = []
        self.predicted_roots: set[int] = set()

    def take_snapshot(self):
        root = super().take_snapshot()
        root.x = self.x
        return root

    def predict(self, root, actions):
        ahead = SnapshotRoot(self.n_actions, root.path + tuple(actions), [])
        ahead.x = root.x + len(actions)
        self.roots.append(ahead)
        self.predicted_roots.add(id(ahead))
        return ahead, self.positions(ahead)

    def positions(self, root):
        return np.array([[root.x, 0.0, 0.0], [root.x - 0.1, 0.0, 0.0]])

    def search(self, root, settings, tier_offset, cancel):
        began = time.monotonic()
        time.sleep(self.search_s)
        result = super().search(root, settings, tier_offset, cancel)
        self.timeline.append(("predicted" if id(root) in self.predicted_roots else "measured", began, time.monotonic()))
        return result

    def execute(self, actions, on_done, cancel):
        began = time.monotonic()
        for action in actions:
            time.sleep(self.execute_s)
            on_done(self.robot.run_action(action))
        self.x += len(actions) + self.slips[self.round]
        self.round += 1
        self.timeline.append(("execute", began, time.monotonic()))


def test_plan_while_moving_replans_exactly_when_the_measurement_leaves_the_tolerance():
    slips = [0.0, 0.004, 0.02, 0.0099, 0.5, 0.0]     # round ends off by these (m); tolerance 0.01 m
    robot = PredictingRobot(slips)
    plan = run_driver(robot, search="tiered", depth=12, tier=2, pipeline_tolerance_m=0.01)
    assert plan.state == "done" and len(plan.executed) == 12 and len(plan.rounds) == 6
    assert plan.errors_m == pytest.approx(slips)
    # round k+1 is the pre-planned one unless round k ended beyond the tolerance: after rounds 2 and 4 (0.02, 0.5 m)
    assert plan.replanned == 2 and plan.reused == 3
    sources = [kind for kind, _, _ in robot.timeline if kind != "execute"]
    # the first search from the measurement; each next one from the prediction, while the round runs; a round
    # that ended off is searched again from the measurement
    assert sources == ["measured", "predicted", "predicted", "predicted", "measured", "predicted", "predicted",
                       "measured"]   # (the last round has no next one to plan ahead)
    data = plan.to_dict()
    snake_msgs_json.encode(data, "plan")
    assert data["prediction"]["worst_error_m"] == pytest.approx(0.5) and data["prediction"]["final_error_m"] == 0.0
    assert data["prediction"]["reused"] == 3 and data["prediction"]["replanned"] == 2
    assert [r["start"] for r in data["prediction"]["rounds"]] == [0, 2, 4, 6, 8, 10]
    assert plan.actions == list(robot.robot.path)   # what ran is what the plan says


def test_planning_while_moving_overlaps_the_search_with_the_round_and_cuts_the_idle_time():
    def idle(pipelined: bool) -> tuple[float, PredictingRobot, Plan]:
        robot = PredictingRobot([0.0] * 3, execute_s=0.15, search_s=0.25)
        plan = run_driver(robot, search="tiered", depth=6, tier=2,
                          pipeline_tolerance_m=0.01 if pipelined else None)
        assert plan.state == "done" and len(plan.idle_s) == 2
        return sum(plan.idle_s), robot, plan
    waiting, _, sequential = idle(False)
    moving, robot, pipelined = idle(True)
    assert not sequential.pipelined and pipelined.pipelined and pipelined.reused == 2
    assert waiting >= 2 * 0.25                     # each round waited for its search
    assert moving < waiting / 3, (moving, waiting)  # the search ran during the round before
    executes = [(b, e) for kind, b, e in robot.timeline if kind == "execute"]
    ahead = [(b, e) for kind, b, e in robot.timeline if kind == "predicted"]
    for (ex_begin, ex_end), (search_begin, _) in zip(executes, ahead):
        assert ex_begin <= search_begin < ex_end   # round k+1's search started while round k ran


def test_committing_fewer_actions_searches_a_whole_tier_each_round_and_runs_only_its_first_k():
    """commit_actions k (model predictive control): each round searches a whole tier from the measured state
    and runs its first k actions; the next round starts from where the robot got. The bound's count of searches
    is the rounds there are, and open loop ignores it (one search of the whole depth)."""
    from snake_planner_node.core.receding import plan_simulation_bound, searches_at_most
    from snake_planner_node.core.search.planner import settings_bound
    robot = FakeRobot()
    plan = run_driver(robot, search="tiered", depth=6, tier=3, commit_actions=2)
    assert plan.state == "done" and len(plan.executed) == 6
    a = plan.actions
    # rounds: from 0, 2 and 4; each searches a tier of 3 (the last shrinks to the 2 actions left), runs 2
    assert rounds(plan) == [(0, 3, 3, None), (2, 3, 3, a[1]), (4, 2, 2, a[3])]
    assert [root for root, _ in robot.searched] == [(), tuple(a[:2]), tuple(a[:4])]
    assert [len(r.actions) for r in plan.rounds] == [2, 2, 2] and robot.robot.path == tuple(a)
    for r, result in zip(plan.rounds, robot.results):   # the round's actions: the first k of its search's
        assert list(r.actions) == result.actions[:2]
    settings = search_settings(4, search="tiered", depth=6, tier=3)
    assert searches_at_most(settings, True, commit_actions=1) == 6 and searches_at_most(settings, True) == 2
    assert searches_at_most(settings, True, pipelined=True, commit_actions=2) == 5
    assert searches_at_most(settings, False, commit_actions=1) == 1
    assert plan_simulation_bound(settings, True, commit_actions=1) == 6 * settings_bound(settings.limited_to(3))
    with pytest.raises(ValueError, match="commit_actions must be an integer >= 1"):
        run_driver(FakeRobot(), search="tiered", depth=4, tier=2, commit_actions=0)


def test_committing_one_action_while_moving_preplans_from_the_predicted_end_of_that_action():
    robot = PredictingRobot([0.0, 0.5, 0.0, 0.0])
    plan = run_driver(robot, search="tiered", depth=4, tier=2, pipeline_tolerance_m=0.01, commit_actions=1)
    assert plan.state == "done" and [len(r.actions) for r in plan.rounds] == [1, 1, 1, 1]
    assert plan.errors_m == pytest.approx([0.0, 0.5, 0.0, 0.0]) and plan.reused == 2 and plan.replanned == 1


def test_a_world_that_cannot_predict_is_driven_as_before_even_when_asked_to_pipeline():
    plan = run_driver(FakeRobot(), search="tiered", depth=4, tier=2, pipeline_tolerance_m=0.01)
    assert plan.state == "done" and not plan.pipelined and plan.errors_m == [] and "prediction" not in plan.to_dict()


def test_a_final_measurement_that_fails_leaves_the_plan_done_with_its_last_error_unmeasured():
    class LastSnapshotFails(PredictingRobot):
        def take_snapshot(self):
            if len(self.robot.path) == 4:
                raise PlanFailed("sim/snapshot did not answer")
            return super().take_snapshot()
    plan = run_driver(LastSnapshotFails([0.0, 0.003]), search="tiered", depth=4, tier=2)
    assert plan.state == "done" and len(plan.executed) == 4 and plan.errors_m == [0.0, None]
    assert plan.to_dict()["prediction"]["final_error_m"] is None and plan.to_dict()["prediction"]["worst_error_m"] == 0.0
