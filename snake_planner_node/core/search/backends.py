"""The execution backends of the search by name: inline (backend in inline.py), local process pool
(local_pool.py) or Ray actors (ray_pool.py); the interface they share is in backend.py."""
from __future__ import annotations

from typing import Any

from snake_planner_node.core.search.settings import SearchError
from snake_planner_node.core.search.backend import Backend
from snake_planner_node.core.search.inline import InlineBackend
from snake_planner_node.core.search.local_pool import LocalPool
from snake_planner_node.core.search.ray_pool import RayPool


def make_backend(name: str, workers: int, ray_address: str | None = None,
                 ray_options: dict[str, Any] | None = None) -> Backend:
    """A backend by name: inline, local (process pool) or ray."""
    if name == "inline":
        return InlineBackend()
    if name == "local":
        return LocalPool(workers)
    if name == "ray":
        opts = ray_options or {}
        return RayPool(workers, ray_address, object_store_memory=opts.get("object_store_memory"),
                       start_timeout=float(opts.get("start_timeout_s", 60.0)),
                       probe_timeout=float(opts.get("connect_probe_timeout_s", 3.0)))
    raise SearchError(f"unknown backend {name!r}: choose one of local, ray")
