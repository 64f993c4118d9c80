"""The joint ranking fits, pairwise and listwise (issue 30, item 2): the 35 per-action linear scorers trained jointly on the order of
the actions inside each node. On data whose order is linear in the state and whose nodes carry large shared
offsets (what a beam never needs to know), it recovers the order a beam keeps from the pairs alone; the model
is the same plain-array file and scores through the same ranker. (On such linear data per-action regression
recovers it too - a shared offset cancels inside a node - so whether ranking helps is a question for the
beam on real fields, not for this test.)"""
from __future__ import annotations

import json

import numpy as np
import pytest

from snake_planner_node.core.features import feature_names
from snake_planner_node.core.models import ActionModels
from snake_planner_node.core.training import TrainSettings, fit_ranking, listwise_targets, ranking_pairs

ACTIONS, FEATURES, TOP = 12, "paper", 3


def nodes(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray], np.ndarray]:
    """(X, actions, target, groups, true weights): every action tried at each node; target = u_a . x + a node
    offset 20 times the spread of the order itself."""
    rng = np.random.default_rng(seed)
    width = len(feature_names(FEATURES))
    u = np.random.default_rng(1).normal(size=(ACTIONS, width)) * (np.random.default_rng(2).random((ACTIONS, width)) < 0.1)
    X, actions, target, groups = [], [], [], []
    for n in range(count):
        x = rng.normal(size=width)
        offset = rng.normal() * 20 * np.std(u @ x)
        groups.append(np.arange(n * ACTIONS, (n + 1) * ACTIONS))
        for a in range(ACTIONS):
            X.append(x)
            actions.append(a)
            target.append(u[a] @ x + offset)
    return np.array(X), np.array(actions), np.array(target), groups, u


def top_recall(models: ActionModels, X: np.ndarray, actions: np.ndarray, target: np.ndarray,
               groups: list[np.ndarray]) -> float:
    """The share of each node's true top-TOP actions that the model's top TOP holds."""
    scores = models.decision_function(X, actions)
    hits = [len(set(rows[np.argsort(-target[rows])[:TOP]]) & set(rows[np.argsort(-scores[rows])[:TOP]])) / TOP
            for rows in groups]
    return float(np.mean(hits))


def test_ranking_pairs_pair_each_of_the_top_with_every_worse_row():
    target = np.array([5.0, 1.0, 3.0, 3.0, 0.0])
    better, worse = ranking_pairs(target, [np.arange(5)], top=2, per_node=0, rng=np.random.default_rng(0))
    pairs = set(zip(better.tolist(), worse.tolist()))
    # the top 2 are rows 0 (5.0) and 2 or 3 (3.0, a tie): each is paired with every strictly worse row
    assert (0, 1) in pairs and (0, 4) in pairs and all(target[b] > target[w] for b, w in pairs)
    assert not any(w == 0 for _, w in pairs)
    few, _ = ranking_pairs(target, [np.arange(5)], top=2, per_node=3, rng=np.random.default_rng(0))
    assert len(few) == 3


@pytest.mark.parametrize("loss", ["pairwise", "listwise"])
def test_the_joint_ranking_fit_learns_the_order_a_beam_keeps(tmp_path, loss):
    X, actions, target, groups, _ = nodes(600, seed=0)
    Xt, at, tt, gt, _ = nodes(100, seed=5)
    # (listwise at temperature 0.5: a target over the node's whole order, which is exact here; the default 0.05,
    # chosen on real data, weighs the best action most and holds 0.77 of these top 3 sets)
    settings = TrainSettings(kind="rank", features=FEATURES, C=10.0, rank_top=TOP, pairs_per_node=0, rank_loss=loss,
                             temperature=0.5)
    ranked = fit_ranking(X, actions, target, groups, settings)
    recall = top_recall(ranked, Xt, at, tt, gt)
    assert recall >= 0.8, recall                      # chance: TOP / ACTIONS = 0.25
    # the node offsets alone (every action's order scrambled within its node) leave nothing to learn
    scrambled = target.copy()
    for rows in groups:
        scrambled[rows] = np.random.default_rng(int(rows[0])).permutation(target[rows])
    blind = fit_ranking(X, actions, scrambled, groups, settings)
    assert top_recall(blind, Xt, at, tt, gt) < 0.5
    # the same plain-array file as every model, read back equal
    path = tmp_path / "rank.npz"
    ranked.save(path)
    again = ActionModels.load(path)
    assert again.kind == "rank"
    record = json.loads(again.provenance[-1])   # what `snake train` reports from (per action, as the other kinds)
    assert set(record["converged"]) == {str(a) for a in range(ACTIONS)} and all(record["converged"].values())
    assert record["settings"]["rank_loss"] == loss and (record["pairs"] > 0 if loss == "pairwise" else
                                                        record["nodes"] == 600 and record["train_top_hit"] >= 0.8)
    np.testing.assert_array_equal(again.decision_function(Xt, at), ranked.decision_function(Xt, at))


