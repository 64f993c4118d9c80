"""`snake plan`: offline search over simulator clones (snake_planner_node.core.search)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from snake_config.files import atomic_write
from snake_config.loader import ConfigError
from snake_sim_node.core.spec import WorldSpec

from snake_planner_node.core.names import RANKER_NAMES, REMOTE_BACKENDS, SEARCHES
from snake_planner_node.core.rankers import RankerError, make_ranker
from snake_planner_node.core.receding import plan_simulation_bound
from snake_planner_node.core.search import SearchError, SearchSettings, plan
from snake_planner_node.core.search.planner import BOUND_CAP, settings_bound, simulation_bound
from snake_planner_node.core.search.settings import load_planner_config

from .common import CommandError, default_model, duration, emit_json, id_list, non_negative_int, positive_int
from .search_options import add_beam_options, beam_settings


# --- what a search will cost, before it starts (also used by `snake traverse`) ----------------------------------
def cost_guard_config(path: str | None = None) -> dict[str, float]:
    """`cost_guard` of config/planner.yaml (the one source of these defaults), or of the planner.yaml at `path`."""
    section = load_planner_config(path).get("cost_guard") or {}
    return {"max_simulations": int(section.get("max_simulations", 300_000)),
            "simulations_per_second": float(section.get("simulations_per_second", 20.0)),
            "progress_interval_s": float(section.get("progress_interval_s", 10.0))}


def search_cost(settings: Any, searches: int = 1, config: str | None = None,
                pipelined: bool = False, commit_actions: int | None = None) -> tuple[int, float]:
    """(a true upper bound on the simulations, estimated seconds) of `searches` searches of `settings`
    (SearchSettings); `pipelined`: the first is a receding-horizon plan that plans while moving, whose
    rounds may be searched twice, and `commit_actions` k runs k actions a round (more rounds: receding.plan_simulation_bound). The bound (planner.settings_bound) holds
    whatever is pruned: every pruned child replaced by the next-ranked one, a stalled tier widened, the
    oracle ranker's own simulations. The
    estimate is of the tree without pruning (tree_size: what a search typically does, the bound's worst
    case is rare) at the configured simulations per second per worker, scaled down by the machine's load
    when it is above its core count (each worker then gets about cores / load of a core). Both computed
    without big integers (saturating at BOUND_CAP): a depth of 10^30 is answered at once."""
    if settings.search == "gait":
        return 0, 0.0
    first = plan_simulation_bound(settings, receding=True, pipelined=pipelined, commit_actions=commit_actions)
    sims = min(BOUND_CAP, first + (searches - 1) * settings_bound(settings))
    rate = cost_guard_config(config)["simulations_per_second"] * settings.worker_count() * cpu_share()
    return sims, typical_cost(settings, searches) / rate


def typical_cost(settings: Any, searches: int = 1) -> int:
    """The simulations of the tree without pruning (tree_size, saturating at BOUND_CAP): the estimate's count."""
    k = settings.beam
    return min(BOUND_CAP, searches * simulation_bound(k, settings.depth, settings.tier, k, k))


def _count_text(sims: int) -> str:
    """'at most 1,234', or 'more than 1e18' for a saturated bound."""
    return "more than 1e18" if sims >= BOUND_CAP else f"at most {sims:,}"


