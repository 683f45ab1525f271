"""The rewarder pipeline: paper properties, conventions, batching, presets."""

import numpy as np
import pytest
import torch

from otil import ot
from otil.rewards import PRESETS, make_rewarder
from otil.rewards.costs import euclidean
from otil.rewards.preprocess import ExpertStandardize
from tests.conftest import smooth_traj


@pytest.fixture
def demos():
    return [smooth_traj(60 + 3 * i, 6, i) for i in range(5)]


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_returns_finite_float32_per_step(preset, demos):
    r = make_rewarder(preset, demos)
    agent = smooth_traj(55, 6, 42)
    out = r(agent)
    assert out.shape == (55,) and out.dtype == np.float32 and np.isfinite(out).all()
    info = r.last_info
    assert set(info) >= {"chosen", "costs", "iterations", "marginal_error", "converged"}


def test_corollary1_cosine_zero_cost_up_to_positive_scaling():
    demo = smooth_traj(40, 5, 0) + 2.0
    k = np.random.default_rng(1).uniform(0.2, 5.0, size=(40, 1)).astype(np.float32)
    r = make_rewarder("otil", [demo], preprocessor="identity", solver="emd", top_k=1, scale=1.0)
    assert r(k * demo).sum() == pytest.approx(0.0, abs=1e-5)
    # ... and any other trajectory gets strictly less
    assert r(smooth_traj(40, 5, 3) + 2.0).sum() < -1e-3


def test_prop1_euclidean_bounds_under_standard_scaling():
    demo = smooth_traj(30, 4, 0) * np.array([1, 5, 0.2, 3], np.float32)
    agent = smooth_traj(30, 4, 1) * np.array([1, 5, 0.2, 3], np.float32)
    r = make_rewarder("otil", [demo], preprocessor="expert_standardize", cost="euclidean", solver="emd", top_k=1, scale=1.0)
    total = r(agent).sum()
    pre = ExpertStandardize()
    pre.fit_demos([demo])
    C = euclidean(pre.transform(agent), pre.transform(demo)).double()
    P = ot.emd(C)
    assert total == pytest.approx(-(C * P).sum().item(), rel=1e-5)
    raw = euclidean(torch.tensor(agent), torch.tensor(demo)).double()
    moved = (raw * P).sum().item()
    s_min, s_max = pre.std.min().item(), pre.std.max().item()
    assert -moved / s_min <= total + 1e-6 and total <= -moved / s_max + 1e-6


def figure3_demos(T=20):
    t = np.linspace(0, 1, T)[:, None]
    return [np.hstack([t * np.cos(a), t * np.sin(a)]).astype(np.float32) for a in np.deg2rad([0, 90, 180, 270])]


def test_prop3_mean_aggregation_maximiser_is_a_barycenter_not_a_demo():
    demos = figure3_demos()
    r = make_rewarder("otil", demos, preprocessor="identity", cost="sqeuclidean", solver="emd", aggregate="mean", scale=1.0)
    # Maximise the summed reward by the free-support barycenter fixed point
    # x_i = mean_n T sum_j P^n_ij y^n_j (exact for the squared euclidean cost).
    x = smooth_traj(20, 2, 7) * 0.1
    for _ in range(20):
        C = torch.stack([ot.emd(torch.cdist(torch.tensor(x), torch.tensor(d)).double() ** 2) for d in demos])
        x = np.mean([20 * C[n].numpy() @ demos[n] for n in range(4)], axis=0).astype(np.float32)
    best = r(x).sum()
    for d in demos:
        assert best > r(d).sum() + 0.1  # no demo maximises the mean-aggregated reward
    # Figure 3: the barycenter does not look like any demo; it collapses towards the origin
    assert np.linalg.norm(x, axis=1).max() < 0.6 * np.linalg.norm(demos[0], axis=1).max()
    # the barycenter's reward is a local maximum: perturbations only lose
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert r(x + 0.05 * rng.normal(size=x.shape).astype(np.float32)).sum() < best


def test_argmax_maximiser_is_the_demo():
    demos = figure3_demos()
    r = make_rewarder("otil", demos, preprocessor="identity", cost="sqeuclidean", solver="emd", aggregate="argmax", scale=1.0)
    assert r(demos[2]).sum() == pytest.approx(0.0, abs=1e-6)
    assert r.last_info["chosen"] == [2]


