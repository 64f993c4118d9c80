"""What checking every config file against its JSON Schema costs (issue 14): the config loaders of this tree
("new") beside those of another source tree ("old", e.g. a checkout of the commit before the schemas), each
timed in a fresh interpreter, the two trees alternating round by round in one run, so that both see the same
machine load. Reported as new / old ratios of the median.

    python bench/config.py --baseline DIR [--rounds 9]   # writes the "config" section of docs/performance.md
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import REPO, table, write_section  # noqa: E402

# Run in the tree being timed (its own modules and config/ come first on sys.path): ms per call, the mean of n.
PROBE = r'''
import json, time
from snake_sim_node.core.clone import snapshot, spec_from_dict, spec_to_dict, world_from_snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World
from snake_planner_node.core.collect_settings import load_learning_config
from snake_planner_node.core.search.settings import SearchSettings

spec = WorldSpec.load("rubble", 3)
spec_data = json.loads(json.dumps(spec_to_dict(spec)))
world = World(spec)
snap = json.loads(json.dumps(snapshot(world)))
world.close()

def ms(call, n):
    call()
    start = time.perf_counter()
    for _ in range(n):
        call()
    return (time.perf_counter() - start) / n * 1e3

print(json.dumps({
    "WorldSpec.load (5 config files)": ms(lambda: WorldSpec.load("rubble", 3), 20),
    "spec_from_dict (a snapshot's config)": ms(lambda: spec_from_dict(spec_data), 50),
    "world_from_snapshot (a clone)": ms(lambda: world_from_snapshot(snap).close(), 10),
    "SearchSettings.from_config": ms(SearchSettings.from_config, 50),
    "load_learning_config": ms(load_learning_config, 50),
}))
'''


def probe(tree: str) -> dict[str, float]:
    """One fresh interpreter in `tree`: ms per call of each loader."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SNAKE_ATOMIC_SHARE")}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, env=env, capture_output=True, text=True,
                         timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="a source tree of the old code to time beside this one")
    parser.add_argument("--baseline-label", default=None, help="what the baseline tree is (for the report)")
    parser.add_argument("--rounds", type=int, default=9, help="rounds; each times both trees once (default 9)")
    args = parser.parse_args()
    trees = {"new": str(REPO), "old": str(Path(args.baseline).resolve())}
    load = os.getloadavg()[0]
    runs: dict[str, list[dict[str, float]]] = {"new": [], "old": []}
    for _ in range(args.rounds):
        for name, tree in trees.items():
            runs[name].append(probe(tree))
    medians = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for name, rs in runs.items()}
    rows = [[k, f"{medians['old'][k]:.2f}", f"{medians['new'][k]:.2f}", f"{medians['new'][k] / medians['old'][k]:.2f}",
             f"{medians['new'][k] - medians['old'][k]:+.2f}"] for k in medians["new"]]
    markdown = "\n\n".join([
        "## Config schemas (issue 14, `bench/config.py --baseline DIR`)",
        f"`new` is this tree, `old` {args.baseline_label or 'the --baseline tree'}; each loader timed in a fresh "
        f"interpreter per tree, the trees alternating, {args.rounds} rounds, medians (load average "
        f"{load:.1f} at the start). Every config file and a snapshot's copy of the config are now checked "
        "against their JSON Schema (config/schemas/); a clone's world is rebuilt once per tier root per worker.",
        table(rows, ["loader", "old ms", "new ms", "new / old", "new - old ms"]),
    ])
    write_section("config", markdown, {"trees": trees, "rounds": args.rounds, "load_average_at_start": load,
                                       "median_ms": medians, "runs": runs})
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
