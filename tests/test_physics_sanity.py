"""Physical-sanity invariants on the real simulator: a distance the planner is paid for must come from the
snake pushing on the ground. The measured values, for the shipped model and the earlier capsule model side
by side, are in docs/physics.md (bench/physics_sanity.py); the bounds and their reasons are here."""
import numpy as np
import pytest

from snake_sim_node.core import sanity
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

# Bounds (docs/physics.md says how each was measured).
REST_COM_TRAVEL_M = 0.005     # the issue's bound: < 5 mm of COM travel over the last 5 s of 10 s of relax
ENERGY_FLOOR_J = 2e-6         # solver jitter of a resting snake: on the physics as configured (issue 31) <= 1.08e-6 J
                              # over the 55 cases (action 31, its COM still within 6.5 um; the next 2.1e-7 J)
HELD_ENERGY_FLOOR_J = 1e-4    # a held bent pose jitters (contacts, motors): 1-second means up to 2e-5 J measured
HELD_ENERGY_GROWTH = 1.1      # ... and one held pose chatters steadily at 1.5e-4 J (+4 % over 4 s; docs/physics.md)
PUSH_STOP_SPEED = 0.005       # m/s, "stopped", 1 s after a 0.2 m/s lateral push


def _sequences(count: int = 20, seed: int = 2024) -> list[list[int]]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 35, size=int(rng.integers(4, 11))).tolist() for _ in range(count)]


@pytest.fixture(scope="module")
def world():
    with World(WorldSpec.load("flat", 0)) as w:
        yield w


def _assert_settles(world: World, what: str) -> None:
    s = sanity.settle(world, seconds=10.0, window_s=5.0)
    assert s.com_travel_m < REST_COM_TRAVEL_M, f"{what}: COM moved {s.com_travel_m * 1e3:.2f} mm in the last 5 s of relax"
    assert s.energy_end_j <= max(s.energy_window_start_j, ENERGY_FLOOR_J), \
        f"{what}: kinetic energy grew from {s.energy_window_start_j:.2e} J to {s.energy_end_j:.2e} J while relaxed"


@pytest.mark.reliability("physics: at rest stays at rest", "every action then 10 s relax: COM < 5 mm in the last 5 s, energy not growing")
def test_after_each_action_a_relaxed_snake_lies_still(world):
    for action_id in range(len(world.spec.actions.actions)):
        world.reset()
        world.run_action(action_id)
        _assert_settles(world, f"action {action_id}")


@pytest.mark.reliability("physics: at rest stays at rest", "20 random 4-10 action sequences then 10 s relax: COM < 5 mm, energy not growing")
def test_after_random_sequences_a_relaxed_snake_lies_still(world):
    for seq in _sequences():
        world.reset()
        world.run_sequence(seq)
        _assert_settles(world, f"sequence {seq}")


def test_the_issue_sequence_no_longer_drifts(world):
    """The reported case: head turns, relax, front lift, then 16 relax actions drifted +0.20 m."""
    world.reset()
    world.run_sequence([3, 4, 0, 25])
    before = world.metrics().mean_y
    world.run_sequence([0] * 16)
    assert abs(world.metrics().mean_y - before) < 0.005


@pytest.mark.reliability("physics: no energy from nowhere", "targets held 6 s: mean kinetic energy of the last second <= 1.1 x that of the second after 1 s (or a 1e-4 J jitter floor), flat and rubble")
@pytest.mark.parametrize("terrain,seed", [("flat", 0), ("rubble", 3), ("rubble", 17)])
def test_held_targets_create_no_energy(terrain, seed):
    """Kinetic energy may rise for a real reason while targets are held (a lifted pose tips over: the fine
    1/480 s reference does the same), but it must die out: no pump keeps a held snake moving."""
    with World(WorldSpec.load(terrain, seed)) as w:
        rate = int(w.spec.physics.control_rate)
        for seq in [[a] for a in range(0, 35, 2)] + _sequences(4, seed=seed):
            w.reset()
            w.run_sequence(seq)
            kinetic, _ = sanity.held_energy(w, seconds=6.0, after_s=1.0)
            first, last = float(kinetic[:rate].mean()), float(kinetic[-rate:].mean())
            assert last <= max(HELD_ENERGY_GROWTH * first, HELD_ENERGY_FLOOR_J), \
                f"{terrain} {seed} after {seq}: mean kinetic energy {first:.2e} J in the second after 1 s, {last:.2e} J in the last"


