"""The plan record (snake_msgs_json schema `plan`): what was planned, predicted and executed, built the
same way by planner_node and by the in-process traversal."""
from __future__ import annotations

from typing import Any

from snake_planner_node.core.search import SearchSettings

PLAN_SCHEMA = "snake_atomic/plan@1"


def new_plan(plan_id: int, settings: SearchSettings, receding: bool) -> dict[str, Any]:
    """An empty plan record (snake_msgs_json schema `plan`), as planner_node publishes it."""
    return {"schema": PLAN_SCHEMA, "plan_id": plan_id, "state": "planned", "reason": "", "actions": [],
            "names": [], "predicted": [], "executed": [], "evaluations": 0, "pruned": {},
            "search_wall_time_s": 0.0, "replans": 0,
            "settings": {**settings.to_dict(), "receding_horizon": receding}}


def last_executed_action(plan: dict[str, Any]) -> int | None:
    """The id of the last executed action of a plan record (None before the first): a round's root was
    reached by it, and a ranker with the extended features needs it."""
    done = len(plan["executed"])
    return int(plan["actions"][done - 1]) if done and len(plan["actions"]) >= done else None


def add_round(plan: dict[str, Any], result: Any, names: list[str]) -> None:
    """Append one search's plan (`result`: a SearchResult; `names` of its actions) to the plan record."""
    if plan["actions"]:
        plan["replans"] += 1
    plan["actions"] += result.actions
    plan["names"] += names
    plan["predicted"] += [{k: float(v) for k, v in step.items()} for step in result.steps]
    plan["evaluations"] += result.evaluations
    for reason, count in result.pruned.items():
        plan["pruned"][reason] = plan["pruned"].get(reason, 0) + count
    plan["search_wall_time_s"] += result.wall_time_s


def final_fidelity(plan: dict[str, Any]) -> None:
    """plan['final']: predicted vs executed reward after the last executed action (as planner_node does)."""
    executed, predicted = plan["executed"], plan["predicted"]
    if executed:
        p, e = predicted[len(executed) - 1]["reward"], executed[-1]["reward"]
        plan["final"] = {"predicted_reward": p, "executed_reward": e,
                         "relative_error": abs(e - p) / max(abs(p), 1e-9)}