def test_a_rank_model_scores_through_the_svm_ranker(tmp_path):
    from snake_planner_node.core.svm_ranker import SvmRanker

    X, actions, target, groups, u = nodes(600, seed=3)
    models = fit_ranking(X, actions, target, groups, TrainSettings(kind="rank", features=FEATURES, C=10.0, rank_top=TOP))
    models.save(tmp_path / "m.npz")
    ranker = SvmRanker.from_file(tmp_path / "m.npz")
    x = X[0]
    order = ranker.order(x, list(range(ACTIONS)))
    truth = list(np.argsort(-(u @ x)))
    assert len(set(order[:TOP]) & set(truth[:TOP])) >= TOP - 1, (order[:TOP], truth[:TOP])


def test_listwise_targets_are_each_nodes_softmax_of_its_standardised_values():
    target = np.array([3.0, 1.0, 2.0, 500.0, 100.0, 300.0, 7.0, 7.0])
    groups = [np.arange(3), np.arange(3, 6), np.arange(6, 8)]
    p = listwise_targets(target, groups, temperature=0.5)
    for rows in groups:
        assert p[rows].sum() == pytest.approx(1.0)
    np.testing.assert_allclose(p[:3], p[3:6])                  # the scale of a node's values drops out
    assert p[0] > p[2] > p[1] and np.allclose(p[6:], 0.5)      # the order kept; a tie is uniform
    sharper = listwise_targets(target, groups, temperature=0.1)
    assert sharper[0] > p[0] > 1 / 3


def test_a_listwise_fit_leaves_out_unknown_actions_and_single_row_nodes():
    X, actions, target, groups, _ = nodes(200, seed=4)
    known = list(range(ACTIONS - 2))                            # two actions outside the model's action set
    lone = [np.array([len(X)])]                                 # a node of one row: nothing to order
    Xl, al, tl = np.vstack([X, X[:1]]), np.append(actions, 0), np.append(target, 0.0)
    models = fit_ranking(Xl, al, tl, groups + lone, TrainSettings(kind="rank", features=FEATURES, C=10.0,
                                                                  rank_loss="listwise"), action_ids=known)
    record = json.loads(models.provenance[-1])
    assert list(models.action_ids) == known and record["nodes"] == 200 and all(record["converged"].values())


def test_bad_rank_settings_are_refused():
    with pytest.raises(ValueError, match="rank_top must be >= 1"):
        TrainSettings(kind="rank", rank_top=0)
    with pytest.raises(ValueError, match="rank_loss must be one of pairwise, listwise"):
        TrainSettings(kind="rank", rank_loss="softmax")
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="temperature must be a positive number"):
            TrainSettings(kind="rank", temperature=bad)


def test_label_agreement_of_draws_bounds_a_ranker_of_the_state():
    """bench/label_noise.py's measure: draws of one state's labels that agree give 1 and 0 mm; a draw whose best
    action is another's 6th best is outside that draw's top 5 (and costs what separates the two); a model is
    scored against every draw's best."""
    from snake_planner_node.core.ranking_metrics import label_agreement

    value = np.linspace(1.0, 0.0, 10)                    # action 0 best, then 1, 2, ...
    alive = np.ones(10, bool)
    same = label_agreement([(value, alive)] * 3, {"right": value, "wrong": -value})
    assert (same["best_same"], same["best_in_other_top5"], same["best_in_pooled_top5"], same["loss_mm"]) == (1, 1, 1, 0)
    assert same["model:right"] == 1.0 and same["model:wrong"] == 0.0 and same["bests"] == [0, 0, 0]
    other = value.copy()
    other[[0, 5]] = other[[5, 0]]                         # the second draw's best is the first's 6th
    pair = label_agreement([(value, alive), (other, alive)], {})
    assert pair["bests"] == [0, 5] and pair["best_same"] == 0.0 and pair["best_in_other_top5"] == 0.0
    assert pair["loss_mm"] == pytest.approx((value[0] - value[5]) * 1000)
    # a pruned action is never a draw's best, however high its value
    pruned = alive.copy()
    pruned[0] = False
    assert label_agreement([(value, pruned)] * 2, {})["bests"] == [1, 1]
