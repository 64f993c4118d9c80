"""The reward (paper eq. 1, 2) in both forms: the paper's, where c_des only scales R, and the hinge, where a bend up
to c_des costs nothing. Checked on numbers and on the real simulator's sidewinding states."""
from __future__ import annotations

import math

import numpy as np
import pytest

from snake_sim_node.core import reward as rw
from snake_config.loader import ConfigError


def test_the_paper_form_is_eq_2_and_c_des_never_changes_which_state_is_better():
    assert rw.reward(0.4, 5.0, 3.0) == pytest.approx(0.4 * math.exp(-2.0))
    states = [(0.50, 6.7), (0.45, 0.3), (0.10, 2.0), (-0.05, 7.0)]
    for c_des in (0.0, 3.0, 7.0):
        values = [rw.reward(y, c, c_des, "paper") for y, c in states]
        assert np.argsort(values).tolist() == [3, 0, 2, 1]   # the straight snake beats the one 5 cm further across


def test_the_hinge_charges_only_the_bend_above_c_des():
    assert rw.reward(0.4, 6.9, 7.0, "hinge") == 0.4                 # a sidewinding bend is free
    assert rw.reward(0.4, 9.0, 7.0, "hinge") == pytest.approx(0.4 * math.exp(-2.0))
    assert rw.reward(0.50, 6.7, 7.0, "hinge") > rw.reward(0.45, 0.3, 7.0, "hinge")   # distance wins below c_des
    with pytest.raises(ValueError, match="reward form must be one of paper, hinge"):
        rw.reward(0.4, 1.0, 7.0, "squared")


def test_the_form_is_read_from_reward_yaml_and_travels_with_the_settings():
    base = rw.RewardSettings.load().to_dict()
    for form in rw.REWARD_FORMS:
        settings = rw.RewardSettings.from_dict({**base, "form": form})
        assert settings.form == form and rw.RewardSettings.from_dict(settings.to_dict()) == settings
    legacy = {k: v for k, v in base.items() if k != "form"}          # a snapshot written before the key existed
    assert rw.RewardSettings.from_dict(legacy).form == "paper"
    with pytest.raises(ConfigError, match="form"):
        rw.RewardSettings.from_dict({**base, "form": "squared"})


def test_on_the_simulator_the_hinge_pays_sidewinding_its_distance_and_the_paper_pays_relaxing(flat_world):
    """Two sidewinding periods, then relax: the paper's reward prefers the relaxed snake whatever it lost in
    distance; the hinge (c_des above the gait's bend) ranks the two by y_min."""
    for action in (15, 16, 17, 18, 15, 16, 17, 18):
        moving = flat_world.run_action(action)
    relaxed = flat_world.run_action(0)
    assert moving.c_pairwise > 5.0 and relaxed.c_pairwise < 1.0
    c_des = moving.c_pairwise + 0.5
    paper = [rw.reward(m.y_min, m.c_pairwise, c_des, "paper") for m in (moving, relaxed)]
    hinge = [rw.reward(m.y_min, m.c_pairwise, c_des, "hinge") for m in (moving, relaxed)]
    assert paper[1] > 50 * paper[0]
    assert hinge[0] == pytest.approx(moving.y_min) and (hinge[0] > hinge[1]) == (moving.y_min > relaxed.y_min)