@pytest.mark.reliability("physics: a push dies out", "a 0.2 m/s lateral push on the relaxed snake stops within 1 s")
def test_a_lateral_push_dies_out(world):
    world.reset()
    speed, slid = sanity.push(world, lateral_speed=0.2, seconds=1.0)
    assert speed < PUSH_STOP_SPEED, f"still moving at {speed:.3f} m/s after 1 s"
    assert slid < 0.1


def test_sidewinding_still_travels_and_both_ways(world):
    left = [world.spec.actions.by_name(f"sidewind_left_{k}").id for k in range(4)]
    right = [world.spec.actions.by_name(f"sidewind_right_{k}").id for k in range(4)]
    world.reset()
    forward = sanity.lateral_travel(world, left * 4)        # 4 gait cycles
    world.reset()
    backward = sanity.lateral_travel(world, right * 4)
    length = world.robot.body_length * world.robot.body_count
    # Earned by pushing: between 0.1 and 0.5 snake lengths per cycle (docs/physics.md compares this).
    assert 0.1 * 4 * length < forward < 0.5 * 4 * length, forward
    assert -0.5 * 4 * length < backward < -0.1 * 4 * length, backward


def _bodies_on_top(world: World, top: float, y_near: float, y_far: float) -> set[int]:
    p = world.body_positions()
    half = world.robot.body_half_width
    return set(np.flatnonzero((p[:, 2] > top + 0.8 * half) & (p[:, 1] > y_near + 0.02) & (p[:, 1] < y_far)).tolist())


def _continuations_reaching(world: World, approach: list[int], first: list[int], second: list[int], top: float,
                            y_near: float, y_far: float, bodies: set[int]) -> int:
    """How many two-action continuations after `approach` leave one of `bodies` resting on the obstacle."""
    world.reset()
    world.run_sequence(approach)
    base = world.save()
    hits = 0
    for a in first:
        for b in second:
            world.restore(base)
            world.run_sequence([a, b])
            world.hold(1.0)
            hits += bool(_bodies_on_top(world, top, y_near, y_far) & bodies)
    base.release()
    return hits


def _obstacle(world: World) -> tuple[float, float, float]:
    """(top height, near edge y, far edge y) of the terrain's single rock (step or big rock)."""
    (rock,) = world.spec.terrain.rocks
    return rock.height, rock.y - rock.size_y / 2, rock.y + rock.size_y / 2


def test_the_tail_can_be_lifted_onto_a_step():
    """The paper's step climbing: after sidewinding up to the edge, tail_up_and_over and one more action
    leave the tail resting on the step (several such continuations, not one lucky one)."""
    with World(WorldSpec.load("step", 0)) as w:
        over = w.spec.actions.by_name("tail_up_and_over").id
        top, near, far = _obstacle(w)
        hits = _continuations_reaching(w, [15, 16, 17, 18], [over], list(range(35)), top, near, far, {8, 9})
        assert hits >= 3, hits


def test_the_centre_can_be_lifted_onto_a_big_rock():
    """The paper's big rock: against the rock, one action then arch_center leaves a centre body on top."""
    with World(WorldSpec.load("big_rock", 0)) as w:
        arch = w.spec.actions.by_name("arch_center").id
        top, near, far = _obstacle(w)
        hits = _continuations_reaching(w, [15, 16, 17, 18, 15], list(range(35)), [arch], top, near, far, {3, 4, 5, 6})
        assert hits >= 1, hits


def test_the_physics_benchmark_measures_with_this_code():
    """bench/physics_sanity.py (the source of docs/physics.md) imports and measures with this tree's code: it failed
    with an ImportError for a whole layout change unnoticed (issue 29). Its measuring function on one case."""
    import importlib.util

    from conftest import REPO

    spec = importlib.util.spec_from_file_location("physics_sanity_bench", REPO / "bench" / "physics_sanity.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.ENERGY_FLOOR_J == ENERGY_FLOOR_J    # one floor, the test's and the page's
    assert bench.sequences(3, 2024) == _sequences(3, 2024)
    with World(bench.spec_for("flat", 0)) as w:
        assert 0.3 < sanity.lateral_travel(w, bench.LEFT * 2) < 0.8   # 0.494 m measured (2 gait cycles)
