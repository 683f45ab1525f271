"""Every bad input is a ValueError whose message names the problem."""

import numpy as np
import pytest

from otil.rewards import RewarderInputError, make_rewarder
from tests.conftest import smooth_traj


@pytest.fixture
def demos():
    return [smooth_traj(30, 4, i) for i in range(3)]


def test_error_is_a_value_error():
    assert issubclass(RewarderInputError, ValueError)


@pytest.mark.parametrize(
    "agent,match",
    [
        (np.zeros((0, 4), np.float32), "empty"),
        (np.full((10, 4), np.nan, np.float32), "NaN"),
        (np.array([[1.0, np.inf, 0, 0]] * 3, np.float32), "NaN or inf"),
        (np.zeros((10, 5), np.float32), "per-step shape"),
        (np.zeros(10, np.float32), "shape"),
        (np.array([["a"] * 4] * 3), "numeric"),
    ],
)
def test_bad_agent_trajectory(demos, agent, match):
    r = make_rewarder("otil", demos)
    with pytest.raises(RewarderInputError, match=match):
        r(agent)


def test_pixels_to_state_only_preprocessor(demos):
    r = make_rewarder("otil", demos)
    with pytest.raises(RewarderInputError, match="state vectors"):
        r(np.zeros((5, 3, 8, 8), np.uint8))
    pixel_demos = [np.zeros((5, 3, 8, 8), np.uint8)] * 2
    for pre in ("identity", "expert_standardize", "agent_standardize"):
        with pytest.raises(RewarderInputError, match="pixels"):
            make_rewarder("otil", pixel_demos, preprocessor=pre)


@pytest.mark.parametrize(
    "bad_demos,match",
    [
        ([], "empty"),
        ([np.zeros((0, 4))], "empty"),
        ([np.zeros((5, 4)), np.zeros((5, 3))], "mixed per-step shapes"),
        ([np.full((5, 4), np.nan)], "NaN"),
        ("demos.npz", "list of arrays"),
        (np.zeros((5, 4)), r"\(N, T, ...\)"),
    ],
)
def test_bad_demos(bad_demos, match):
    with pytest.raises(RewarderInputError, match=match):
        make_rewarder("otil", bad_demos)


def test_top_k_out_of_range(demos):
    for k in (0, 4, -1):
        with pytest.raises(RewarderInputError, match="top_k"):
            make_rewarder("otil", demos, top_k=k)
    with pytest.raises(RewarderInputError, match="top_k only applies"):
        make_rewarder("sil", demos, top_k=2)


def test_unknown_names_list_the_valid_ones(demos):
    with pytest.raises(RewarderInputError, match="unknown preset 'rot'; valid: otil, pwil, sil, gwil, gdtw"):
        make_rewarder("rot", demos)
    with pytest.raises(RewarderInputError, match="unknown override.*cots.*valid: preprocessor, cost"):
        make_rewarder("otil", demos, cots="cosine")
    for name, value, listed in [
        ("cost", "manhattan", "cosine, euclidean, sqeuclidean"),
        ("solver", "hungarian", "sinkhorn, emd, greedy"),
        ("preprocessor", "pca", "identity, expert_standardize"),
        ("squash", "tanh", "linear, exp"),
        ("aggregate", "median", "mean, argmax, topk, concat"),
    ]:
        with pytest.raises(RewarderInputError, match=f"unknown {name} '{value}'; valid: {listed}"):
            make_rewarder("otil", demos, **{name: value})


@pytest.mark.parametrize("name,value", [("scale", -1.0), ("eps", 0), ("beta", "big"), ("update_every", 0), ("num_demos", 1.5)])
def test_bad_numbers(demos, name, value):
    with pytest.raises(RewarderInputError, match=name):
        make_rewarder("otil", demos, **{name: value})


def test_dimension_mismatch_allowed_only_for_gromov(demos):
    agent = smooth_traj(20, 7, 0)
    with pytest.raises(RewarderInputError, match="Gromov"):
        make_rewarder("otil", demos, preprocessor="identity")(agent)
    assert np.isfinite(make_rewarder("gwil", demos)(agent)).all()
    with pytest.raises(RewarderInputError, match="dimension"):
        make_rewarder("gwil", demos, preprocessor="expert_standardize")(agent)
    with pytest.raises(RewarderInputError, match="concat"):
        make_rewarder("gwil", demos, aggregate="concat")


def test_encoder_preprocessor_without_encoder_says_what_to_do():
    pixel_demos = [np.zeros((4, 3, 16, 16), np.uint8)] * 2
    r = make_rewarder("otil", pixel_demos)
    with pytest.raises(RewarderInputError, match=r"rewarder.sync\(agent.encoder\)"):
        r(np.zeros((4, 3, 16, 16), np.uint8))


def test_constant_and_zero_observations_give_finite_rewards(demos):
    for preset in ("otil", "pwil", "sil", "gwil", "gdtw"):
        r = make_rewarder(preset, demos)
        for agent in (np.zeros((20, 4), np.float32), np.ones((20, 4), np.float32)):
            assert np.isfinite(r(agent)).all()
    const_demo = [np.ones((10, 4), np.float32)]
    assert np.isfinite(make_rewarder("pwil", const_demo)(np.zeros((10, 4), np.float32))).all()
