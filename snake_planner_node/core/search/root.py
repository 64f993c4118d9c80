"""Where a search starts: `SearchRoot`, made from what a caller has by `search_root()` (the one place that
tells a WorldSpec, a simulator-clone snapshot and a world factory apart).

Every root knows its action count (the settings were resolved against one), a stable key (a worker keeps
its world while the key stays the same) and how to build its world. Spec and snapshot roots pickle, so
they travel to pool and Ray workers; a factory root is for the in-process backend (fake worlds in tests).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Callable, Union

from snake_sim_node.core.clone import spec_from_dict, spec_to_dict, world_from_snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

from snake_planner_node.core.search.settings import SearchError


def _digest(data: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class _Root:
    """What every root has: a key that identifies it, and the size of its action set."""

    key: str
    n_actions: int


@dataclass(frozen=True, eq=False)
class SpecRoot(_Root):
    """A fresh world of a spec (the episode start)."""

    spec: WorldSpec

    def build_world(self) -> World:
        """The world the search starts from."""
        return World(self.spec)


@dataclass(frozen=True, eq=False)
class SnapshotRoot(_Root):
    """A running world's clone (snake_msgs_json schema `snapshot`): the planner node's and traverse's root."""

    snapshot: dict[str, Any]

    def build_world(self) -> World:
        """The world the search starts from (SnapshotError when the snapshot does not load)."""
        return world_from_snapshot(self.snapshot)


@dataclass(frozen=True, eq=False)
class FactoryRoot(_Root):
    """A zero-argument world factory with an `n_actions` attribute (in-process backend; fake worlds)."""

    factory: Callable[[], Any]

    def build_world(self) -> Any:
        """The world the search starts from."""
        return self.factory()


SearchRoot = Union[SpecRoot, SnapshotRoot, FactoryRoot]
ROOT_TYPES = (SpecRoot, SnapshotRoot, FactoryRoot)


def search_root(source: "SearchRoot | WorldSpec | dict[str, Any] | Callable[[], Any]") -> SearchRoot:
    """The SearchRoot of a WorldSpec, a snapshot dict or a world factory (a SearchRoot is returned as is).
    SearchError when the source is none of these or a malformed snapshot."""
    if isinstance(source, ROOT_TYPES):
        return source
    if isinstance(source, WorldSpec):
        return SpecRoot(key=_digest(spec_to_dict(source)), n_actions=len(source.actions), spec=source)
    if isinstance(source, dict):
        try:
            n_actions = len(spec_from_dict(source["spec"]).actions)
        except (KeyError, TypeError, ValueError) as exc:
            raise SearchError(f"malformed snapshot: {exc}") from None
        return SnapshotRoot(key=_digest(source), n_actions=n_actions, snapshot=source)
    if callable(source) and isinstance(getattr(source, "n_actions", None), int):
        return FactoryRoot(key=f"factory:{id(source)}", n_actions=int(source.n_actions), factory=source)
    raise SearchError(f"a search starts from a WorldSpec, a snapshot or a world factory, not {type(source).__name__}")
