"""The inline backend: one search worker in the calling process (library use without processes; the
fake worlds of the tests)."""
from __future__ import annotations

import threading
from typing import Sequence

from snake_planner_node.core.search.tasks import Job, TaskResult
from snake_planner_node.core.search.tree import WorkerCore
from snake_planner_node.core.search.backend import Backend, Cancelled, More, OnResult, Task, _Schedule


class InlineBackend(Backend):
    """One worker in the calling process (library use without processes; the fake worlds of the tests)."""

    name = "inline"

    def __init__(self) -> None:
        self._cancel = threading.Event()
        self.core = WorkerCore(self._cancel)

    def setup(self, job: Job, cancel: threading.Event | None = None) -> None:
        """Backend.setup, in this process."""
        if cancel is not None and cancel.is_set():
            raise Cancelled()
        self.core.setup(job)

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Backend.run: the tasks one after the other in this process."""
        schedule = _Schedule(tasks, more)
        while schedule.pending:
            if cancel is not None and cancel.is_set():
                raise Cancelled()
            i = schedule.take(0)
            # The caller's event is the one checked between node simulations.
            self.core.cancel_flag = cancel
            result = self.core.run(schedule.tasks[i])
            if result.cancelled:
                raise Cancelled()
            schedule.done(i, result)
            if on_result:
                on_result(i, result)
        return schedule.results  # type: ignore[return-value]

    def close(self) -> None:
        """Close the in-process worker's world."""
        self.core.close()