@pytest.mark.parametrize("preset", ["otil", "pwil", "gwil", "gdtw"])
def test_expert_against_itself_gets_the_most_reward(preset, demos):
    r = make_rewarder(preset, demos[:1], **({"top_k": 1} if preset == "otil" else {}))
    own = r(demos[0]).sum()
    rng = np.random.default_rng(0)
    for noise in (0.05, 0.2):
        assert own > r(demos[0] + noise * rng.normal(size=demos[0].shape).astype(np.float32)).sum()
    assert own > r(smooth_traj(60, 6, 77)).sum()


def test_top1_picks_the_matching_demo(demos):
    r = make_rewarder("otil", demos, top_k=1)
    for k in range(5):
        r(demos[k] + 0.01 * np.random.default_rng(k).normal(size=demos[k].shape).astype(np.float32))
        assert r.last_info["chosen"] == [k]


def test_reward_k_scores_observation_k(demos):
    agent = demos[0].copy()
    agent[17] += 4.0  # one far-off observation
    for preset in ("otil", "pwil"):
        out = make_rewarder(preset, demos[:1], **({"top_k": 1} if preset == "otil" else {}))(agent)
        assert out.argmin() == 17


def test_batched_solve_equals_one_rewarder_per_demo(demos):
    agent = smooth_traj(50, 6, 9)
    kw = dict(preprocessor="expert_standardize", aggregate="mean", tol=1e-6)
    both = make_rewarder("otil", demos, **kw)
    together = both(agent)
    # per-demo rewarders, with the same (all-demo) statistics
    singles = []
    for d in demos:
        r = make_rewarder("otil", [d], **kw)
        r.preprocessor.mean, r.preprocessor.std = both.preprocessor.mean, both.preprocessor.std
        singles.append(r(agent))
    np.testing.assert_allclose(together, np.mean(singles, 0), atol=2e-5)
    np.testing.assert_allclose(both.last_info["costs"], [-s.sum() / 10 for s in singles], rtol=1e-3)


# a Sinkhorn batch runs until its slowest element converges, a lone demo stops at its own tolerance: tight here
@pytest.mark.parametrize("kw", [{"eps": 0.05, "tol": 1e-6}, {"solver": "emd"}, {"mask": "band", "mask_width": 5, "eps": 0.05,
                                "tol": 1e-6}, {"preset": "temporal_ot"}, {"solver": "dtw"}])
