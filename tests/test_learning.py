"""Training data files, per-action SVM models and the SVM ranker; collection on the real simulator."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, run_snake
from snake_planner_node.core.collect import collect
from snake_planner_node.core.collect_field import rollout_field
from snake_planner_node.core.collect_settings import CollectSettings, load_learning_config
from snake_planner_node.core.dataset import (DataError, check_columns, data_reward, load_dataset, load_shard, make_columns,
                                        save_shard)
from snake_planner_node.core.features import FEATURE_COUNT, FEATURE_NAMES, FeatureSetError, state_features
from snake_planner_node.core.models import MODEL_VERSION, ActionModels, ModelError
from snake_planner_node.core.training import TrainSettings, fit, fit_dataset, fit_prior, node_relative
from snake_planner_node.core.svm_ranker import SvmRanker
from snake_sim_node.core.reward import RewardSettings

N_ACTIONS = 35


def synthetic_columns(rows: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    c = make_columns(rows)
    c["features"][:] = rng.normal(size=(rows, FEATURE_COUNT))
    c["action"][:] = rng.integers(0, N_ACTIONS, rows)
    c["previous_action"][:] = rng.integers(-1, N_ACTIONS, rows)
    c["node_reward"][:] = rng.normal(size=rows)
    c["reward_after"][:] = rng.normal(size=rows)
    c["pruned"][:] = rng.random(rows) < 0.1
    c["node"][:] = np.arange(rows) // 7
    c["field_seed"][:] = 42
    return c


# --- data files ---------------------------------------------------------------------------------------

@pytest.mark.reliability("data files", "bad data shards refused with the reason")
def test_shard_round_trip_and_bad_shards(tmp_path):
    columns = synthetic_columns(50)
    path = tmp_path / "field_42.npz"
    save_shard(path, columns)
    back = load_shard(path)
    for name, array in columns.items():
        np.testing.assert_array_equal(back[name], array)
        assert back[name].dtype == array.dtype
    # an independent reader sees plain arrays
    with np.load(path, allow_pickle=False) as data:
        assert data["features"].shape == (50, FEATURE_COUNT) and str(data["schema"]) == "snake_atomic/training_data@1"
    truncated = tmp_path / "field_43.npz"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DataError, match="not a readable data shard"):
        load_shard(truncated)
    bad = dict(columns, features=columns["features"][:, :90])
    with pytest.raises(DataError, match="column features has shape"):
        check_columns(bad)
    with pytest.raises(DataError, match="missing columns reward_after"):
        check_columns({k: v for k, v in columns.items() if k != "reward_after"})
    nan = {k: v.copy() for k, v in columns.items()}
    nan["features"][3, 5] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        save_shard(tmp_path / "field_44.npz", nan)
    assert not (tmp_path / "field_44.npz").exists()


def test_shards_from_before_the_remaining_column_get_it_from_the_collection_settings(tmp_path):
    """`remaining` (actions left in the tier) is derived as tier - depth + 1 for older tiered shards."""
    from snake_planner_node.core.dataset import write_json

    columns = synthetic_columns(20)
    columns["depth"][:] = np.arange(20) % 3 + 1
    old = {k: v for k, v in columns.items() if k not in ("remaining", "terrain_ahead")}
    np.savez(tmp_path / "field_42.npz", schema=np.array("snake_atomic/training_data@1"), **old)
    write_json(tmp_path / "provenance.json", {"schema": "snake_atomic/training_data@1", "fields_done": [42],
                                              "settings": {"mode": "tiered", "tier": 3}})
    data = load_dataset(tmp_path)
    np.testing.assert_array_equal(data.columns["remaining"], 3 - columns["depth"] + 1)
    assert data.feature_matrix("extended_tier")[:, 165].tolist() == (columns["depth"] == 3).astype(float).tolist()
    # nor the terrain ahead: that one cannot be derived, so the feature set that needs it refuses the rows
    assert np.all(np.isnan(data.columns["terrain_ahead"]))
    with pytest.raises(FeatureSetError, match="collect it again"):
        data.feature_matrix("extended_terrain")


def test_a_field_is_its_terrain_and_seed_so_two_boards_with_the_same_seeds_train_together(tmp_path):
    """Every terrain numbers its fields from the same seeds: folders of two terrains that share seeds train as
    distinct fields (a node groups only its own field's rows), while the same field twice is refused by name."""
    from snake_planner_node.core.dataset import write_json
    from snake_cli.learn_run import load_data
    from snake_cli.common import CommandError

    def folder(name: str, terrain: str | None, stored: bool) -> Path:
        columns = synthetic_columns(70, seed=len(name))
        if stored:
            columns["terrain"][:] = terrain
        (tmp_path / name).mkdir()
        save_shard(tmp_path / name / "field_42.npz", columns)
        settings = {"mode": "tiered", "tier": 2} | ({"terrain": terrain} if terrain else {})
        write_json(tmp_path / name / "provenance.json", {"schema": "snake_atomic/training_data@1",
                                                        "fields_done": [42], "settings": settings})
        return tmp_path / name

    rubble = folder("rubble", "rubble", stored=True)
    old = folder("old", None, stored=False)                  # before the column: the collection's terrain, rubble
    long = folder("long", "rubble_long", stored=False)       # before the column, another terrain
    assert load_dataset(old).fields == [("rubble", 42)] and load_dataset(long).fields == [("rubble_long", 42)]
    data = load_data([str(rubble), str(long)])
    assert data.fields == [("rubble", 42), ("rubble_long", 42)] and data.field_seeds == [42]
    groups = data.node_groups()
    assert len(groups) == 2 * 10                             # 10 nodes of 7 rows in each field, never merged
    for rows in groups:
        assert len(rows) == 7 and len(set(data.columns["terrain"][rows].tolist())) == 1
        assert len(set(data.columns["node"][rows].tolist())) == 1
    with pytest.raises(CommandError, match="share fields .*: rubble 42"):
        load_data([str(rubble), str(old)])


def test_collect_resumes_after_interruption(tmp_path):
    """Interrupted after the first field, a rerun collects only the rest; the data equals one uninterrupted run."""
    settings = CollectSettings(mode="rollout", depth=1, epsilon=0.5)
    seeds = [1000, 1001]
    seen: list[int] = []

    def interrupt(seed: int, info: dict) -> None:
        seen.append(seed)
        raise KeyboardInterrupt

    folder = tmp_path / "data"
    with pytest.raises(KeyboardInterrupt):
        collect(folder, settings, seeds, workers=1, on_field=interrupt)
    provenance = json.loads((folder / "provenance.json").read_text())
    assert provenance["fields_done"] == [1000] and provenance["field_seeds"] == seeds
    assert (folder / "field_1000.npz").exists() and not (folder / "field_1001.npz").exists()
    first_shard = (folder / "field_1000.npz").read_bytes()

    seen.clear()
    collect(folder, settings, seeds, workers=1, on_field=lambda seed, info: seen.append(seed))
    assert seen == [1001]                                        # field 1000 was not run again
    assert (folder / "field_1000.npz").read_bytes() == first_shard
    data = load_dataset(folder)
    assert len(data) == 2 * N_ACTIONS and data.field_seeds == seeds
    assert sorted(data.columns["action"][data.columns["field_seed"] == 1001].tolist()) == list(range(N_ACTIONS))
    assert np.all(data.columns["previous_action"] == -1)         # depth 1: every node is a start node
    # the same rows as one uninterrupted collection (deterministic per field)
    columns, info = rollout_field(1001, settings)
    np.testing.assert_array_equal(data.columns["reward_after"][data.columns["field_seed"] == 1001], columns["reward_after"])
    assert info["evaluations"] == N_ACTIONS + 1
    # a different setting in the same folder is refused; nothing is written
    with pytest.raises(DataError, match="other settings"):
        collect(folder, CollectSettings(mode="rollout", depth=2), seeds, workers=1)
    assert json.loads((folder / "provenance.json").read_text())["fields_done"] == seeds


def test_tiered_collection_records_every_expansion(tmp_path):
    """Mode tiered: the search's own samples, one row per simulated action, pruned rows flagged."""
    settings = CollectSettings(mode="tiered", depth=2, tier=1)
    provenance = collect(tmp_path / "tiered", settings, [1002], workers=1)
    info = provenance["fields"]["1002"]
    data = load_dataset(tmp_path / "tiered")
    assert len(data) == info["evaluations"] == 2 * N_ACTIONS       # greedy tiers: every node fully expanded
    assert int(data.columns["pruned"].sum()) == sum(info["pruned"].values())
    assert sorted(set(data.columns["node"].tolist())) == [0, 1]
    second = data.columns["node"] == 1
    assert np.all(data.columns["previous_action"][second] == info["path"][0])
    # the terrain ahead of the start node is the start state's, as a fresh world computes it
    from snake_planner_node.core.features import terrain_ahead
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World
    with World(WorldSpec.load("rubble", 1002)) as world:
        np.testing.assert_allclose(data.columns["terrain_ahead"][~second], np.tile(terrain_ahead(world), (N_ACTIONS, 1)),
                                   atol=1e-12)
    assert np.all(np.isfinite(data.columns["terrain_ahead"])) and data.feature_matrix("extended_terrain").shape[1] == 187
    assert provenance["settings"] == {"mode": "tiered", "terrain": "rubble", "depth": 2, "tier": 1, "prune": True, "seed": 0}


def test_rollout_rows_describe_the_outcomes():
    """Each row's outcome is what the simulator gives for that action from that node's state."""
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World

    settings = CollectSettings(mode="rollout", depth=2, epsilon=0.0)
    columns, info = rollout_field(1003, settings)
    assert len(columns["action"]) == 2 * N_ACTIONS
    second = columns["node"] == 1
    chosen = info["path"][0]
    assert np.all(columns["previous_action"][second] == chosen)
    # epsilon 0: the path takes the best unpruned action (ties by id)
    first = ~second
    alive = first & ~columns["pruned"]
    best = np.flatnonzero(alive)[np.argmax(columns["reward_after"][alive])]
    assert chosen == columns["action"][best]
    with World(WorldSpec.load("rubble", 1003)) as world:
        np.testing.assert_allclose(columns["features"][0], state_features(world), atol=1e-9)
        m = world.run_action(chosen)
        np.testing.assert_allclose(columns["features"][second][0], state_features(world), atol=1e-9)
        assert columns["reward_after"][best] == pytest.approx(m.reward, abs=1e-9)
        assert np.all(columns["node_reward"][second] == pytest.approx(m.reward, abs=1e-9))


# --- models -------------------------------------------------------------------------------------------

def separable(n_states: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States X (n, 94) and the true improvement (n, 35) of every action from each: an exact linear function
    of 3 of the features per action (the rest are distractors of different spreads)."""
    rng = np.random.default_rng(seed)
    weights = np.random.default_rng(99)
    W = np.zeros((N_ACTIONS, FEATURE_COUNT))
    for a in range(N_ACTIONS):
        W[a, weights.choice(FEATURE_COUNT, 3, replace=False)] = weights.normal(size=3)
    b = np.random.default_rng(98).normal(size=N_ACTIONS)
    scale = np.random.default_rng(97).uniform(0.5, 2.0, FEATURE_COUNT)
    X = rng.normal(size=(n_states, FEATURE_COUNT)) * scale + 0.5
    return X, X @ W.T + b


def as_rows(X: np.ndarray, truth: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row per (state, action), like collected data; rows within `margin` of 0 left out (separable)."""
    rows_X = np.repeat(X, N_ACTIONS, axis=0)
    actions = np.tile(np.arange(N_ACTIONS), len(X))
    value = truth.ravel()
    keep = np.abs(value) > margin
    return rows_X[keep], actions[keep], value[keep]


@pytest.fixture(scope="module")
def trained() -> tuple[ActionModels, ActionModels, np.ndarray, np.ndarray]:
    X, truth = separable(300, seed=1)
    rows, actions, value = as_rows(X, truth, 0.3)
    clf = fit(rows, actions, value > 0, TrainSettings(kind="classify", samples_per_action=0, C=100.0))
    reg = fit(*as_rows(X, truth, -1.0), TrainSettings(kind="regress", samples_per_action=0, C=100.0))
    return clf, reg, X, truth


def test_separable_data_gives_a_perfect_ranker(trained):
    clf, reg, X, truth = trained
    rows, actions, value = as_rows(X, truth, 0.3)
    assert np.array_equal(clf.predict(rows, actions), value > 0)      # every training row classified right
    for models in (clf, reg):
        ranker = SvmRanker(models)
        for x, t in zip(X, truth):
            position = {a: i for i, a in enumerate(ranker.order(x, range(N_ACTIONS)))}
            positives = np.flatnonzero(t > 0.3)
            negatives = np.flatnonzero(t < -0.3)
            # every improving action is ranked above every worsening one
            assert max(position[a] for a in positives) < min(position[a] for a in negatives)
    # the regression generalises: on new states the truly best action is ranked first
    X_new, truth_new = separable(50, seed=7)
    ranker = SvmRanker(reg)
    chosen = np.array([ranker.order(x, range(N_ACTIONS))[0] for x in X_new])
    best = truth_new.max(axis=1)
    assert np.all(truth_new[np.arange(50), chosen] > best - 0.01), best - truth_new[np.arange(50), chosen]


def test_sampling_normalisation_and_penalties():
    X, actions, value = as_rows(*separable(200, seed=2), margin=0.0)
    m = fit(X, actions, value > 0, TrainSettings(samples_per_action=50))
    record = m.provenance_records()[-1]
    assert set(record["rows"].values()) == {50}
    assert m.mean.shape == (N_ACTIONS, FEATURE_COUNT) and np.all(m.scale > 0)
    assert np.abs(m.mean).max() > 0.1                       # normalised: per-action means stored
    raw = fit(X, actions, value > 0, TrainSettings(samples_per_action=50, normalise=False))
    assert np.all(raw.mean == 0) and np.all(raw.scale == 1) and not raw.normalised
    # a heavier false-negative penalty predicts more positives
    noisy = (value + np.random.default_rng(3).normal(scale=20, size=len(value))) > 0
    low = fit(X, actions, noisy, TrainSettings(samples_per_action=0, fn_penalty=0.2))
    high = fit(X, actions, noisy, TrainSettings(samples_per_action=0, fn_penalty=5.0))
    assert high.predict(X, actions).mean() > low.predict(X, actions).mean() + 0.2
    with pytest.raises(ValueError, match="C must be a positive"):
        TrainSettings(C=0.0)
    with pytest.raises(ValueError, match="kind must be"):
        TrainSettings(kind="forest")


def test_model_round_trip(tmp_path, trained):
    clf = trained[0]
    path = tmp_path / "m.npz"
    clf.save(path)
    back = ActionModels.load(path)
    for name in ("weights", "bias", "mean", "scale", "action_ids"):
        np.testing.assert_array_equal(getattr(back, name), getattr(clf, name))
    assert back.kind == "classify" and back.provenance == clf.provenance
    X = np.random.default_rng(5).normal(size=(10, FEATURE_COUNT))
    np.testing.assert_allclose(back.scores(X), clf.scores(X))
    # an independent reader: plain arrays, no pickles
    with np.load(path, allow_pickle=False) as data:
        assert data["weights"].shape == (N_ACTIONS, FEATURE_COUNT) and data["bias"].shape == (N_ACTIONS,)
        assert list(data["feature_names"]) == FEATURE_NAMES and int(data["version"]) == MODEL_VERSION and str(data["feature_set"]) == "paper"
        assert all(isinstance(json.loads(p), dict) for p in data["provenance"])
    assert SvmRanker.from_file(path).order(X[0], [3, 1, 2]) == SvmRanker(clf).order(X[0], [3, 1, 2])


def test_a_fourier_basis_ranks_an_interaction_a_linear_model_cannot(tmp_path):
    """Which half of the actions is better depends on the sign of f0 * f1 (an interaction, like "phase 2 after
    phase 1"): the per-action linear SVMs rank at chance; on the basis's random Fourier features (an approximate
    RBF-kernel SVM, still one linear SVM per action) they rank it; the basis is kept in the file as plain arrays."""
    from sklearn.kernel_approximation import RBFSampler

    from snake_planner_node.core.basis import BasisError
    from snake_planner_node.core.training import fit_fourier_basis

    rng = np.random.default_rng(11)

    def states(n: int) -> tuple[np.ndarray, np.ndarray]:
        X = np.zeros((n, FEATURE_COUNT))
        X[:, :2] = rng.uniform(-1, 1, size=(n, 2))
        sign = np.where(np.arange(N_ACTIONS) % 2 == 0, 1.0, -1.0)
        return X, np.outer(X[:, 0] * X[:, 1], sign)       # even actions win where f0 * f1 > 0
    X, truth = states(300)
    rows, actions, value = as_rows(X, truth, -1.0)
    plain = TrainSettings(kind="regress", samples_per_action=0, C=1.0, target_scaling="node_rank")
    rich = TrainSettings(**{**plain.to_dict(), "basis_components": 300, "basis_gamma": 0.5})
    linear, kernel = fit(rows, actions, value, plain), fit(rows, actions, value, rich)
    X_new, truth_new = states(200)

    def right(models: ActionModels) -> float:
        ranker = SvmRanker(models)
        firsts = np.array([ranker.order(x, range(N_ACTIONS))[0] for x in X_new])
        return float(np.mean(truth_new[np.arange(len(X_new)), firsts] > 0))
    assert right(linear) < 0.7 and right(kernel) > 0.9, (right(linear), right(kernel))
    assert kernel.basis.outputs == FEATURE_COUNT + 300 and kernel.weights.shape == (N_ACTIONS, FEATURE_COUNT + 300)
    # phi is scikit-learn's RBFSampler map (the features first), applied at scoring time with numpy only
    b = kernel.basis
    sampler = RBFSampler(gamma=0.5, n_components=300, random_state=0).fit((rows - b.center) / b.spread)
    np.testing.assert_allclose(b.transform(X_new)[:, FEATURE_COUNT:], sampler.transform((X_new - b.center) / b.spread),
                               atol=1e-12)
    np.testing.assert_array_equal(b.transform(X_new)[:, :FEATURE_COUNT], X_new)
    # the file holds it; scores, decision_function and the ranker agree after a round trip
    path = tmp_path / "kernel.npz"
    kernel.save(path)
    back = ActionModels.load(path)
    np.testing.assert_array_equal(back.basis.weights, b.weights)
    np.testing.assert_allclose(back.scores(X_new[:5]), kernel.scores(X_new[:5]))
    np.testing.assert_allclose(back.decision_function(X_new[:5], np.arange(5)),
                               kernel.scores(X_new[:5])[np.arange(5), np.arange(5)])
    assert SvmRanker.from_file(path).order(X_new[0], range(N_ACTIONS)) == SvmRanker(kernel).order(X_new[0], range(N_ACTIONS))
    with np.load(path, allow_pickle=False) as data:
        assert data["basis_weights"].shape == (FEATURE_COUNT, 300) and data["basis_offset"].shape == (300,)
    with pytest.raises(ModelError, match="a partial basis"):
        ActionModels.load(_rewrite(path, tmp_path / "partial.npz", basis_offset=None))
    with pytest.raises(ModelError, match="basis arrays do not fit"):
        ActionModels.load(_rewrite(path, tmp_path / "misfit.npz", basis_offset=np.zeros(299)))
    with pytest.raises(ModelError, match="weights has shape"):
        ActionModels.load(_rewrite(path, tmp_path / "nobasis.npz", basis_center=None, basis_spread=None,
                                   basis_weights=None, basis_offset=None))
    with pytest.raises(BasisError, match="components must be positive"):
        fit_fourier_basis(X, 0, 0.5, 0)
    with pytest.raises(ValueError, match="basis_gamma must be a positive"):
        TrainSettings(basis_components=10, basis_gamma=0.0)


def _rewrite(src: Path, dst: Path, **changes) -> Path:
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        arrays.pop(k)
    np.savez(dst, **arrays)
    return dst


@pytest.mark.reliability("model files", "missing / truncated / pickle / wrong shape / future version / NaN: ModelError")
def test_bad_model_files_are_refused(tmp_path, trained):
    good = tmp_path / "good.npz"
    trained[0].save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:1000])
    cases = {
        "no such model file": tmp_path / "missing.npz",
        "not a readable model file": truncated,
        "pickled objects": _rewrite(good, tmp_path / "pickle.npz", provenance=np.array([{"run": "code"}], dtype=object)),
        "weights has shape": _rewrite(good, tmp_path / "shape.npz", weights=np.zeros((35, 90))),
        "newer than this code": _rewrite(good, tmp_path / "future.npz", version=np.array(MODEL_VERSION + 1)),
        "feature set 'bogus' unknown": _rewrite(good, tmp_path / "set.npz", feature_set=np.array("bogus")),
        "are not this code's 165 'extended' features": _rewrite(good, tmp_path / "mismatch.npz", feature_set=np.array("extended")),
        "action_ids must be below": _rewrite(good, tmp_path / "hugeid.npz", action_ids=np.arange(35) + 10**12),
        "feature order differs": _rewrite(good, tmp_path / "names.npz", feature_names=np.array(FEATURE_NAMES[::-1])),
        "missing weights": _rewrite(good, tmp_path / "nokey.npz", weights=None),
        "non-finite": _rewrite(good, tmp_path / "nan.npz", bias=np.full(35, np.nan)),
        "schema": _rewrite(good, tmp_path / "schema.npz", schema=np.array("someone/else")),
    }
    text = tmp_path / "text.npz"
    text.write_text("weights = 1\n")
    cases["not a readable model file "] = text
    for message, path in cases.items():
        with pytest.raises(ModelError, match=message.strip()):
            ActionModels.load(path)
    # a good file of another feature set than the caller needs is refused, naming both
    with pytest.raises(ModelError, match="uses the 'paper' feature set, 'extended' was asked for"):
        SvmRanker.from_file(good, expect_features="extended")
    # a real pickle file under a model name
    import pickle
    pkl = tmp_path / "pickle.pkl.npz"
    pkl.write_bytes(pickle.dumps({"weights": np.zeros((35, 94))}))
    with pytest.raises(ModelError):
        ActionModels.load(pkl)
    assert zipfile.is_zipfile(good)


