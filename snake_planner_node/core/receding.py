"""The receding-horizon driver, the one loop that turns searches into an executed plan: take a snapshot
of the robot's world, search a round from it, execute the round's actions on the robot, take a fresh
snapshot, search again, until the plan's depth is executed (open loop: one search of the whole depth).

The world is injected (`RecedingWorld`): planner_node gives it the simulator-clone service and the executor
topics, `snake traverse --no-ros` an in-process World. The per-round rule lives only here (`round_settings`):
a round searches one tier (greedy: one action; exhaustive and gait: the whole depth), the last round
shrinks to the actions still to go, and each round's ranker is told the action that led to its root."""
from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.plan_record import Plan, Round
from snake_planner_node.core.search import SearchResult, SearchSettings
from snake_planner_node.core.search.planner import BOUND_CAP, settings_bound


class PlanFailed(Exception):
    """The plan cannot go on (no simulator, bad settings, an action rejected...): one clear reason."""


class PlanCancelled(PlanFailed):
    """The plan was cancelled (the cancel event is set) while a step of it was waiting or searching."""

    def __init__(self, message: str = "cancelled") -> None:
        super().__init__(message)


class RecedingWorld(Protocol):
    """The robot and its simulator clone as the driver sees them."""

    def take_snapshot(self) -> Any:
        """The root state of a round: what `search` starts from (a snapshot dict, a WorldSpec, a factory)."""

    def search(self, root: Any, settings: SearchSettings, tier_offset: int, cancel: threading.Event) -> SearchResult:
        """One search from `root`; `tier_offset` = actions executed before it (for progress reports)."""

    def action_name(self, action_id: int) -> str:
        """The name of an action of the current root's action set."""

    def execute(self, actions: Sequence[int], on_done: Callable[[Metrics], None], cancel: threading.Event) -> None:
        """Run `actions` on the robot in order, calling `on_done` with each one's measured metrics as it ends;
        PlanFailed (PlanCancelled) when they cannot all run."""


# event names of the driver's progress callback
ROUND, EXECUTING, EXECUTED = "round", "executing", "executed"
Progress = Callable[[Plan, str], None]


def round_settings(settings: SearchSettings, receding: bool, executed: int,
                   previous_action: int | None) -> SearchSettings:
    """The settings of the round that starts after `executed` actions of a plan of `settings` (the per-round
    rule): receding horizon = one resolved tier (greedy 1; exhaustive, gait the whole depth), open loop =
    the whole depth; never more than the actions still to go (the tier shrinks with it)."""
    per_round = settings.tier if receding else settings.depth   # (settings.tier is the effective d_tier)
    return settings.limited_to(per_round).limited_to(settings.depth - executed).after(previous_action)


def executed_per_round(settings: SearchSettings, receding: bool, commit_actions: int | None = None) -> int:
    """The actions a round runs before the next search: its whole search (one tier; open loop: the depth), or
    with `commit_actions` k only the first k of it (receding horizon: a tier searched, k of it run)."""
    searched = round_settings(settings, receding, 0, None).depth
    return min(searched, commit_actions) if receding and commit_actions else searched


