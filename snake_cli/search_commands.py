"""`snake plan`: offline search over simulator clones (snake_planner_node.core.search)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

from snake_planner_node.core.names import RANKER_NAMES, REMOTE_BACKENDS, SEARCHES

from .common import CommandError, LiveLine, check_cost, cost_guard_config, default_model, duration, emit_json, id_list, non_negative_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="search a sequence of atomic actions (exhaustive, greedy, tiered, beam) or run the gait baseline",
                       description="Search over simulator clones. Defaults come from config/planner.yaml.")
    p.add_argument("--search", choices=SEARCHES, default=None, help="algorithm (default from planner.yaml)")
    p.add_argument("--depth", type=positive_int, default=None, help="actions in the plan, d")
    p.add_argument("--tier", type=positive_int, default=None, help="d_tier of tiered / beam search (d must be a multiple)")
    p.add_argument("--beam", type=positive_int, default=None, help="K, actions kept per expanded node by beam search (the paper's n_reduced; 1..number of actions)")
    p.add_argument("--ranker", choices=RANKER_NAMES, default=None, help="ranker of beam search (default from planner.yaml)")
    p.add_argument("--explore", type=non_negative_int, default=None,
                   help="beam: slots per node given to seeded random picks instead of the ranker's next best")
    p.add_argument("--model", default=None, help="SVM model file (ranker svm; default: the shipped models/default.npz)")
    p.add_argument("--ranker-seed", type=non_negative_int, default=None, help="seed of the random ranker")
    p.add_argument("--candidates", type=id_list, default=None, help="restrict the actions searched, e.g. 0,15,16")
    p.add_argument("--terrain", default="flat", help="terrain name from config/terrains.yaml (default: flat)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="terrain seed (default: 0)")
    p.add_argument("--config-dir", default=None, help="a folder with robot/terrains/atomic_actions/physics/reward YAML")
    p.add_argument("--planner-config", default=None, help="a planner.yaml to use instead of the package's")
    p.add_argument("--workers", type=non_negative_int, default=None, help="worker processes (0 = one per core)")
    p.add_argument("--backend", choices=REMOTE_BACKENDS, default=None, help="local process pool or Ray")
    p.add_argument("--ray-address", default=None, help="HOST:PORT of a Ray cluster (default: a local instance)")
    p.add_argument("--no-prune", action="store_true", help="no pruning: evaluations are the paper's tree sizes")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--out", default=None, help="also write the JSON result to this file (atomically)")
    p.add_argument("--force", action="store_true",
                   help="run a search above config/planner.yaml cost_guard.max_simulations (refused otherwise)")
    p.set_defaults(run=run_plan)


def _write_atomic(path: Path, text: str) -> None:
    """Temp file in the same folder, then rename: a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def run_plan(args: argparse.Namespace) -> int:
    from snake_sim_node.core.config import ConfigError
    from snake_sim_node.core.spec import WorldSpec
    from snake_planner_node.core.rankers import RankerError, make_ranker
    from snake_planner_node.core.search import SearchError, SearchSettings, plan

    out = Path(args.out) if args.out else None
    if out is not None and out.is_dir():
        raise CommandError(f"--out {out} is a folder")
    try:
        spec = WorldSpec.load(args.terrain, args.seed, args.config_dir)
        settings = SearchSettings.from_config(
            args.planner_config, n_actions=len(spec.actions), search=args.search, depth=args.depth, tier=args.tier,
            beam=args.beam, ranker=args.ranker, model=args.model, ranker_seed=args.ranker_seed,
            explore=args.explore, workers=args.workers, backend=args.backend, ray_address=args.ray_address,
            prune=False if args.no_prune else None, candidates=args.candidates)
        settings = dataclasses.replace(settings, model=default_model(settings.model, settings.ranker))
        if settings.search != "gait":
            make_ranker(settings.ranker, settings.model, settings.ranker_seed)   # a bad model fails before any worker starts
    except (ConfigError, SearchError, RankerError, TypeError) as exc:
        raise CommandError(str(exc)) from None
    check_cost("plan", settings, args.force, config=args.planner_config)

    state = {"fraction": 0.0, "index": 0, "evaluations": 0}   # index: which tier the search is in
    start = time.monotonic()
    tiers = settings.tiers if settings.search != "gait" else 1

    def text() -> str:
        elapsed = time.monotonic() - start
        f = state["fraction"]
        eta = duration(elapsed / f * (1 - f)) if f > 0 else "?"
        return (f"[{settings.search}] {100 * f:.0f} %  tier {min(state['index'] + 1, tiers)}/{tiers}  "
                f"{state['evaluations']:,} simulations  elapsed {duration(elapsed)}  ETA {eta}")

    line = LiveLine(text, cost_guard_config(args.planner_config)["progress_interval_s"])

    def show(fraction: float, index: int, evaluations: int) -> None:
        state.update(fraction=fraction, index=index, evaluations=evaluations)
        line.update()

    try:
        result = plan(spec, settings, show)
    except SearchError as exc:
        raise CommandError(str(exc)) from None
    finally:
        line.close()
    payload = {**result.to_dict(), "terrain": args.terrain, "seed": args.seed}
    if out is not None:
        _write_atomic(out, json.dumps(payload, indent=2, allow_nan=False) + "\n")
    if args.json:
        emit_json(payload)
        return 0
    print(f"{settings.search} search, depth {settings.depth}, terrain {args.terrain} (seed {args.seed}), "
          f"{result.workers} worker(s) on {settings.backend}")
    print(f"actions {','.join(map(str, result.actions)) or '(gait baseline)'}")
    if result.steps:
        last = result.steps[-1]
        print(f"y_min {last['y_min']:+.4f} m   c_pairwise {last['c_pairwise']:.3f} rad   reward {last['reward']:+.5f}")
    pruned = ", ".join(f"{k} {v}" for k, v in result.pruned.items() if v) or "none"
    print(f"evaluations {result.evaluations} (pruned: {pruned}), sim time {result.sim_time_s:.1f} s, "
          f"wall time {result.wall_time_s:.2f} s")
    if result.stopped:
        print(f"stopped early: {result.stopped}")
    return 0