def test_cpu_chunks_of_demos_equal_one_batch(kw, demos, monkeypatch):
    """On a CPU the rewarder solves the demos in chunks that fit in cache: any chunking gives one batch's rewards."""
    import otil.rewards.solve as solve_module

    kw = dict(kw)
    preset = kw.pop("preset", "otil")
    episodes = [smooth_traj(50, 6, 9 + e) for e in range(3)]
    results = {}
    for chunk_bytes in (1, 2 * 50 * 69 * 4, 1 << 40):  # one demo, two demos (the last chunk holds one), all
        monkeypatch.setattr(solve_module, "_CHUNK_BYTES", chunk_bytes)
        r = make_rewarder(preset, demos, **kw)
        calls = [r(e) for e in episodes]
        info = r.last_info
        batched = make_rewarder(preset, demos, **kw).rewards(episodes)  # the several-episode batch, in chunks too
        results[chunk_bytes] = (calls, batched, info)
    (c0, b0, i0), *rest = results.values()
    for c, b, i in rest:
        np.testing.assert_allclose(np.array(c), np.array(c0), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(np.array(b), np.array(b0), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(i["costs"], i0["costs"], rtol=1e-5)
        assert i["chosen"] == i0["chosen"] and i["converged"] == i0["converged"]
    np.testing.assert_allclose(np.array(b0), np.array(c0), rtol=1e-4, atol=1e-6)


def test_cpu_buffers_are_kept_between_calls(demos):
    r = make_rewarder("otil", demos)
    r(smooth_traj(50, 6, 9))
    ptrs = [t.data_ptr() for t in r._work]
    r(smooth_traj(50, 6, 10))
    assert [t.data_ptr() for t in r._work] == ptrs
    r(smooth_traj(40, 6, 10))  # another length: new buffers of its size
    assert r._work[0].shape[1] == 40


def test_demos_of_different_lengths_are_padded_without_mass(demos):
    agent = smooth_traj(40, 6, 9)
    r = make_rewarder("otil", demos, preprocessor="identity", solver="emd", aggregate="mean")
    out = r(agent)
    ref = np.mean([make_rewarder("otil", [d], preprocessor="identity", solver="emd", top_k=1)(agent) for d in demos], 0)
    np.testing.assert_allclose(out, ref, atol=1e-5)


def test_sinkhorn_diagnostics_reported(demos):
    r = make_rewarder("otil", demos)
    r(smooth_traj(61, 6, 3))
    assert r.last_info["converged"] and r.last_info["marginal_error"] < 1e-3 and r.last_info["iterations"] > 1


@pytest.mark.parametrize("solver", ["emd", "greedy", "soft_dtw", "dtw", "identity", "gw", "gdtw"])
def test_solver_overrides_run_and_rank_sensibly(solver, demos):
    r = make_rewarder("otil", demos[:2], solver=solver, top_k=1, preprocessor="identity")
    close = r(demos[0] + 0.01).sum()
    # (a reversed, negated copy would be isometric, which Gromov solvers rightly ignore)
    far = r(np.random.default_rng(0).normal(size=demos[0].shape).astype(np.float32)).sum()
    assert np.isfinite(close) and close > far


def test_gromov_solvers_accept_demos_of_another_dimension(demos):
    agent3d = smooth_traj(50, 3, 1)
    for preset in ("gwil", "gdtw"):
        out = make_rewarder(preset, demos)(agent3d)
        assert out.shape == (50,) and np.isfinite(out).all()


def test_cross_domain_an_isometric_embedding_scores_as_the_demo_itself(demos):
    """GWIL / GDTW compare intra-trajectory distances: the first demo rotated into 9 dimensions (an isometry)
    earns its own in-domain reward, far above a random trajectory of the same dimension."""
    rng = np.random.default_rng(0)
    d = demos[0]
    Q, _ = np.linalg.qr(rng.normal(size=(9, 9)))
    lifted = (np.concatenate([d, np.zeros((len(d), 9 - d.shape[1]), np.float32)], 1) @ Q.T).astype(np.float32)
    rand = rng.normal(size=lifted.shape).astype(np.float32) * float(d.std())
    for preset in ("gwil", "gdtw"):
        r = make_rewarder(preset, demos[:1])
        own, moved, far = (float(r(x).sum()) for x in (d, lifted, rand))
        assert moved == pytest.approx(own, abs=1e-3 * max(1.0, abs(far))), preset
        assert moved > far + 0.5 * abs(far), preset


def test_pwil_exp_squashing_and_concat(demos):
    r = make_rewarder("pwil", demos)
    assert len(r.demos) == 1 and len(r.demos[0]) == sum(len(d[::5]) for d in demos)
    out = r(demos[0])
    assert (out > 0).all() and (out <= 5.0 + 1e-5).all()  # alpha exp(-sigma cost) in (0, alpha]


def test_state_dict_round_trip(demos):
    # P = 2: the statistics of episode 0 are reused in episode 1, so state matters
    r = make_rewarder("otil", demos, update_every=2)
    r(demos[1])
    r2 = make_rewarder("otil", demos, update_every=2)
    r2.load_state_dict(r.state_dict())
    fresh = make_rewarder("otil", demos, update_every=2)(demos[2])
    resumed, original = r2(demos[2]), r(demos[2])
    np.testing.assert_allclose(resumed, original, atol=1e-6)
    assert np.abs(resumed - fresh).max() > 1e-4


@pytest.mark.parametrize("preset", PRESETS)
def test_plain_float64_numpy_inputs_work(preset):
    # np.cumsum, np.random.normal & co. give float64: the rewarder computes in float32 whatever comes in
    rng = np.random.default_rng(0)
    demos = [np.cumsum(rng.normal(size=(40, 3)), axis=0) for _ in range(3)]
    r = make_rewarder(preset, demos)(np.cumsum(rng.normal(size=(30, 3)), axis=0))
    assert r.dtype == np.float32 and r.shape == (30,) and np.isfinite(r).all()


@pytest.mark.parametrize("preset", ["otil", "pwil", "sil", "temporal_ot", "gwil"])
def test_several_episodes_at_once_are_the_episodes_one_by_one(preset, demos):
    rng = np.random.default_rng(3)
    episodes = [smooth_traj(60, 6, 10 + s) + rng.normal(scale=0.1, size=(60, 6)) for s in range(5)]
    # a batched Sinkhorn runs until its slowest element converges: where every element converges within a
    # few iterations of the others (eps 0.1 here), the episodes agree to float32 rounding; at eps 0.01 on
    # these costs one episode hits max_iter and the others run on with it, agreeing to about the tolerance
    kw = {"eps": 0.1, "tol": 1e-6} if preset in ("otil", "sil") else {}
    one, many = make_rewarder(preset, demos, **kw), make_rewarder(preset, demos, **kw)
    want = [one(e) for e in episodes]  # rolling agent statistics: each call sees the episodes so far
    got = many.rewards(episodes)
    assert many.batchable() == (preset in ("otil", "pwil", "sil"))  # temporal_ot: context cost; gwil: Gromov
    for w, g in zip(want, got):
        np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-8)
    assert many.episodes == one.episodes == 5 and many.last_info["chosen"] == one.last_info["chosen"]
    mixed = many.rewards([episodes[0], episodes[1][:40]])  # two lengths: one call each
    assert [len(r) for r in mixed] == [60, 40]
    with pytest.raises(Exception, match="NaN"):
        many.rewards([episodes[0], np.full((60, 6), np.nan)])


def test_sinkhorn_warm_starts_from_the_last_episode_and_a_resume_keeps_it(demos):
    # the same plan to within the tolerance, in fewer iterations; the potentials travel in the state
    rng = np.random.default_rng(4)
    base = smooth_traj(60, 6, 7)
    episodes = [base + rng.normal(scale=0.02, size=base.shape).astype(np.float32) for _ in range(3)]
    kw = {"preprocessor": "expert_standardize", "tol": 1e-5}  # fixed statistics: only the solver's start differs
    warm, cold = make_rewarder("otil", demos, warm_start=True, **kw), make_rewarder("otil", demos, **kw)
    assert cold.config.warm_start is False  # the DMC default
    assert make_rewarder("otil", demos, setting="atari").config.warm_start is True  # the Atari default
    for e in episodes[:2]:
        rw, rc = warm(e), cold(e)
        np.testing.assert_allclose(rw, rc, rtol=0, atol=1e-3 * np.abs(rc).max())
    assert warm.last_info["iterations"] < cold.last_info["iterations"]
    np.testing.assert_array_equal(cold(episodes[0]), cold(episodes[0]))  # cold calls are pure
    resumed = make_rewarder("otil", demos, warm_start=True, **kw)
    resumed.load_state_dict(warm.state_dict())
    np.testing.assert_array_equal(resumed(episodes[2]), warm(episodes[2]))
    fresh = make_rewarder("otil", demos, warm_start=True, **kw)
    fresh.load_state_dict({**warm.state_dict(), "potentials": None})  # a checkpoint from before: a cold start
    assert fresh(episodes[2]).tolist() != warm(episodes[2]).tolist()


@pytest.mark.parametrize("kw, match", [
    ({"warm_start": "yes"}, "warm_start must be True or False"),
    ({"solver": "emd", "warm_start": True}, "warm_start applies to solver='sinkhorn'"),
])
def test_warm_start_is_checked(kw, match, demos):
    from otil.rewards import RewarderInputError

    with pytest.raises(RewarderInputError, match=match):
        make_rewarder("otil", demos, **kw)
    assert make_rewarder("otil", demos, solver="emd", warm_start=False).config.warm_start is False


def test_a_warm_start_that_does_not_converge_in_a_cold_solves_iterations_restarts_cold(demos):
    kw = {"preprocessor": "expert_standardize"}
    warm, cold = make_rewarder("otil", demos, warm_start=True, **kw), make_rewarder("otil", demos, **kw)
    agent = smooth_traj(60, 6, 8)
    warm(agent)
    n_cold = warm._cold_iterations
    assert n_cold == warm.last_info["iterations"] > 10
    # potentials far from any plan of this episode: their solve cannot converge within the budget
    warm._potentials = torch.tensor(np.random.default_rng(0).uniform(-0.05, 0.05, size=warm._potentials.shape),
                                    dtype=warm._potentials.dtype)
    warm._cold_iterations = 10
    np.testing.assert_array_equal(warm(agent), cold(agent))  # the restart is the cold solve
    assert warm.last_info["converged"] and warm.last_info["iterations"] == 10 + cold.last_info["iterations"]