def searches_at_most(settings: SearchSettings, receding: bool, pipelined: bool = False,
                     commit_actions: int | None = None) -> int:
    """The most searches a plan of `settings` runs: one (open loop), one per round (receding horizon: a round
    runs executed_per_round actions, and one cut short by pruning counts as that many: drive), and planning
    while moving one more for every round after the first (pre-planned from the predicted end of the round
    before, then searched again when the measurement is beyond the tolerance)."""
    if not receding:
        return 1
    rounds = -(-settings.depth // executed_per_round(settings, True, commit_actions))
    return 2 * rounds - 1 if pipelined else rounds


def plan_simulation_bound(settings: SearchSettings, receding: bool, pipelined: bool = False,
                          commit_actions: int | None = None) -> int:
    """A true upper bound on the simulations of a whole plan of `settings` (planner.settings_bound of each
    round, times searches_at_most): a replanned round's second search included."""
    per_round = settings_bound(round_settings(settings, receding, 0, None))
    searches = searches_at_most(settings, receding, pipelined, commit_actions)
    return BOUND_CAP if per_round and searches > BOUND_CAP // per_round else min(BOUND_CAP, per_round * searches)


class PredictingWorld(RecedingWorld, Protocol):
    """A RecedingWorld that can also say where the model expects the robot after a round (the driver then
    measures every round's prediction error, and can plan the next round while this one runs)."""

    def predict(self, root: Any, actions: Sequence[int]) -> tuple[Any, np.ndarray]:
        """(the root after `actions` as the model simulates them from `root`, its body positions (n, 3))."""

    def positions(self, root: Any) -> np.ndarray:
        """The body positions (n, 3) of a root (of a measured one: what was measured)."""


def prediction_error(measured: np.ndarray, predicted: np.ndarray) -> float:
    """The largest distance (m) between a measured body and the model's prediction of it."""
    return float(np.linalg.norm(np.asarray(measured, dtype=float) - np.asarray(predicted, dtype=float), axis=1).max())


def drive(plan: Plan, world: RecedingWorld, settings: SearchSettings, receding: bool,
          cancel: threading.Event | None = None, progress: Progress | None = None,
          cancel_reason: str = "cancelled", pipeline_tolerance_m: float | None = None,
          commit_actions: int | None = None) -> Plan:
    """Plan and execute `settings.depth` actions on `world` into `plan` (changed in place and returned, with
    state done, cancelled or failed and the reason). `progress(plan, event)` is called after each round's
    search (ROUND), before its actions run (EXECUTING) and after each executed action (EXECUTED). Only
    PlanFailed is caught: any other exception propagates with the plan left as it was.

    A world that predicts (PredictingWorld) has every round's prediction error measured (plan.errors_m: a
    measurement after the round against the model's prediction from the round's measured start) and the
    robot's idle time between rounds (plan.idle_s). `pipeline_tolerance_m` (receding horizon, such a world):
    plan while moving - round k+1 is searched from the predicted end of round k while round k runs; at its
    end, a measurement within the tolerance (m, of any body) runs the pre-planned round at once (reused),
    one beyond it has the round searched again from the measurement (replanned). `commit_actions` k
    (receding horizon): a round runs only the first k actions of its search (the rest is searched again from
    the measurement after them: model predictive control, shorter rounds for a robot the model mispredicts)."""
    if commit_actions is not None and (isinstance(commit_actions, bool) or not isinstance(commit_actions, int)
                                       or commit_actions < 1):
        raise ValueError(f"commit_actions must be an integer >= 1 or None, got {commit_actions!r}")
    cancel = cancel if cancel is not None else threading.Event()
    total = settings.depth
    notify = progress or (lambda plan, event: None)
    predicting = callable(getattr(world, "predict", None)) and callable(getattr(world, "positions", None))
    pipelined = pipeline_tolerance_m is not None and receding and predicting
    plan.pipelined = pipelined
    try:
        if cancel.is_set():
            raise PlanCancelled()
        root = world.take_snapshot()
        commit = commit_actions if receding else None
        # The plan's steps counted in whole rounds: a round cut short by pruning (fewer actions than it searched
        # for) still counts its full length, as a short tier does in the search's own tier loop. So a plan has
        # at most searches_at_most() rounds, and the printed bound holds (its last actions may be missing,
        # said so in the reason).
        nominal = 0
        result, this = _search(world, settings, receding, root, cancel, 0, None, commit, nominal)
        ended_at: float | None = None   # time.monotonic() the robot finished the round before
        while True:
            start = len(plan.executed)
            plan.add_round(Round.from_result(start, this, result, [world.action_name(a) for a in result.actions]))
            plan.state = "executing"
            notify(plan, ROUND)
            if not result.actions:
                if not plan.executed:
                    raise PlanFailed(f"the search found no action ({result.stopped or 'every branch pruned'})")
                plan.reason = f"the search from step {start} found no action ({result.stopped})"
                break
            predicted = world.predict(root, result.actions) if predicting else None   # type: ignore[attr-defined]
            after = start + len(result.actions)
            nominal += min(this.depth, commit) if commit else this.depth
            more = receding and nominal < total
            notify(plan, EXECUTING)
            if ended_at is not None and predicting:
                plan.idle_s.append(time.monotonic() - ended_at)
            pending = iter(result.actions)

            def on_done(metrics: Metrics) -> None:
                plan.add_executed(next(pending), metrics)
                notify(plan, EXECUTED)
            ahead = None
            if pipelined and more:
                ahead = _search_while(world, settings, predicted[0], result.actions, after, nominal, on_done, cancel,  # type: ignore[index]
                                      commit)
            else:
                world.execute(result.actions, on_done, cancel)
            ended_at = time.monotonic()
            if not more:   # the last round (open loop: the one search, maybe stopped early by pruning)
                try:
                    _measure(world, plan, predicted)
                except PlanFailed:   # (cancelled too) the actions ran: the plan is done, its last error unmeasured
                    plan.errors_m.append(None)
                break
            if cancel.is_set():
                raise PlanCancelled()
            root = world.take_snapshot()
            error = _measure(world, plan, predicted, root)
            if ahead is not None and error is not None and error <= pipeline_tolerance_m:
                result, this = ahead
                plan.reused += 1
            else:
                if ahead is not None:
                    plan.replanned += 1
                result, this = _search(world, settings, receding, root, cancel, after, plan.last_executed_action, commit,
                                       nominal)
        plan.end("done", plan.reason or ("" if len(plan.executed) >= total
                                         else "the search ended early (deeper branches pruned: "
                                              f"{len(plan.executed)} of {total} actions)"))
    except PlanCancelled:
        plan.end("cancelled", cancel_reason)
    except PlanFailed as exc:
        plan.end("failed", str(exc))
    return plan


def _search(world: RecedingWorld, settings: SearchSettings, receding: bool, root: Any, cancel: threading.Event,
            start: int, previous: int | None, commit: int | None = None,
            nominal: int | None = None) -> tuple[SearchResult, SearchSettings]:
    """The search of the round that starts from `root` after `start` actions, the last one `previous`, its depth
    what is left after `nominal` steps (the plan's whole rounds so far; default `start`); with `commit` k, the
    result keeps the first k of the actions it found (the round runs those)."""
    this = round_settings(settings, receding, start if nominal is None else nominal, previous)
    result = world.search(root, this, start, cancel)
    if result.cancelled or cancel.is_set():
        raise PlanCancelled()
    if commit is not None and len(result.actions) > commit:
        result = dataclasses.replace(result, actions=result.actions[:commit], steps=result.steps[:commit])
    return result, this


def _search_while(world: RecedingWorld, settings: SearchSettings, predicted_root: Any, actions: Sequence[int],
                  after: int, nominal: int, on_done: Callable[[Metrics], None],
                  cancel: threading.Event, commit: int | None = None) -> tuple[SearchResult, SearchSettings]:
    """Run `actions` on the robot in a thread while the next round is searched here from `predicted_root`;
    the search's (result, settings) once both are over (the execution's PlanFailed / PlanCancelled first)."""
    failure: list[BaseException] = []

    def run() -> None:
        try:
            world.execute(actions, on_done, cancel)
        except BaseException as exc:   # handed to the driver's thread
            failure.append(exc)
    runner = threading.Thread(target=run, name="receding_execute", daemon=True)
    runner.start()
    try:
        ahead = _search(world, settings, True, predicted_root, cancel, after, int(actions[-1]), commit, nominal)
    finally:
        runner.join()
    if failure:
        raise failure[0]
    return ahead


def _measure(world: RecedingWorld, plan: Plan, predicted: tuple[Any, np.ndarray] | None,
             root: Any | None = None) -> float | None:
    """The round's prediction error against a measurement (`root`, or a new snapshot), recorded in the plan;
    None when the world does not predict."""
    if predicted is None:
        return None
    measured = root if root is not None else world.take_snapshot()
    error = prediction_error(world.positions(measured), predicted[1])   # type: ignore[attr-defined]
    plan.errors_m.append(error)
    return error
