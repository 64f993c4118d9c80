"""Rankers: order the candidate actions of a search node, best first (beam search keeps the top K).

A ranker is a small picklable object sent to every search worker. Rankings are a pure function of the
world's state (and the ranker's parameters), never of call order, so that a search gives the same answer
on any number of workers. Ties are broken by action id, lower first."""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, Sequence, runtime_checkable

import numpy as np

from snake_planner_node.core.names import RANKER_NAMES   # (re-exported here)
from snake_planner_node.core.svm_ranker import SvmRanker, no_op_actions

if TYPE_CHECKING:  # the world is only passed in; rankers never build one
    from snake_sim_node.core.world import World



class RankerError(ValueError):
    """An unknown ranker, or a ranker that cannot be built (missing model file)."""


@runtime_checkable
class Ranker(Protocol):
    """Candidate ids best first (ties by id). `evaluations`, if present, counts the ranker's own simulations."""

    name: str

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """`remaining`: actions left in the search's tier counting the one chosen now (1: the tier's last;
        None: unknown). A ranker that does not need it ignores it."""
        ...


class AllRanker:
    """No ranker: every candidate, in id order."""

    name = "all"

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: the candidates by id."""
        return sorted(int(c) for c in candidates)


class RandomRanker:
    """A seeded random order; the permutation is drawn from (seed, state, previous action), so it does not
    depend on which worker asks or in which order."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.seed = int(seed)

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: a seeded shuffle, a function of the seed, the state and the previous action."""
        digest = hashlib.sha256()
        digest.update(self.seed.to_bytes(8, "little", signed=True))
        digest.update((-1 if previous_action is None else int(previous_action)).to_bytes(8, "little", signed=True))
        digest.update(np.ascontiguousarray(world.joint_angles(), dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(world.body_positions(), dtype=np.float64).tobytes())
        rng = np.random.default_rng(int.from_bytes(digest.digest()[:8], "little"))
        ordered = sorted(int(c) for c in candidates)
        return [ordered[i] for i in rng.permutation(len(ordered))]


class _Reordering:
    """A ranker that reorders another one's ranking (the base's own simulations are counted as its)."""

    def __init__(self, base: Ranker, kind: str):
        self.base = base
        self.name = f"{base.name}+{kind}"

    @property
    def evaluations(self) -> int:
        return getattr(self.base, "evaluations", 0)


class ExploringRanker(_Reordering):
    """A beam that explores: the base ranker's first `lead` candidates, then the next ones up to the base's
    top `pool` in a seeded random order (RandomRanker's, of the same state), then the rest in that order.
    A beam of K keeps the base's top `lead` and K - lead random picks among its top `pool` (0: among all),
    so that near-equal top-ranked moves (five ways to straighten) do not fill every slot while the moves the
    base ranks worst stay out; a pruned pick falls back to the next random one."""

    def __init__(self, base: Ranker, lead: int, seed: int = 0, pool: int = 0):
        if lead < 0 or pool < 0:
            raise RankerError(f"an exploring ranker's lead and pool must be >= 0, got {lead}, {pool}")
        super().__init__(base, "explore")
        self.lead, self.pool, self.random = int(lead), int(pool), RandomRanker(seed)

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: the base ranker's first `lead`, then the rest of its pool shuffled, then the rest shuffled."""
        order = self.base.rank(world, previous_action, candidates, remaining)
        pool = max(self.pool, self.lead) if self.pool else len(order)
        head, middle, tail = order[:self.lead], order[self.lead:pool], order[pool:]
        return (head + self.random.rank(world, previous_action, middle, remaining)
                + (self.random.rank(world, previous_action, tail, remaining) if tail else []))


class CategoryRanker(_Reordering):
    """The base ranker's order regrouped by action category (config/atomic_actions.yaml): the best-ranked
    action of each category first (categories in the order of their best action), then the second best of
    each, and so on. A beam of K then tries K kinds of move instead of K variants of one. Moves that change
    nothing (svm_ranker.no_op_actions) stay last, as the SVM ranker puts them."""

    def __init__(self, base: Ranker):
        super().__init__(base, "categories")

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: the base order regrouped by category, no-ops last."""
        order = self.base.rank(world, previous_action, candidates, remaining)
        actions, noop = world.spec.actions, no_op_actions(world, order)
        seen: dict[str, int] = {}
        keyed = []
        for position, c in enumerate(order):
            category = actions.get(c).category
            keyed.append((c in noop, seen.get(category, 0), position, c))
            seen[category] = seen.get(category, 0) + 1
        return [c for *_, c in sorted(keyed)]


class OracleRanker:
    """For analysis: simulate each candidate from the current state (save/restore) and rank by its true value:
    the reward after it or, with `lookahead` a > 0, the best reward of it and of every continuation of up to a
    more candidates (all simulated, never past the tier's end: at most remaining - 1). With a = the tier's
    remaining actions - 1 that is the candidate's exact tier value, the best any ranking can know (pruning
    aside). Its simulations are counted in `evaluations` (reported as ranker_evaluations)."""

    name = "oracle"

    def __init__(self, lookahead: int = 0) -> None:
        if isinstance(lookahead, bool) or not isinstance(lookahead, int) or lookahead < 0:
            raise RankerError(f"oracle lookahead must be an integer >= 0, got {lookahead!r}")
        self.lookahead = lookahead
        self.evaluations = 0

    def rank(self, world: "World", previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: the candidates by their simulated value, best first (ties by id)."""
        ids = sorted(int(c) for c in candidates)
        deeper = self.lookahead if remaining is None else max(0, min(self.lookahead, remaining - 1))
        saved = world.save()
        try:
            scored = []
            for c in ids:
                world.restore(saved)
                scored.append((-self._value(world, c, ids, deeper), c))
            world.restore(saved)
        finally:
            saved.release()
        return [c for _, c in sorted(scored)]

    def _value(self, world: "World", action: int, ids: list[int], deeper: int) -> float:
        """The best reward of `action` from the world's state and of its continuations `deeper` more actions deep."""
        best = world.run_action(action).reward
        self.evaluations += 1
        if deeper == 0:
            return best
        saved = world.save()
        try:
            for c in ids:
                world.restore(saved)
                best = max(best, self._value(world, c, ids, deeper - 1))
        finally:
            saved.release()
        return best


def make_ranker(name: str, model_path: str | Path | None = None, seed: int = 0,
                n_actions: int | None = None, oracle_lookahead: int = 0) -> Ranker:
    """A ranker by name: all, random (seeded), oracle (looking `oracle_lookahead` actions past each candidate),
    svm (needs a model file). `n_actions`: the action set's size (ids 0..n-1); an SVM model with ids outside it
    is refused."""
    if name == "all":
        return AllRanker()
    if name == "random":
        return RandomRanker(seed)
    if name == "oracle":
        return OracleRanker(oracle_lookahead)
    if name == "svm":
        if model_path is None:
            raise RankerError("ranker 'svm' needs a model file (--model PATH)")
        path = Path(model_path)
        if not path.is_file():
            raise RankerError(f"SVM model file {str(path)!r} does not exist")
        try:
            ranker = SvmRanker.from_file(path)
        except (OSError, ValueError, KeyError) as exc:
            raise RankerError(f"cannot load SVM model {str(path)!r}: {exc}") from None
        if n_actions is not None:
            ids = np.flatnonzero(ranker.known)
            foreign = ids[ids >= n_actions]
            if len(foreign):
                raise RankerError(f"SVM model {str(path)!r} scores action ids {_id_ranges(foreign)} that the action set "
                                  f"(ids 0..{n_actions - 1}) does not have: it was trained for another action set")
        return ranker
    raise RankerError(f"unknown ranker {name!r}: choose one of {', '.join(RANKER_NAMES)}")


def _id_ranges(ids: Sequence[int]) -> str:
    """'100..134' style runs of sorted ids, for messages."""
    runs: list[list[int]] = []
    for i in sorted(int(x) for x in ids):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}..{b}" if b > a else f"{a}" for a, b in runs)