def test_svm_ranker_on_the_simulator(tmp_path, trained, flat_world):
    """rank(world) ranks by the world's features; ties and unknown actions go by id; picklable arrays only."""
    import pickle
    ranker = SvmRanker(trained[1])
    from snake_planner_node.core.svm_ranker import no_op_actions
    f = state_features(flat_world)
    by_score = ranker.order(f, range(N_ACTIONS))
    noop = no_op_actions(flat_world, range(N_ACTIONS))
    assert ranker.rank(flat_world, None, range(N_ACTIONS)) == [a for a in by_score if a not in noop] + [a for a in by_score if a in noop]
    assert sorted(ranker.rank(flat_world, 3, [5, 9, 2])) == [2, 5, 9]
    copy = pickle.loads(pickle.dumps(ranker))
    assert copy.rank(flat_world, None, range(N_ACTIONS)) == ranker.rank(flat_world, None, range(N_ACTIONS))
    assert all(isinstance(v, (np.ndarray, str)) or (isinstance(v, tuple) and all(isinstance(a, np.ndarray) for a in v))
               for v in vars(ranker).values())     # plain arrays only (the basis: a tuple of them, empty here)
    # a model of a few actions only: the others come last, by id
    few = ActionModels(kind="classify", weights=np.zeros((2, FEATURE_COUNT)), bias=np.array([0.5, 1.0]),
                       mean=np.zeros((2, FEATURE_COUNT)), scale=np.ones((2, FEATURE_COUNT)), action_ids=np.array([7, 4]))
    assert SvmRanker(few).order(f, [0, 4, 7, 9]) == [4, 7, 0, 9]
    equal = ActionModels(kind="classify", weights=np.zeros((3, FEATURE_COUNT)), bias=np.zeros(3),
                         mean=np.zeros((3, FEATURE_COUNT)), scale=np.ones((3, FEATURE_COUNT)), action_ids=np.array([2, 0, 1]))
    assert SvmRanker(equal).order(f, [2, 1, 0]) == [0, 1, 2]


