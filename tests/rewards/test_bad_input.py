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
        (np.full((10, 4), complex(np.nan, 1)), "real-valued"),  # complex NaNs passed the check for real ones
        (np.full((10, 4), 3e19, np.float64), r"beyond 1e\+15"),  # every episode got the same reward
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
    for k in (0, -1):
        with pytest.raises(RewarderInputError, match="top_k"):
            make_rewarder("otil", demos, top_k=k)
    with pytest.warns(UserWarning, match=f"top_k=4 \\(given\\) is more than the {len(demos)} demos"):
        assert make_rewarder("otil", demos, top_k=4).config.top_k == len(demos)  # the top 3 of 3
    with pytest.warns(UserWarning, match="top_k=3 \\(the otil preset\\) is more than the 2 demos: using top_k=2"):
        assert make_rewarder("otil", demos[:2]).config.top_k == 2
    with pytest.raises(RewarderInputError, match="top_k only applies"):
        make_rewarder("sil", demos, top_k=2)


def test_unknown_names_list_the_valid_ones(demos):
    with pytest.raises(RewarderInputError, match="unknown preset 'rot' \\(did you mean 'otr'\\?\\); valid: otil, pwil, sil, gwil, gdtw"):
        make_rewarder("rot", demos)
    with pytest.raises(RewarderInputError, match="unknown override.*cots.*valid: preprocessor, cost"):
        make_rewarder("otil", demos, cots="cosine")
    for name, value, listed in [
        ("cost", "manhattan", "cosine, euclidean, sqeuclidean"),
        ("solver", "hungarian", "sinkhorn, sinkhorn_log, emd, greedy"),
        ("preprocessor", "pca", "identity, expert_standardize"),
        ("squash", "tanh", "linear, exp, exp_atom"),
        ("aggregate", "median", "mean, argmax, topk, topk_reward, concat"),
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


@pytest.mark.parametrize("override, match", [
    ({"scale": float("inf")}, "scale must be in"), ({"scale": 1e40}, "scale must be in"),
    ({"eps": 1e-12}, r"eps must be in \[0.0001"), ({"eps": 1e-5}, "solver=emd"), ({"beta": float("inf")}, "beta"),
    ({"tol": 2.0}, "tol must be in"), ({"eps_mode": "relative", "solver": "emd"}, "applies to solver='sinkhorn'"),
    ({"eps_mode": "cost"}, "unknown eps_mode"),
])
def test_out_of_range_numbers_are_refused_with_the_range(demos, override, match):
    with pytest.raises(RewarderInputError, match=match):
        make_rewarder("otil", demos, **override)


def test_the_range_ends_give_finite_rewards_that_no_preset_lets_go_nan(demos):
    agent = smooth_traj(30, 4, 9)
    for kw in ({"eps": 1e-4}, {"scale": 1e6}, {"scale": 1e6, "squash": "exp", "beta": 1e4}):
        assert np.isfinite(make_rewarder("otil", demos, **kw)(agent)).all(), kw


def test_a_solve_at_its_iteration_cap_warns_once_and_is_counted(demos):
    from otil.ot import ConvergenceWarning

    r = make_rewarder("otil", demos, eps=1e-4, max_iter=5)
    with pytest.warns(ConvergenceWarning, match="iteration cap"):
        r(smooth_traj(30, 4, 9))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r(smooth_traj(30, 4, 10))  # counted, not warned again
    assert r.last_info["non_converged"] == 2 and r.last_info["converged"] is False


def test_a_gromov_solve_at_its_cap_says_that_its_energy_did_not_settle_not_that_its_plan_misses_masses(demos):
    from otil.ot import ConvergenceWarning

    r = make_rewarder("gwil", demos, max_iter=1)  # conditional gradient: every iterate is a coupling
    with pytest.warns(ConvergenceWarning, match=r"\(1 iterations\) before its energy settled") as rec:
        r(smooth_traj(30, 4, 9))
    assert "does not match the trajectories' masses" not in str(rec[0].message)
    assert r.last_info["marginal_error"] < 1e-6


def test_temporal_ots_published_100_iterations_are_counted_not_warned_about(demos):
    import warnings

    r = make_rewarder("temporal_ot", demos)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r(smooth_traj(30, 4, 9))
    assert r.last_info["non_converged"] == 1 and r.last_info["iterations"] == 100  # not converged, as published
    from otil.ot import ConvergenceWarning

    with pytest.warns(ConvergenceWarning, match="iteration cap"):  # a cap the user set is theirs to hear about
        make_rewarder("temporal_ot", demos, max_iter=5)(smooth_traj(30, 4, 9))


def test_relative_eps_scales_with_the_cost(demos):
    agent = smooth_traj(30, 4, 9)
    a = make_rewarder("otil", demos, cost="euclidean", preprocessor="identity", eps=0.01, eps_mode="relative")
    b = make_rewarder("otil", [10 * d for d in demos], cost="euclidean", preprocessor="identity", eps=0.01,
                      eps_mode="relative")
    np.testing.assert_allclose(10 * a(agent), b(10 * agent), rtol=1e-3, atol=1e-4)  # same plan at 10x the cost


def test_reversed_views_and_constant_trajectories(demos):
    rev = [d[::-1] for d in demos]
    for preset in ("otil", "pwil", "sil", "gwil", "gdtw"):
        r = make_rewarder(preset, rev)
        assert np.isfinite(r(demos[0][::-1])).all(), preset
    const = [np.ones((20, 3), np.float32)] * 3
    r = make_rewarder("otil", const)
    same, other = r(np.ones((20, 3), np.float32)).sum(), r(smooth_traj(20, 3, 1)).sum()
    assert same == pytest.approx(0.0) and same > other  # identical constants: the best reward, not the worst


def test_atari_demo_sets_get_atari_scale_without_a_setting(tmp_path):
    from otil.data import load_demos, save_demos

    path = str(tmp_path / "pong.npz")
    save_demos(path, env_id="atari:Pong", states=None, actions=[np.zeros(4, np.int64)] * 2, rewards=[np.ones(4)] * 2,
               pixels=[np.zeros((5, 1, 84, 84), np.uint8)] * 2, action_space={"kind": "discrete", "n": 6})
    demos = load_demos(path, obs="pixels")
    import torch

    assert make_rewarder("otil", demos, encoder=torch.nn.Flatten()).config.scale == 1000.0


def test_cuda_on_a_cpu_build_is_a_clear_error(demos):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(RewarderInputError, match="use --device cpu"):
        make_rewarder("otil", demos, device="cuda")


def test_demos_too_long_to_solve_in_memory_are_refused_up_front():
    """A demo of 10^6 steps once ended in an out-of-memory traceback at the first episode's end."""
    from otil.rewards import rewarder as rw

    long = [np.zeros((1_000_000, 2), np.float32) + np.arange(2, dtype=np.float32)]
    with pytest.raises(RewarderInputError, match=r"1000000 steps against 1 demo\(s\) of up to 1000000 steps needs "
                                                 r"about \d+.* GiB .* subsample the demos"):
        make_rewarder("otil", long, preprocessor="identity", top_k=1)
    ok = make_rewarder("otil", long, preprocessor="identity", top_k=1, subsample=10_000)  # 100 steps: fits
    assert np.isfinite(ok(np.ones((50, 2), np.float32))).all()
    r = make_rewarder("otil", [np.ones((20, 2), np.float32)], preprocessor="identity", top_k=1)
    with pytest.raises(RewarderInputError, match="needs about"):
        r.check_memory(10**12)  # an agent trajectory far longer than any memory
    assert rw.available_memory() is None or rw.available_memory() > 0
