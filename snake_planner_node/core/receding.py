"""The receding-horizon driver, the one loop that turns searches into an executed plan: take a snapshot
of the robot's world, search a round from it, execute the round's actions on the robot, take a fresh
snapshot, search again, until the plan's depth is executed (open loop: one search of the whole depth).

The world is injected (`RecedingWorld`): planner_node gives it the simulator-clone service and the executor
topics, `snake traverse --no-ros` an in-process World. The per-round rule lives only here (`round_settings`):
a round searches one tier (greedy: one action; exhaustive and gait: the whole depth), the last round
shrinks to the actions still to go, and each round's ranker is told the action that led to its root."""
from __future__ import annotations

import threading
from typing import Any, Callable, Protocol, Sequence

from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.plan_record import Plan, Round
from snake_planner_node.core.search import SearchResult, SearchSettings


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


def drive(plan: Plan, world: RecedingWorld, settings: SearchSettings, receding: bool,
          cancel: threading.Event | None = None, progress: Progress | None = None,
          cancel_reason: str = "cancelled") -> Plan:
    """Plan and execute `settings.depth` actions on `world` into `plan` (changed in place and returned, with
    state done, cancelled or failed and the reason). `progress(plan, event)` is called after each round's
    search (ROUND), before its actions run (EXECUTING) and after each executed action (EXECUTED). Only
    PlanFailed is caught: any other exception propagates with the plan left as it was."""
    cancel = cancel if cancel is not None else threading.Event()
    total = settings.depth
    notify = progress or (lambda plan, event: None)
    try:
        while len(plan.executed) < total:
            if cancel.is_set():
                raise PlanCancelled()
            root = world.take_snapshot()
            start = len(plan.executed)
            this = round_settings(settings, receding, start, plan.last_executed_action)
            result = world.search(root, this, start, cancel)
            if result.cancelled or cancel.is_set():
                raise PlanCancelled()
            plan.add_round(Round.from_result(start, this, result, [world.action_name(a) for a in result.actions]))
            plan.state = "executing"
            notify(plan, ROUND)
            if not result.actions:
                if not plan.executed:
                    raise PlanFailed(f"the search found no action ({result.stopped or 'every branch pruned'})")
                plan.reason = f"the search from step {start} found no action ({result.stopped})"
                break
            notify(plan, EXECUTING)
            pending = iter(result.actions)

            def on_done(metrics: Metrics) -> None:
                plan.add_executed(next(pending), metrics)
                notify(plan, EXECUTED)
            world.execute(result.actions, on_done, cancel)
            if not receding and len(plan.executed) < total:
                break   # the search stopped early (pruned): that is the whole plan
        plan.end("done", plan.reason or ("" if len(plan.executed) >= total
                                         else "the search ended early (deeper branches pruned)"))
    except PlanCancelled:
        plan.end("cancelled", cancel_reason)
    except PlanFailed as exc:
        plan.end("failed", str(exc))
    return plan
