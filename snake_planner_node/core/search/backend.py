"""The execution-backend interface of the search, and the schedule every backend hands work units out by.

Every backend holds `workers` WorkerCore instances (one world each, built once per root), sends each a
job, then hands out work units as workers become free and returns the results in task order, so the
answer never depends on arrival order. A cancel request reaches running work units through a shared event
checked between node simulations (local pool, inline) or between work units (Ray)."""
from __future__ import annotations

import threading
from typing import Any, Callable, Sequence

from snake_planner_node.core.search.tasks import BranchTask, GotoTask, Job, NodeTask, RankTask, SubtreeTask, TaskResult


Task = SubtreeTask | RankTask | NodeTask | BranchTask | GotoTask
OnResult = Callable[[int, TaskResult], None]
More = Callable[[int, Task, TaskResult], Sequence[Task]]   # the tasks a result makes necessary (a beam tier's next level)


class _Schedule:
    """The tasks of one Backend.run: handed out in order, except that a worker takes first a task whose
    node state it keeps (a BranchTask below a first-level node it simulated), then a task that needs no
    state, and only then one that makes it replay a node (the node with the most tasks still waiting, so
    the replay serves several). `more` appends the tasks a result makes necessary. Results are kept in
    the order the tasks were made; which worker runs what changes no result (a replay is bit-identical)."""

    def __init__(self, tasks: Sequence[Task], more: More | None):
        self.tasks: list[Task] = list(tasks)
        self.results: list[TaskResult | None] = [None] * len(self.tasks)
        self.pending: list[int] = list(range(len(self.tasks)))
        self.more = more
        self._held: dict[int, set] = {}   # id(worker) -> the first-level nodes it simulated or replayed

    def take(self, worker: Any) -> int:
        """The index of the next task for `worker` (pending must not be empty), removed from pending."""
        held = self._held.setdefault(id(worker), set())
        needs = [getattr(self.tasks[i], "needs", None) for i in self.pending]
        pick = next((k for k, n in enumerate(needs) if n is not None and n in held), None)
        if pick is None:
            pick = next((k for k, n in enumerate(needs) if n is None), None)
        if pick is None:
            waiting = {n: needs.count(n) for n in needs}
            pick = max(range(len(needs)), key=lambda k: (waiting[needs[k]], -k))
        i = self.pending.pop(pick)
        task = self.tasks[i]
        key = getattr(task, "provides", None) or getattr(task, "needs", None)
        if key is not None:
            held.add(key)
        return i

    def done(self, i: int, result: TaskResult) -> None:
        """Record task i's result and append the tasks it makes necessary."""
        self.results[i] = result
        if self.more is not None:
            for task in self.more(i, self.tasks[i], result):
                self.tasks.append(task)
                self.results.append(None)
                self.pending.append(len(self.tasks) - 1)


class Cancelled(Exception):
    """The search was cancelled between work units."""


class Backend:
    """Runs work units on its workers; reusable across searches; `close()` stops every worker."""

    name = "backend"
    workers = 1

    def setup(self, job: Job, cancel: threading.Event | None = None) -> None:
        """Send every worker the job (root, ranker, settings) of the coming tasks; Cancelled on `cancel`."""
        raise NotImplementedError

    def run(self, tasks: Sequence[Task], cancel: threading.Event | None = None,
            on_result: OnResult | None = None, more: More | None = None) -> list[TaskResult]:
        """Run the tasks; results in task order, `on_result(i, result)` as each arrives; Cancelled on `cancel`.
        `more(i, task, result)`, if given, returns tasks to run too (appended: results in the order made)."""
        raise NotImplementedError

    def close(self) -> None:
        """Stop the workers (a no-op where there are none)."""
        pass

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