def test_learning_config_seeds_are_disjoint():
    config = load_learning_config()
    train = range(config["training_seeds"]["start"], config["training_seeds"]["start"] + config["training_seeds"]["count"])
    held = range(config["held_out_seeds"]["start"], config["held_out_seeds"]["start"] + config["held_out_seeds"]["count"])
    assert not set(train) & set(held)


# --- the commands -------------------------------------------------------------------------------------

def test_the_reward_of_the_labels_is_recorded_and_two_rewards_never_mix(tmp_path):
    """Every label is a reward: the collection records which one, a resume under another reward is refused, and
    `snake train` refuses data folders labelled with different rewards."""
    settings = CollectSettings(mode="rollout", depth=1, epsilon=0.5)
    hinge, paper = tmp_path / "hinge", tmp_path / "paper"
    collect(hinge, settings, [1000], workers=1)
    recorded = json.loads((hinge / "provenance.json").read_text())["reward"]
    assert recorded == data_reward({"reward": RewardSettings.load().to_dict()})
    other = {"form": "paper" if recorded["form"] == "hinge" else "hinge", "c_des": recorded["c_des"]}
    before = (hinge / "provenance.json").read_text()
    provenance = json.loads(before)
    provenance["reward"] = other
    (hinge / "provenance.json").write_text(json.dumps(provenance))
    with pytest.raises(DataError, match="labelled with another reward"):
        collect(hinge, settings, [1000, 1001], workers=1)
    assert not (hinge / "field_1001.npz").exists()
    (hinge / "provenance.json").write_text(before)
    collect(paper, settings, [1001], workers=1)
    provenance = json.loads((paper / "provenance.json").read_text())
    provenance["reward"] = other
    (paper / "provenance.json").write_text(json.dumps(provenance))
    r = run_snake("train", "--data", str(hinge), "--data", str(paper), "--out", str(tmp_path / "m.npz"))
    assert r.returncode == 2 and "labelled with different rewards" in r.stderr
    assert not (tmp_path / "m.npz").exists()
    assert data_reward({}) == {"form": "paper", "c_des": 3.0}      # data from before the reward was recorded


