"""Terrains: seeded rubble identical across processes, exact height query checked against PyBullet rays."""
import json
import subprocess
import sys

import numpy as np
import pytest

from snake_config.loader import ConfigError
from snake_sim_node.core.terrain import TerrainLibrary

from conftest import REPO


def test_all_four_terrains_exist():
    assert set(TerrainLibrary.load().names) >= {"flat", "step", "big_rock", "rubble"}


def test_rubble_same_seed_same_field_in_another_process():
    here = TerrainLibrary.load().make("rubble", 1234).to_dict()
    code = ("import json; from snake_sim_node.core.terrain import TerrainLibrary; "
            "print(json.dumps(TerrainLibrary.load().make('rubble', 1234).to_dict()))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == here
    assert len(here["rocks"]) > 10


def test_different_seeds_give_different_fields():
    lib = TerrainLibrary.load()
    assert lib.make("rubble", 1).rocks != lib.make("rubble", 2).rocks


def test_rubble_keeps_the_start_zone_clear_and_respects_its_ranges():
    lib = TerrainLibrary.load()
    spec = lib.definitions["rubble"]
    for seed in range(5):
        for rock in lib.make("rubble", seed).rocks:
            assert spec["y_range"][0] <= rock.y <= spec["y_range"][1]
            assert spec["height_range"][0] <= rock.height <= spec["height_range"][1]


def test_height_query_matches_pybullet_ray_casts():
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    spec = WorldSpec.load("rubble", 5)
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(-0.8, 0.8, 400), rng.uniform(0.1, 2.5, 400)
    with World(spec) as world:
        hits = world.client.rayTestBatch([[x, y, 1.0] for x, y in zip(xs, ys)], [[x, y, -0.1] for x, y in zip(xs, ys)])
        ray_heights = np.array([h[3][2] for h in hits])
    heights = spec.terrain.height(xs, ys)
    # PyBullet's collision margin rounds box edges by a fraction of a millimetre: compare away from edges
    eps = 0.002
    interior = np.all([spec.terrain.height(xs + dx, ys + dy) == heights
                       for dx in (-eps, eps) for dy in (-eps, eps)], axis=0)
    assert np.count_nonzero(interior) > 380
    assert np.count_nonzero(heights[interior] > 0) > 20          # the sample does hit rocks
    assert np.max(np.abs(heights[interior] - ray_heights[interior])) < 1e-4


def test_step_height_profile():
    step = TerrainLibrary.load().make("step")
    assert step.height(0.0, 0.1) == 0.0
    assert step.height(0.0, 0.3) == pytest.approx(0.03)


@pytest.mark.reliability("config: terrain", "unknown terrain or bad seed: ConfigError")
@pytest.mark.parametrize("name, seed, message", [("moon", 0, "unknown terrain"), ("rubble", -1, "seed"),
                                                 ("rubble", 2**40, "seed"), ("rubble", 1.5, "seed")])
def test_bad_terrain_or_seed(name, seed, message):
    with pytest.raises(ConfigError, match=message):
        TerrainLibrary.load().make(name, seed)


def test_rubble_long_is_rubble_all_the_way():
    """Issue 30's board: rocks in every half metre of y up to 6.5 m (a 60-action plan ends near 5 m), none
    taller than the body, the same field for the same seed."""
    from snake_sim_node.core.spec import WorldSpec

    spec = WorldSpec.load("rubble_long", 9000)
    rocks = spec.terrain.rocks
    ys = np.array([r.y for r in rocks])
    for start in np.arange(0.5, 6.5, 0.5):
        assert np.count_nonzero((ys >= start) & (ys < start + 0.5)) >= 3, f"no rubble in y {start:.1f}..{start + 0.5:.1f}"
    assert max(r.height for r in rocks) <= 2 * spec.robot.body_half_width + 1e-12
    assert [(r.x, r.y) for r in WorldSpec.load("rubble_long", 9000).terrain.rocks] == [(r.x, r.y) for r in rocks]
