"""The plan record: what a receding-horizon plan searched, predicted and executed, round by round. Built by
the driver (snake_planner_node.core.receding) for planner_node and for the in-process traversal alike;
`Plan.to_dict()` is the JSON of /snake/plan (snake_msgs_json schema `plan`), the one place that JSON is made."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from snake_sim_node.core.reward import Metrics

from snake_planner_node.core.search import SearchSettings
from snake_planner_node.core.search import SearchResult

PLAN_SCHEMA = "snake_atomic/plan@1"
PLAN_STATES = ("planned", "executing", "done", "cancelled", "failed")
ENDED_STATES = ("done", "cancelled", "failed")   # a plan in one of these has ended for good


@dataclass(frozen=True)
class Round:
    """One search of a plan: the actions it chose from the state after `start` executed actions, the clone's
    predicted metrics after each of them and what the search cost."""

    start: int
    settings: SearchSettings                  # the search's own settings (this round's depth, tier, previous action)
    actions: tuple[int, ...]
    names: tuple[str, ...]
    predicted: tuple[dict[str, float], ...]   # per action: the search's step metrics (reward, y_min, c_pairwise)
    evaluations: int
    pruned: dict[str, int]
    wall_time_s: float
    stopped: str | None = None                # why the search ended short, if it did
    widened_tiers: int = 0                    # tiers that stalled and went on to stall_root_beam first-level actions
    fallback_tiers: int = 0                   # tiers searched again without the backtrack rule (all pruned)

    @classmethod
    def from_result(cls, start: int, settings: SearchSettings, result: SearchResult, names: list[str]) -> "Round":
        """The round of a finished search (`names`: the names of its actions)."""
        return cls(start=start, settings=settings, actions=tuple(int(a) for a in result.actions), names=tuple(names),
                   predicted=tuple({k: float(v) for k, v in step.items()} for step in result.steps),
                   evaluations=int(result.evaluations), pruned=dict(result.pruned),
                   wall_time_s=float(result.wall_time_s), stopped=result.stopped,
                   widened_tiers=int(result.widened_tiers), fallback_tiers=int(result.fallback_tiers))


@dataclass(frozen=True)
class ExecutedAction:
    """One action run on the robot and the metrics measured after it."""

    action: int
    metrics: Metrics


@dataclass
class Plan:
    """A plan in the making: its rounds (searches) and the actions executed so far, with its state."""

    plan_id: int
    settings: dict[str, Any]                  # the plan's settings as published (search settings + receding_horizon)
    state: str = "planned"
    reason: str = ""
    rounds: list[Round] = field(default_factory=list)
    executed: list[ExecutedAction] = field(default_factory=list)
    # Measured by a driver whose world can predict (receding.PredictingWorld); empty otherwise, and then the
    # JSON has none of it.
    errors_m: list[float | None] = field(default_factory=list)   # per round: measured vs predicted bodies at its end
    idle_s: list[float] = field(default_factory=list)            # per round after the first: robot idle before it
    reused: int = 0         # rounds searched while the one before ran, from its predicted end, and run as planned
    replanned: int = 0      # rounds searched again from the measured state (the prediction was off)
    pipelined: bool = False

    @classmethod
    def new(cls, plan_id: int, settings: SearchSettings, receding: bool) -> "Plan":
        """An empty plan of `settings` (the user's settings: depth = actions in all)."""
        return cls(plan_id=plan_id, settings={**settings.to_dict(), "receding_horizon": receding})

    def add_round(self, round_: Round) -> None:
        """Append one search's actions to the plan."""
        self.rounds.append(round_)

    def add_executed(self, action: int, metrics: Metrics) -> None:
        """Record that `action` ran on the robot and ended with `metrics`."""
        self.executed.append(ExecutedAction(int(action), metrics))

    def end(self, state: str, reason: str = "") -> None:
        """Set the plan's final (or current) state and why."""
        if state not in PLAN_STATES:
            raise ValueError(f"unknown plan state {state!r}: one of {', '.join(PLAN_STATES)}")
        self.state, self.reason = state, reason

    @property
    def actions(self) -> list[int]:
        """The planned action ids, round after round."""
        return [a for r in self.rounds for a in r.actions]

    @property
    def names(self) -> list[str]:
        """The names of the planned actions."""
        return [n for r in self.rounds for n in r.names]

    @property
    def predicted(self) -> list[dict[str, float]]:
        """The clone's metrics after each planned action."""
        return [dict(p) for r in self.rounds for p in r.predicted]

    @property
    def replans(self) -> int:
        """Searches after the first (a plan that found nothing has no replan)."""
        return max(len(self.rounds) - 1, 0)

    @property
    def evaluations(self) -> int:
        """Action simulations run by all the plan's searches."""
        return sum(r.evaluations for r in self.rounds)

    @property
    def widened_tiers(self) -> int:
        """Tiers of all the plan's searches that stalled and were widened."""
        return sum(r.widened_tiers for r in self.rounds)

    @property
    def fallback_tiers(self) -> int:
        """Tiers of all the plan's searches searched again without the backtrack rule."""
        return sum(r.fallback_tiers for r in self.rounds)

    @property
    def search_wall_time_s(self) -> float:
        """Wall time of all the plan's searches (s)."""
        return sum((r.wall_time_s for r in self.rounds), 0.0)

    @property
    def pruned(self) -> dict[str, int]:
        """Pruned branches by reason over all rounds (reasons in the order they first appear)."""
        pruned: dict[str, int] = {}
        for r in self.rounds:
            for reason, count in r.pruned.items():
                pruned[reason] = pruned.get(reason, 0) + count
        return pruned

    @property
    def last_executed_action(self) -> int | None:
        """The id of the last executed action (None before the first): the next round's root was reached by it,
        and a ranker with the extended features needs it."""
        return self.executed[-1].action if self.executed else None

    def final(self) -> dict[str, float] | None:
        """Predicted vs executed reward after the last executed action (None before the first)."""
        if not self.executed:
            return None
        p, e = self.predicted[len(self.executed) - 1]["reward"], self.executed[-1].metrics.reward
        return {"predicted_reward": p, "executed_reward": e, "relative_error": abs(e - p) / max(abs(p), 1e-9)}

    def to_dict(self) -> dict[str, Any]:
        """The JSON payload of /snake/plan (snake_msgs_json schema `plan`), the form plan.json and summary.json
        are made from."""
        data: dict[str, Any] = {
            "schema": PLAN_SCHEMA, "plan_id": self.plan_id, "state": self.state, "reason": self.reason,
            "actions": self.actions, "names": self.names, "predicted": self.predicted,
            "executed": [e.metrics.to_dict() for e in self.executed],
            "evaluations": self.evaluations, "pruned": self.pruned,
            "widened_tiers": self.widened_tiers, "fallback_tiers": self.fallback_tiers,
            "search_wall_time_s": self.search_wall_time_s, "replans": self.replans,
            "settings": dict(self.settings)}
        final = self.final()
        if final is not None:
            data["final"] = final
        if self.errors_m or self.idle_s or self.pipelined:
            data["prediction"] = self.prediction()
        return data

    def prediction(self) -> dict[str, Any]:
        """How well the model predicted the robot, round by round (`error_m`: the largest distance between a
        measured body and the model's prediction of it at the round's end), the robot's idle time between
        rounds, and the rounds reused (planned while the one before ran) or searched again."""
        errors = [e for e in self.errors_m if e is not None]
        return {"pipelined": self.pipelined,
                "rounds": [{"start": r.start, "actions": list(r.actions),
                            "error_m": self.errors_m[i] if i < len(self.errors_m) else None,
                            "idle_before_s": self.idle_s[i - 1] if 0 < i <= len(self.idle_s) else None}
                           for i, r in enumerate(self.rounds)],
                "worst_error_m": max(errors) if errors else None, "final_error_m": self.errors_m[-1] if self.errors_m else None,
                "idle_s": sum(self.idle_s), "reused": self.reused, "replanned": self.replanned}