def test_collect_and_train_commands(tmp_path):
    data = tmp_path / "data"
    r = run_snake("collect", "--mode", "rollout", "--fields", "2", "--depth", "1", "--workers", "2", "--out", str(data), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["rows"] == 2 * N_ACTIONS and out["fields_done"] == [1000, 1001]
    model = tmp_path / "m.npz"
    r = run_snake("train", "--data", str(data), "--out", str(model), "--samples-per-action", "1000", "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["rows_per_action_min"] == result["rows_per_action_max"] == 2
    loaded = ActionModels.load(model)
    records = loaded.provenance_records()
    assert records[0]["field_seeds"] == [1000, 1001] and records[0]["collect_settings"][0]["mode"] == "rollout"
    assert records[-1]["step"] == "train" and records[-1]["settings"]["samples_per_action"] == 1000


@pytest.mark.parametrize("args, message", [
    (["collect", "--fields", "0", "--out", "x"], "expected a positive integer"),
    (["collect", "--fields", "1", "--depth", "5", "--tier", "3", "--out", "{tmp}/x"], "not a multiple of tier"),
    (["collect", "--fields", "3", "--seed", "1199", "--out", "{tmp}/x"], "outside the training range"),
    (["collect", "--fields", "1", "--mode", "rollout", "--epsilon", "2", "--out", "x"], "expected a number in [0, 1]"),
    (["train", "--data", "{tmp}/nothing", "--out", "{tmp}/m.npz"], "no such data folder"),
    (["train", "--data", "{tmp}", "--out", "{tmp}/m.npz"], "no provenance.json"),
    (["train", "--data", "{tmp}", "--out", "{tmp}/m.txt"], "must be an .npz file"),
    (["train", "--data", "{tmp}", "--out", "{tmp}/m.npz", "--C", "-1"], "expected a positive number"),
    (["evaluate", "--model", "{tmp}/missing.npz", "--out", "{tmp}/eval"], "no such model file"),
])
@pytest.mark.reliability("CLI arguments", "bad learning command arguments: clear error")
def test_command_errors(tmp_path, args, message):
    r = run_snake(*[a.format(tmp=tmp_path) for a in args])
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""
    assert not (tmp_path / "x").exists() and not (tmp_path / "m.npz").exists()


# --- the SVM ranker inside the beam search ------------------------------------------------------------

def test_beam_search_with_the_svm_ranker_expands_exactly_its_top_k(tmp_path, trained):
    """On the real simulator: at every expanded node the beam search simulates exactly the ranker's top K."""
    from snake_planner_node.core.search import SearchSettings, plan
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World

    path = tmp_path / "m.npz"
    trained[1].save(path)
    ranker = SvmRanker.from_file(path)
    k = 3
    spec = WorldSpec.load("rubble", 9050)
    settings = SearchSettings.from_config(search="beam", depth=2, tier=2, beam=k, ranker="svm", model=str(path),
                                          explore=0, stall_root_beam=0, backend="inline", workers=1, record_samples=True, prune=False)
    result = plan(spec, settings)   # (explore 0, no stall widening: the ranker alone; both are tested in test_search)
    s = result.samples
    assert result.evaluations == k + k * k
    with World(spec) as world:
        root = world.save()
        top = ranker.rank(world, None, range(N_ACTIONS))[:k]
        first = s["previous_action"] == -1
        assert sorted(s["action"][first].tolist()) == sorted(top)
        for a in top:                     # each child is expanded with its own top K
            world.restore(root)
            world.run_action(a)
            rows = s["previous_action"] == a
            assert sorted(s["action"][rows].tolist()) == sorted(ranker.rank(world, a, range(N_ACTIONS))[:k])
            np.testing.assert_allclose(s["features"][rows][0], state_features(world), atol=1e-9)
    assert result.actions[0] in top


def test_no_op_actions_go_last(flat_world, trained):
    """Relax and follow-the-leader shifts of a straight snake move nothing: ranked behind every other action."""
    from snake_planner_node.core.svm_ranker import no_op_actions

    noop = no_op_actions(flat_world, range(N_ACTIONS))
    assert {0, 5, 6, 7, 8, 9, 33, 34} == noop
    order = SvmRanker(trained[1]).rank(flat_world, None, range(N_ACTIONS))
    assert set(order[-len(noop):]) == noop
    flat_world.run_action(3)             # a turned head: relax now moves joints
    assert 0 not in no_op_actions(flat_world, [0])


def test_evaluate_command_on_held_out_fields(tmp_path):
    """The whole analysis at toy size: Table I, ROC, rank analysis, search comparison; JSON and PNGs."""
    data = tmp_path / "train"
    assert run_snake("collect", "--mode", "rollout", "--fields", "2", "--depth", "2", "--workers", "2",
                     "--out", str(data)).returncode == 0
    model = tmp_path / "m.npz"
    assert run_snake("train", "--data", str(data), "--out", str(model)).returncode == 0
    out = tmp_path / "eval"
    r = run_snake("evaluate", "--model", str(model), "--data-fields", "1", "--data-depth", "2", "--fields", "1",
                  "--depth", "1", "--tier", "1", "--workers", "2", "--out", str(out), "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    saved = json.loads((out / "evaluation.json").read_text())
    assert saved["table_1"] == summary["table_1"]
    assert set(summary["table_1"]) == {"1000 / not normalised", "1000 / normalised", "full / normalised"}
    for row in summary["table_1"].values():
        assert 0 <= row["tpr"] <= 1 and 0 <= row["fpr"] <= 1
        assert row["tp"] + row["fn"] + row["fp"] + row["tn"] == summary["held_out_data"]["rows"] == 2 * N_ACTIONS
    assert summary["held_out_data"]["field_seeds"] == [9000]
    rank = summary["rank"]
    assert sum(rank["histogram"]) == rank["nodes"] == 2
    assert rank["top_1"] <= rank["top_5"] <= rank["top_10"]
    search = summary["search"]
    assert search["fields"][0]["seed"] == 9099
    assert search["total_evaluations"]["tiered"] == N_ACTIONS and search["total_evaluations"]["beam_svm"] == 5
    assert search["simulation_ratio_tiered_vs_beam_svm"] == pytest.approx(7.0)
    for png in ("roc.png", "rank.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # fields the model was trained on are refused, nothing is run
    r = run_snake("evaluate", "--model", str(model), "--data", str(data), "--skip", "search", "--out", str(tmp_path / "e2"))
    assert r.returncode == 2 and "in the model's training data" in r.stderr
    assert not (tmp_path / "e2").exists()
    r = run_snake("evaluate", "--model", str(model), "--skip", "table", "--skip", "roc", "--skip", "rank",
                  "--field-seeds", "1000", "--out", str(tmp_path / "e3"))
    assert r.returncode == 2 and "not held-out seeds" in r.stderr
    assert not (tmp_path / "e3").exists()


def test_planner_mode_labels_the_states_the_planner_visits_and_resumes(tmp_path):
    """Dataset aggregation: the beam planner's path on a training field, every label_every-th state on it
    labelled by a full expansion from a clone; a second run finds the field done; held-out seeds refused."""
    from snake_planner_node.core.collect import collect
    from snake_planner_node.core.collect_settings import CollectSettings, field_seeds, load_learning_config
    from snake_planner_node.core.dataset import load_dataset

    settings = CollectSettings(mode="planner", depth=3, tier=1, label_every=3, beam=1)
    config = load_learning_config()
    seeds = field_seeds(config, "training", 1)
    provenance = collect(tmp_path / "agg", settings, seeds)
    info = provenance["fields"][str(seeds[0])]
    path = info["path"]
    assert len(path) == 3 and info["labelled_states"] == 2                  # the states after 0 and 3 actions
    data = load_dataset(tmp_path / "agg").columns
    assert len(data["action"]) == 2 * N_ACTIONS and info["evaluations"] == info["planner_evaluations"] + 2 * N_ACTIONS
    assert np.all(data["previous_action"][:N_ACTIONS] == -1) and np.all(data["previous_action"][N_ACTIONS:] == path[2])
    np.testing.assert_array_equal(data["tier_best"], data["reward_after"])   # one action deep: the label is the step
    assert not np.allclose(data["joint_angles"][N_ACTIONS], 0.0)            # the labelled state is the planner's
    again = collect(tmp_path / "agg", settings, seeds)                       # resumable: nothing left to do
    assert again["fields"] == provenance["fields"] and len(again["commands"]) == 2
    with pytest.raises(ValueError, match="outside the training range"):
        field_seeds(config, "training", 1, first=int(config["held_out_seeds"]["start"]))


def test_node_relative_targets_order_actions_within_each_node_only():
    """node_z / node_rank take out each node's shared offset and scale; the order inside a node is kept."""

    target = np.array([1.0, 3.0, 2.0, 100.0, 130.0, 110.0, 5.0, 5.0])
    groups = [np.array([0, 1, 2]), np.array([3, 4, 5]), np.array([6, 7])]
    z = node_relative(target, groups, "node_z")
    for rows in groups[:2]:
        assert abs(z[rows].mean()) < 1e-12 and abs(z[rows].std() - 1.0) < 1e-12
        assert list(np.argsort(z[rows])) == list(np.argsort(target[rows]))
    assert np.all(z[6:] == 0.0)                                  # all equal: nothing to learn there
    np.testing.assert_allclose(node_relative(target, groups, "node_rank"), [-0.5, 0.5, 0.0, -0.5, 0.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(node_relative(target, groups, "global"), target)
    with pytest.raises(ValueError, match="target_scaling must be one of"):
        node_relative(target, groups, "bogus")


def test_node_scaled_regressor_ranks_like_the_truth_on_separable_data():
    """A node-standardised tier-value regressor fit on rows whose shared node offset dwarfs the differences
    between actions still ranks the best action first at held-out nodes."""
    from snake_planner_node.core.dataset import Dataset
    from snake_planner_node.core.ranking_metrics import rank_analysis

    rng = np.random.default_rng(3)
    nodes, n_act = 1500, 6
    X = rng.normal(size=(nodes, FEATURE_COUNT))
    offset = 50.0 * rng.normal(size=nodes) + 40.0 * X[:, 0] * (np.arange(nodes) % 2)  # big, node-wide
    gain = X[:, 1:1 + n_act]                                                            # which action is best
    cols = make_columns(nodes * n_act)
    cols["features"][:] = np.repeat(X, n_act, axis=0)
    cols["action"][:] = np.tile(np.arange(n_act), nodes)
    cols["node"][:] = np.repeat(np.arange(nodes), n_act)
    cols["field_seed"][:] = 1000
    cols["node_reward"][:] = 0.0
    cols["tier_best"][:] = (offset[:, None] + gain).ravel()
    cols["reward_after"][:] = cols["tier_best"]
    data = Dataset(check_columns(cols), {})
    train, test = data.subset(cols["node"] < 1200), data.subset(cols["node"] >= 1200)
    common = dict(kind="regress", target="tier_value", samples_per_action=0, C=1.0)
    scaled = fit_dataset(train, TrainSettings(target_scaling="node_z", **common), action_ids=range(n_act))
    assert rank_analysis(scaled, test, target="tier_value")["top_1"] > 0.9
    with pytest.raises(ValueError, match="target_scaling"):
        TrainSettings(target_scaling="per_field")


@pytest.mark.reliability("model files", "a model whose action ids the action set lacks (100..134): refused naming them")
def test_a_model_for_another_action_set_is_refused(tmp_path, trained):
    """Ids the robot's action set does not have (a model trained for another set) are refused by name."""
    from snake_planner_node.core.rankers import RankerError, make_ranker

    path = _rewrite(_saved(tmp_path, trained[1]), tmp_path / "foreign.npz", action_ids=np.arange(35) + 100)
    with pytest.raises(RankerError, match=r"action ids 100\.\.134 that the action set \(ids 0\.\.34\) does not have"):
        make_ranker("svm", path, n_actions=35)
    assert make_ranker("svm", _saved(tmp_path, trained[1]), n_actions=35).name == "svm"


def _foreign_model(path: Path) -> Path:
    """A well-formed model file (plain arrays) for an action set of ids 100..134, which this robot lacks."""
    width = len(FEATURE_NAMES)
    ActionModels(kind="regress", weights=np.zeros((N_ACTIONS, width)), bias=np.arange(N_ACTIONS, dtype=float),
                 mean=np.zeros((N_ACTIONS, width)), scale=np.ones((N_ACTIONS, width)),
                 action_ids=np.arange(N_ACTIONS) + 100).save(path)
    return path


@pytest.mark.reliability("model files", "snake plan / traverse --no-ros with a model for another action set: one line "
                                        "naming the ids, exit 2, no --out file, no run folder")
def test_plan_and_traverse_refuse_a_model_for_another_action_set_before_writing(tmp_path):
    """Issue 15 R1: the refusal is a one-line CLI error (it was a RankerError traceback, exit 1), and neither the
    --out file nor traverse's run folder is made; in the core, Planner.plan turns it into a SearchError."""
    from snake_planner_node.core.search import SearchError, SearchSettings, plan
    from snake_sim_node.core.spec import WorldSpec

    model = _foreign_model(tmp_path / "foreign.npz")
    out = tmp_path / "plan.json"
    result = run_snake("plan", "--search", "beam", "--depth", "3", "--tier", "3", "--beam", "3", "--ranker", "svm",
                       "--model", str(model), "--workers", "1", "--out", str(out))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and "action ids 100..134" in lines[0] and "ids 0..34" in lines[0], result.stderr
    assert not out.exists() and result.stdout == ""

    run = tmp_path / "run"
    result = run_snake("traverse", "--no-ros", "--terrain", "flat", "--seed", "0", "--depth", "3", "--tier", "3",
                       "--ranker", "svm", "--model", str(model), "--workers", "1", "--no-render", "--out", str(run))
    assert result.returncode == 2, result.stderr
    assert "action ids 100..134" in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not run.exists()

    settings = SearchSettings.from_config(n_actions=N_ACTIONS, search="beam", depth=3, tier=3, beam=3, ranker="svm",
                                          model=str(model), backend="inline")
    with pytest.raises(SearchError, match=r"action ids 100\.\.134 that the action set \(ids 0\.\.34\)"):
        plan(WorldSpec.load("flat", 0), settings)


def _saved(tmp_path: Path, model: ActionModels) -> Path:
    path = tmp_path / "model.npz"
    model.save(path)
    return path


def test_the_state_blind_prior_keeps_a_mean_per_action_and_tier_position():
    """fit_prior: zero state weights; each action's score its mean target, for the tier's last action apart."""
    from snake_planner_node.core.dataset import Dataset

    cols = synthetic_columns(400, seed=5)
    cols["remaining"][:] = np.where(np.arange(400) % 2, 1, 2)
    cols["pruned"][:] = False
    data = Dataset(check_columns(cols), {})
    value = cols["reward_after"] - cols["node_reward"]
    prior = fit_prior(data, TrainSettings(kind="regress", target="one_step", features="extended_tier"),
                      action_ids=range(N_ACTIONS))
    assert np.count_nonzero(prior.weights[:, :165]) == 0 and np.count_nonzero(prior.weights[:, 166]) == 0
    for a in (0, 7, 34):
        rows = cols["action"] == a
        f = np.zeros(167)
        assert prior.scores(f)[a] == pytest.approx(value[rows & (cols["remaining"] == 2)].mean())
        f[165] = 1.0
        assert prior.scores(f)[a] == pytest.approx(value[rows & (cols["remaining"] == 1)].mean())


def test_evaluate_defaults_to_the_shipped_model(tmp_path):
    """Without --model, `snake evaluate` takes models/default.npz as plan and traverse do (it gets as far
    as checking the fields: a training seed is refused, nothing written)."""
    r = run_snake("evaluate", "--skip", "table", "--skip", "roc", "--skip", "rank", "--field-seeds", "1000",
                  "--out", str(tmp_path / "e"))
    assert r.returncode == 2 and "not held-out seeds" in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "e").exists()


def test_wide_beam_labels_are_the_best_reward_under_each_action_with_the_models_beam_below(tmp_path):
    """label_beam K: at each labelled state every action is tried and the model's K children below each
    (a deep tier's value for all 35 at a planner-visited state); only the state's own rows are kept, and
    each label equals a brute-force recomputation from a fresh world."""
    from snake_planner_node.core.collect import collect
    from snake_planner_node.core.collect_settings import CollectSettings, field_seeds, load_learning_config
    from snake_planner_node.core.dataset import load_dataset
    from snake_planner_node.core.rankers import make_ranker
    from snake_sim_node.core.spec import WorldSpec
    from snake_sim_node.core.world import World

    model = REPO / "models" / "default.npz"
    settings = CollectSettings(mode="planner", depth=3, tier=2, label_every=3, beam=1, label_beam=2,
                               model=str(model), prune=False)
    seeds = field_seeds(load_learning_config(), "training", 1)
    provenance = collect(tmp_path / "wide", settings, seeds)
    info = provenance["fields"][str(seeds[0])]
    data = load_dataset(tmp_path / "wide").columns
    assert len(data["action"]) == 2 * N_ACTIONS and set(data["depth"]) == {1} and set(data["remaining"]) == {2}
    assert info["evaluations"] == info["planner_evaluations"] + 2 * N_ACTIONS * (1 + 2)
    ranker = make_ranker("svm", model)
    start = {int(a): float(t) for a, t, p in zip(data["action"], data["tier_best"], data["previous_action"]) if p == -1}
    assert len(start) == N_ACTIONS
    with World(WorldSpec.load("rubble", seeds[0])) as world:
        base = world.save()
        for action in range(N_ACTIONS):
            world.restore(base)
            best = world.run_action(action).reward
            after = world.save()
            for child in ranker.rank(world, action, range(N_ACTIONS), 1)[:2]:
                world.restore(after)
                best = max(best, world.run_action(child).reward)
            after.release()
            assert start[action] == pytest.approx(best, abs=1e-12), action
    with pytest.raises(ValueError, match="label_beam needs a model"):
        CollectSettings(mode="planner", depth=3, tier=2, label_beam=2)
