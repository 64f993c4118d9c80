"""The beam's finer settings as options, one name each for `snake plan`, `snake traverse` and the planner node
(its parameters of the same names): --explore-pool, --root-beam, --leaf-beam, --stall-root-beam, --stall-gain,
--backtrack-fallback, --by-category, --ranker-seed, --oracle-lookahead. Their defaults: config/planner.yaml for `snake plan`, the planner node's
parameters (config/snake_params.yaml) for `snake traverse`, which drives that node."""
from __future__ import annotations

import argparse
from typing import Any, Mapping

from .common import non_negative_float, non_negative_int

NAMES = ("explore_pool", "root_beam", "leaf_beam", "stall_root_beam", "stall_gain", "backtrack_fallback", "by_category",
         "ranker_seed", "oracle_lookahead")


# (name, argparse type or "flag", what it does): the help's default is added per command
OPTIONS = (
    ("explore_pool", non_negative_int, "beam: the explore picks come from the ranker's top N (0: from all candidates)"),
    ("root_beam", non_negative_int, "beam: actions kept at each tier root's first level (0: --beam)"),
    ("leaf_beam", non_negative_int, "beam: children kept per node at a tier's last level below its first (0: --beam)"),
    ("stall_root_beam", non_negative_int, "beam: first-level actions a stalled tier goes on to (0: never)"),
    ("stall_gain", non_negative_float, "a tier stalls when its best node's reward is less than this above its root's"),
    ("backtrack_fallback", "flag", "a tier whose every branch was pruned as backtracking is searched again without "
                                   "that rule instead of ending the plan"),
    ("by_category", "flag", "beam: the ranker's best action of each action category first"),
    ("ranker_seed", non_negative_int, "seed of the random ranker and of the explore picks"),
    ("oracle_lookahead", non_negative_int, "oracle ranker: a candidate's value is the best reward within N more "
                                           "actions after it, every continuation simulated (0: the reward after it)"),
)


def add_beam_options(p: argparse.ArgumentParser, defaults: Mapping[str, Any] | None = None) -> None:
    """Add the options to `p`; their defaults `defaults` (a planner node's parameters) or, when None, the
    search config's (config/planner.yaml, applied by SearchSettings.from_config)."""
    d = dict(defaults or {})
    for name, kind, text in OPTIONS:
        default = d.get(name)
        shown = f" (default: {default})" if name in d else " (default from planner.yaml)"
        flag = "--" + name.replace("_", "-")
        if kind == "flag":
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text + shown)
        else:
            p.add_argument(flag, type=kind, default=default, help=text + shown)


def beam_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The options' values as SearchSettings keywords (None: the config's; root_beam 0: the beam)."""
    values = {name: getattr(args, name, None) for name in NAMES}
    for name in ("root_beam", "leaf_beam"):   # 0: the beam
        if values[name] == 0:
            values[name] = None
    return values