def cpu_share() -> float:
    """The share of a core a new process can expect: 1, or cores / (1-minute load) on a loaded machine."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        return 1.0
    cores = os.cpu_count() or 1
    return 1.0 if load <= cores else cores / load


def check_cost(command: str, settings: Any, force: bool, searches: int = 1,
               config: str | None = None, pipelined: bool = False,
               commit_actions: int | None = None) -> tuple[int, float]:
    """Print the bound on the simulations and the estimated time on stderr before a search; refuse
    (CommandError, exit 2, before anything is written) above cost_guard.max_simulations unless `force`."""
    sims, seconds = search_cost(settings, searches, config, pipelined, commit_actions)
    if not sims:
        return sims, seconds
    check_simulations(command, f"{settings.search} search, depth {settings.depth}", sims,
                      typical_cost(settings, searches), settings.worker_count(), force, config)
    return sims, seconds


def check_simulations(command: str, what: str, sims: int, typical: int, workers: int, force: bool,
                      config: str | None = None) -> float:
    """The guard of every command that simulates (plan, traverse, collect): print `what`, the bound on its
    simulations (`sims`, a true upper bound), the count without pruning (`typical`) and the time that takes
    on `workers` workers at cost_guard.simulations_per_second each (scaled by the machine's load); refuse
    (CommandError) when the bound is above cost_guard.max_simulations unless `force`. The estimated seconds."""
    guard = cost_guard_config(config)
    bound, rate = guard["max_simulations"], guard["simulations_per_second"]
    share = cpu_share()
    seconds = typical / (rate * workers * share)
    loaded = f", machine load {1 / share:.1f}x its cores" if share < 1 else ""
    usual = f" (about {typical:,} without pruning)" if typical < sims else ""
    text = (f"{what}: {_count_text(sims)} simulations{usual}, "
            f"estimated {duration(seconds)} with {workers} worker(s) at {rate * share:.3g} "
            f"simulations/s each ({rate:g} on an idle core{loaded})")
    if sims > bound and not force:
        raise CommandError(f"refused: {text}; above the bound of {bound:,} simulations (config/planner.yaml "
                           f"cost_guard.max_simulations): use a smaller depth, tier or beam, or --force")
    sys.stderr.write(f"snake {command}: {text}\n")
    return seconds


class LiveLine:
    """A progress line on stderr. On a terminal one line rewritten in place (refreshed every second); when
    stderr is a file or a pipe a full line every `interval` seconds (so a log gets a handful of lines, not
    one per update) and the last state at close. `render()` gives the current text."""

    def __init__(self, render: Any, interval: float | None = None, tty: bool | None = None):
        self.render = render
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.interval = 1.0 if self.tty else (cost_guard_config()["progress_interval_s"] if interval is None else interval)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._written = ""
        self._thread = threading.Thread(target=self._run, name="progress-line", daemon=True)
        self._thread.start()

    def _write(self, final: bool = False) -> None:
        with self._lock:
            text = self.render()
            if not text or (final and text == self._written and not self.tty):
                return
            if self.tty:
                sys.stderr.write("\r" + text + "\033[K" + ("\n" if final else ""))
            else:
                sys.stderr.write(text + "\n")
            sys.stderr.flush()
            self._written = text

    def update(self) -> None:
        """The state changed: on a terminal show it now (elsewhere it waits for the next tick)."""
        if self.tty:
            self._write()

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self._write()

    def close(self) -> None:
        """Stop the ticks and leave the last state on its own line."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=5)
        self._write(final=True)


def check_ranker(settings: SearchSettings) -> None:
    """Refuse (CommandError: one line, exit 2) a ranker the search could not use - an unreadable model, a model
    whose action ids the action set does not have - before any worker starts or any file is written."""
    if settings.search == "gait":
        return
    try:
        make_ranker(settings.ranker, settings.model, settings.ranker_seed, settings.n_actions, settings.oracle_lookahead)
    except RankerError as exc:
        raise CommandError(str(exc)) from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add `plan` to the CLI."""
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
    add_beam_options(p)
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


def run_plan(args: argparse.Namespace) -> int:
    """`snake plan`: one search from the terrain's start state; the result printed, as JSON or to --out."""
    out = Path(args.out) if args.out else None
    if out is not None and out.is_dir():
        raise CommandError(f"--out {out} is a folder")
    try:
        spec = WorldSpec.load(args.terrain, args.seed, args.config_dir)
        settings = SearchSettings.from_config(
            args.planner_config, n_actions=len(spec.actions), search=args.search, depth=args.depth, tier=args.tier,
            beam=args.beam, ranker=args.ranker, model=args.model, explore=args.explore, **beam_settings(args),
            workers=args.workers, backend=args.backend,
            ray_address=args.ray_address, prune=False if args.no_prune else None, candidates=args.candidates)
        settings = dataclasses.replace(settings, model=default_model(settings.model, settings.ranker))
    except (ConfigError, SearchError, TypeError) as exc:
        raise CommandError(str(exc)) from None
    check_ranker(settings)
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
        atomic_write(out, json.dumps(payload, indent=2, allow_nan=False) + "\n")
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
    print(f"evaluations {result.evaluations} (pruned: {pruned}), simulated {result.sim_time_s:.1f} s in all "
          f"(summed over the {result.evaluations} simulations), wall time {result.wall_time_s:.2f} s")
    if result.widened_tiers:
        print(f"widened {result.widened_tiers} stalled tier(s) to {settings.stall_root_beam} first-level actions")
    if result.fallback_tiers:
        print(f"searched {result.fallback_tiers} tier(s) again without the backtrack rule (every branch was pruned)")
    if result.stopped:
        print(f"stopped early: {result.stopped}")
    return 0
