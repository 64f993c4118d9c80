"""A blend of linear action models (snake_planner_node.core.ensemble, `snake blend`) is one linear model of the
same file format whose scores are the share-weighted sum of its inputs' scores, each in units of its spread over
a data set's nodes; models that cannot be summed that way are refused with the reason."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_snake
from snake_planner_node.core.basis import FourierBasis
from snake_planner_node.core.dataset import Dataset, make_columns, save_shard, shard_path, write_json, DATA_SCHEMA
from snake_planner_node.core.ensemble import blend, score_spread
from snake_planner_node.core.features import feature_names
from snake_planner_node.core.models import ActionModels, ModelError
from snake_planner_node.core.svm_ranker import SvmRanker

ACTIONS = 35
FEATURES = "extended_tier"


def model(seed: int, kind: str = "rank", feature_set: str = FEATURES, provenance: list[str] | None = None) -> ActionModels:
    """A model with random weights and its own normalisation (mean and scale differ from model to model)."""
    rng = np.random.default_rng(seed)
    width = len(feature_names(feature_set))
    return ActionModels(kind=kind, weights=rng.normal(size=(ACTIONS, width)) * rng.uniform(0.1, 10),
                        bias=rng.normal(size=ACTIONS), mean=rng.normal(size=(ACTIONS, width)),
                        scale=rng.uniform(0.5, 2.0, size=(ACTIONS, width)), action_ids=np.arange(ACTIONS),
                        feature_set=feature_set, provenance=provenance or [])


def nodes(count: int, seed: int = 0) -> Dataset:
    """`count` nodes of every action tried from one state each (the rows of a node share its features)."""
    rng = np.random.default_rng(seed)
    c = make_columns(count * ACTIONS)
    c["features"][:] = np.repeat(rng.normal(size=(count, c["features"].shape[1])), ACTIONS, axis=0)
    c["joint_angles"][:] = np.repeat(rng.normal(size=(count, c["joint_angles"].shape[1])), ACTIONS, axis=0)
    c["previous_action"][:] = np.repeat(rng.integers(-1, ACTIONS, count), ACTIONS)
    c["action"][:] = np.tile(np.arange(ACTIONS), count)
    c["node"][:] = np.repeat(np.arange(count), ACTIONS)
    c["field_seed"][:] = 1000
    c["terrain"][:] = "rubble"
    return Dataset(c, {})


def test_the_spread_is_the_mean_over_nodes_of_the_scores_standard_deviation():
    data, m = nodes(6), model(1)
    states = data.feature_matrix(FEATURES)[::ACTIONS]
    expected = np.mean([np.std(m.scores(s)) for s in states])
    assert score_spread(m, data) == pytest.approx(expected)
    doubled = ActionModels(kind="rank", weights=2 * m.weights, bias=2 * m.bias, mean=m.mean, scale=m.scale,
                           action_ids=m.action_ids, feature_set=FEATURES)
    assert score_spread(doubled, data) == pytest.approx(2 * expected)


def test_a_blend_scores_the_share_weighted_sum_of_its_models_in_units_of_their_spread(tmp_path):
    a, b = model(1), model(2)
    data = nodes(8)
    spreads = [score_spread(a, data), score_spread(b, data)]
    mixed = blend([a, b], [3.0, 1.0], spreads)
    X = np.random.default_rng(5).normal(size=(20, len(feature_names(FEATURES))))
    expected = 0.75 * a.scores(X) / spreads[0] + 0.25 * b.scores(X) / spreads[1]
    assert np.allclose(mixed.scores(X), expected)
    # it is a model file like any other, and the planner's ranker scores it the same
    mixed.save(tmp_path / "blend.npz")
    back = ActionModels.load(tmp_path / "blend.npz")
    assert np.allclose(SvmRanker(back).scores(X[0]), expected[0])
    record = back.provenance_records()[-1]
    assert record["step"] == "blend" and record["shares"] == [0.75, 0.25] and record["spreads"] == spreads


def test_a_blend_with_all_of_one_share_ranks_as_that_model_and_action_order_does_not_matter():
    a, b = model(1), model(2)
    X = np.random.default_rng(6).normal(size=(10, len(feature_names(FEATURES))))
    only_a = blend([a, b], [1.0, 0.0], [1.0, 1.0])
    assert np.allclose(only_a.scores(X), a.scores(X))
    # the second model's actions in another order: matched by action id, not by row
    order = np.random.default_rng(7).permutation(ACTIONS)
    b_shuffled = ActionModels(kind="rank", weights=b.weights[order], bias=b.bias[order], mean=b.mean[order],
                              scale=b.scale[order], action_ids=b.action_ids[order], feature_set=FEATURES)
    assert np.allclose(blend([a, b_shuffled], [1, 1], [1, 2]).scores(X), blend([a, b], [1, 1], [1, 2]).scores(X))


def test_a_blend_keeps_its_models_training_fields_on_record():
    data_record = json.dumps({"step": "data", "field_seeds": [1000, 1001], "folders": ["/d"]})
    other = json.dumps({"step": "data", "field_seeds": [1020], "folders": ["/e"]})
    mixed = blend([model(1, provenance=[data_record]), model(2, provenance=[other])], [1, 1], [1, 1])
    seeds = {s for r in mixed.provenance_records() for s in r.get("field_seeds", [])}
    assert seeds == {1000, 1001, 1020}   # what evaluation refuses as held-out fields


@pytest.mark.parametrize("change, message", [
    (lambda ms: [ms[0]], "at least two models"),
    (lambda ms: [ms[0], model(2, kind="regress")], "different kinds"),
    (lambda ms: [ms[0], model(2, feature_set="extended")], "different feature sets"),
    (lambda ms: [ms[0], ActionModels(kind="rank", weights=ms[1].weights[:34], bias=ms[1].bias[:34], mean=ms[1].mean[:34],
                                     scale=ms[1].scale[:34], action_ids=np.arange(34), feature_set=FEATURES)],
     "different actions"),
])
def test_models_that_do_not_sum_are_refused(change, message):
    models = change([model(1), model(2)])
    with pytest.raises(ModelError, match=message):
        blend(models, [1.0] * len(models), [1.0] * len(models))


def test_a_basis_model_and_bad_shares_or_spreads_are_refused():
    a = model(1)
    width = len(feature_names(FEATURES))
    basis = FourierBasis(center=np.zeros(width), spread=np.ones(width),
                         weights=np.random.default_rng(0).normal(size=(width, 8)), offset=np.zeros(8))
    with_basis = ActionModels(kind="rank", weights=np.ones((ACTIONS, basis.outputs)), bias=np.zeros(ACTIONS),
                              mean=np.zeros((ACTIONS, basis.outputs)), scale=np.ones((ACTIONS, basis.outputs)),
                              action_ids=np.arange(ACTIONS), feature_set=FEATURES, basis=basis)
    with pytest.raises(ModelError, match="basis"):
        blend([a, with_basis], [1, 1], [1, 1])
    for shares, spreads, message in (([0, 0], [1, 1], "positive sum"), ([1, -1], [1, 1], "non-negative"),
                                     ([1, 1], [1, 0], "spreads must be positive"), ([1], [1, 1], "one of each")):
        with pytest.raises(ModelError, match=message):
            blend([a, model(2)], shares, spreads)


def _data_folder(path, data: Dataset) -> None:
    path.mkdir()
    save_shard(shard_path(path, 1000), data.columns)
    write_json(path / "provenance.json", {"schema": DATA_SCHEMA, "settings": {"mode": "tiered", "terrain": "rubble"},
                                          "fields_done": [1000]})


@pytest.mark.reliability("CLI arguments", "snake blend: a share per model, shares >= 0 with one positive, models that "
                                          "sum (kind, features, actions, no basis): else a clear error, nothing written")
def test_the_blend_command_writes_a_model_and_refuses_bad_input(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    model(1).save(a)
    model(2).save(b)
    _data_folder(tmp_path / "data", nodes(5))
    out = tmp_path / "mixed.npz"
    r = run_snake("blend", "--model", str(a), "--model", str(b), "--shares", "0.5,0.5", "--data",
                  str(tmp_path / "data"), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["shares"] == [0.5, 0.5] and all(s > 0 for s in result["spreads"])
    assert ActionModels.load(out).provenance_records()[-1]["models"] == [str(a.resolve()), str(b.resolve())]
    model(3, feature_set="extended").save(tmp_path / "c.npz")
    for args, message in ((["--shares", "1"], "one per --model"), (["--shares", "0,0"], "at least one positive"),
                          (["--shares", "1,x"], "comma-separated numbers"),
                          (["--model", str(tmp_path / "c.npz"), "--shares", "1,1,1"], "different feature sets")):
        bad = tmp_path / "bad.npz"
        r = run_snake("blend", "--model", str(a), "--model", str(b), *args, "--data", str(tmp_path / "data"),
                      "--out", str(bad))
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and not bad.exists()
