"""One plan of planner_node, as its thread runs it: wait for the recorder (parameter wait_for_node), drive
the receding-horizon loop on the graph (GraphRobot), publish the plan record as it grows and say how it
ended on planner_status and in the log; the simulator is never left paused."""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable, Protocol

from snake_planner_node.core.plan_record import Plan
from snake_planner_node.core.receding import EXECUTED, EXECUTING, ROUND, PlanCancelled, PlanFailed, drive
from snake_planner_node.core.search import SearchSettings
from snake_planner_node.ros.graph_robot import GraphRobot, StatusOut

CANCEL_REASON = "cancelled on planner/cancel"


class PlanOutputs(StatusOut, Protocol):
    """What a plan run publishes: planner_status (StatusOut) and the plan record."""

    def publish_plan(self, plan: Plan) -> None:
        """Publish the plan record (transient local)."""


@dataclass(frozen=True)
class RunParams:
    """The node parameters a plan run reads at its start."""

    snapshot_timeout: float
    action_timeout: float
    lookahead: bool
    pause_sim: bool
    wait_for_node: str
    wait_for_node_timeout: float
    plan_while_moving: float
    commit_actions: int = 0   # 0: a round runs its whole search

    @classmethod
    def read(cls, value: Callable[[str], Any]) -> "RunParams":
        """The parameters, `value(name)` giving each one's value."""
        return cls(float(value("snapshot_timeout")), float(value("action_timeout")), bool(value("lookahead")),
                   bool(value("pause_sim")), str(value("wait_for_node")), float(value("wait_for_node_timeout")),
                   float(value("plan_while_moving")), int(value("commit_actions")))


def run_plan(plan_id: int, settings: SearchSettings, receding: bool, params: RunParams, robot: GraphRobot,
             out: PlanOutputs, wait_for_node: Callable[[str, float], None], cancel: threading.Event, log: Any) -> None:
    """Plan `plan_id` with the receding-horizon driver on `robot`, then say how it ended (never raises)."""
    plan = Plan.new(plan_id, settings, receding)
    total = settings.depth
    log.info(f"plan {plan_id} started: {settings.search} depth {settings.depth} tier {settings.tier} beam {settings.beam}, "
             f"ranker {settings.ranker}{', receding horizon' if receding else ''}")

    def progress(plan: Plan, event: str) -> None:
        if event == ROUND:
            r = plan.rounds[-1]
            predicted = f", predicted reward {r.predicted[-1]['reward']:+.4f}" if r.predicted else ""
            log.info(f"plan {plan_id} round {len(plan.rounds)} from step {r.start}: "
                     f"{r.evaluations} simulations in {r.wall_time_s:.1f} s -> actions {list(r.actions)}{predicted}")
            out.publish_plan(plan)
        elif event == EXECUTED:
            out.publish_plan(plan)
        if event in (EXECUTING, EXECUTED):
            out.publish_status("executing", step=len(plan.executed), total=total)
    try:
        try:
            wait_for_node(params.wait_for_node, params.wait_for_node_timeout)
        except PlanCancelled:
            plan.end("cancelled", CANCEL_REASON)
        except PlanFailed as exc:
            plan.end("failed", str(exc))
        else:
            drive(plan, robot, settings, receding, cancel=cancel, progress=progress, cancel_reason=CANCEL_REASON,
                  pipeline_tolerance_m=params.plan_while_moving or None, commit_actions=params.commit_actions or None)
        out.publish_plan(plan)
        final = plan.final()
        if plan.state == "done":
            out.publish_status("done", reason=plan.reason, step=len(plan.executed), total=total, final=final)
            result_line = (f", executed reward {final['executed_reward']:+.4f} vs predicted {final['predicted_reward']:+.4f}"
                           if final else "")
            log.info(f"plan {plan_id} done: {len(plan.executed)} of {total} actions executed{result_line}, "
                     f"{plan.evaluations} simulations, {plan.replans} replans"
                     f"{' (' + plan.reason + ')' if plan.reason else ''}")
        else:
            out.publish_status(plan.state, reason=plan.reason, step=len(plan.executed), total=total)
            # one call site per severity: rclpy refuses a call site whose severity changes between calls
            # ("Logger severity cannot be changed between calls": a failed plan, then a cancelled one)
            if plan.state == "cancelled":
                log.info(f"plan {plan_id} {plan.state}: {plan.reason}")
            else:
                log.error(f"plan {plan_id} {plan.state}: {plan.reason}")
    except Exception as exc:   # the node must survive whatever the search does; say what happened
        plan.end("failed", f"{type(exc).__name__}: {exc}")
        out.publish_plan(plan)
        out.publish_status("failed", reason=plan.reason)
        log.error(f"plan {plan_id} failed: {plan.reason}")
    finally:
        robot.sim.resume(params.snapshot_timeout, log)   # never leave the simulator frozen
