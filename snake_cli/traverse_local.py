"""The in-process traversal of `snake traverse --no-ros`: plan and execute in this process, Ctrl-C
cancelling the plan."""
from __future__ import annotations

import numpy as np

from snake_planner_node.core.search import Planner, SearchSettings
from snake_planner_node.core.traverse import RobotSetup, traverse_in_process
from snake_sim_node.core.spec import WorldSpec

from .traverse_progress import INTERRUPTED, Interrupt, Outcome, ProgressLine


# --- in process -----------------------------------------------------------------------------------------
def _in_process(spec: WorldSpec, settings: SearchSettings, receding: bool, line: ProgressLine,
                outcome: Outcome, setup: RobotSetup | None = None, pipeline_tolerance_m: float | None = None,
                commit_actions: int | None = None) -> None:
    """Plan and execute in this process into `outcome`; Ctrl-C (or SIGTERM) cancels the plan (the driver
    ends it `cancelled` within an action or a search's cancel check) and keeps what was executed."""
    with Interrupt("\nsnake traverse: interrupted: cancelling the plan\n") as stop:
        with Planner.for_settings(settings) as planner:
            plan, recording = traverse_in_process(spec, settings, planner, receding, progress=line.update,
                                                  cancel=stop.event, cancel_reason=INTERRUPTED, setup=setup,
                                                  pipeline_tolerance_m=pipeline_tolerance_m, commit_actions=commit_actions)
    outcome.plan = plan.to_dict()   # the plan's JSON, as the graph publishes it
    if stop.event.is_set():
        outcome.interrupted = "plan"
    outcome.start_mean_y = float(np.mean(recording.positions[0][:, 1]))
    outcome.recording = recording
    outcome.late_commands = recording.late_commands
