import numpy as np
import ot as pot
import pytest
import torch

from otil.ot import OTInputError, sinkhorn, sinkhorn_row_costs
from tests.conftest import cosine_cost, smooth_traj


def pot_plan(C, a, b, eps):
    return pot.sinkhorn(a, b, C, eps, numItermax=200_000, stopThr=1e-13, method="sinkhorn_log")


@pytest.mark.parametrize("n,m,eps", [(7, 9, 0.05), (30, 20, 0.01), (50, 50, 0.1)])
def test_matches_pot_float64(rng, n, m, eps):
    C = rng.uniform(0, 2, size=(n, m))
    a = rng.uniform(0.1, 1, size=n); a /= a.sum()
    b = rng.uniform(0.1, 1, size=m); b /= b.sum()
    P = sinkhorn(torch.tensor(C), torch.tensor(a), torch.tensor(b), eps=eps, tol=1e-11, max_iter=100_000)
    np.testing.assert_allclose(P.numpy(), pot_plan(C, a, b, eps), atol=1e-9)


def test_batched_and_padded_match_pot_per_element(rng):
    B, n, m = 4, 12, 15
    C = rng.uniform(0, 2, size=(B, n, m))
    lens_a, lens_b = [12, 8, 5, 12], [15, 15, 3, 9]
    a = np.zeros((B, n)); b = np.zeros((B, m))
    for k in range(B):
        a[k, : lens_a[k]] = 1 / lens_a[k]
        b[k, : lens_b[k]] = 1 / lens_b[k]
    P, info = sinkhorn(torch.tensor(C), torch.tensor(a), torch.tensor(b), eps=0.02, tol=1e-11, max_iter=100_000, return_info=True)
    assert info.converged
    for k in range(B):
        ref = pot_plan(C[k, : lens_a[k], : lens_b[k]], a[k, : lens_a[k]], b[k, : lens_b[k]], 0.02)
        np.testing.assert_allclose(P[k, : lens_a[k], : lens_b[k]].numpy(), ref, atol=1e-9)
        assert P[k, lens_a[k]:].abs().max() == 0 if lens_a[k] < n else True
        assert P[k, :, lens_b[k]:].abs().max() == 0 if lens_b[k] < m else True


def test_leading_batch_dims_and_broadcast_weights(rng):
    C = torch.tensor(rng.uniform(0, 2, size=(2, 3, 6, 5)))
    P = sinkhorn(C, eps=0.05, tol=1e-10, max_iter=10_000)
    assert P.shape == C.shape
    flat = sinkhorn(C.reshape(6, 6, 5), eps=0.05, tol=1e-10, max_iter=10_000)
    torch.testing.assert_close(P.reshape(6, 6, 5), flat)


def test_float32_cosine_eps_001_no_underflow():
    # Costs in [0, 2] at eps = 0.01: the naive kernel exp(-C/eps) underflows in float32.
    X = torch.tensor(np.stack([smooth_traj(300, 24, s) for s in range(3)]))
    Y = torch.tensor(smooth_traj(250, 24, 99))[None]
    C = cosine_cost(Y, X)
    assert torch.exp(-C / 0.01).min() == 0  # the naive kernel really underflows
    P, info = sinkhorn(C, eps=0.01, tol=1e-4, return_info=True)
    assert P.dtype == torch.float32 and torch.isfinite(P).all()
    assert info.converged and info.marginal_error.max() < 1e-4
    ref = np.stack([pot_plan(C[k].double().numpy(), np.ones(250) / 250, np.ones(300) / 300, 0.01) for k in range(3)])
    assert np.abs(P.double().numpy() - ref).sum((1, 2)).max() < 1e-3


def test_log_and_stabilized_methods_agree(rng):
    C = torch.tensor(rng.uniform(0, 2, size=(3, 40, 30)))
    P1 = sinkhorn(C, eps=0.01, tol=1e-10, max_iter=20_000)
    P2 = sinkhorn(C, eps=0.01, tol=1e-10, max_iter=20_000, method="log")
    torch.testing.assert_close(P1, P2, atol=1e-8, rtol=0)


def test_overrelaxation_is_faster_and_same_answer():
    C = cosine_cost(torch.tensor(smooth_traj(200, 8, 1))[None], torch.tensor(smooth_traj(200, 8, 2))[None]).double()
    P1, i1 = sinkhorn(C, eps=0.01, tol=1e-6, omega=1.0, max_iter=50_000, return_info=True)
    P2, i2 = sinkhorn(C, eps=0.01, tol=1e-6, return_info=True)
    assert i2.iterations < i1.iterations / 2
    assert (P1 - P2).abs().sum() < 1e-5


def test_large_omega_is_rolled_back_not_diverging(rng):
    C = torch.tensor(rng.uniform(0, 2, size=(2, 60, 60)))
    P, info = sinkhorn(C, eps=0.01, omega=1.99, tol=1e-8, max_iter=20_000, return_info=True)
    assert torch.isfinite(P).all() and info.converged


def test_huge_cost_scale_is_finite():
    C = torch.tensor([[0.0, 1e4], [1e4, 0.0]], dtype=torch.float32)
    P = sinkhorn(C, eps=0.01, tol=1e-6)  # assert_close: 1e-5
    torch.testing.assert_close(P, torch.tensor([[0.5, 0.0], [0.0, 0.5]]))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(C=torch.tensor([[float("nan"), 1.0]])), "NaN"),
        (dict(C=torch.zeros(0, 3)), "empty"),
        (dict(C=torch.zeros(3)), "shape"),
        (dict(C=torch.zeros(2, 2), a=torch.tensor([1.0, -1.0])), "negative"),
        (dict(C=torch.zeros(2, 2), a=torch.tensor([0.0, 0.0])), "zero total mass"),
        (dict(C=torch.zeros(2, 2), b=torch.ones(3)), "shape"),
        (dict(C=torch.zeros(2, 2), eps=0.0), "eps"),
        (dict(C=torch.zeros(2, 2), omega=2.5), "omega"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(OTInputError, match=match):
        sinkhorn(**kwargs)


@pytest.mark.parametrize("dim", [-1, -2])
def test_floored_logsumexp_matches_torch_far_below_zero(rng, dim):
    from otil.ot._stabilized import _logsumexp_

    # -C / eps of the cosine cost at eps = 0.01 spans [-200, 0]; -inf entries are padding
    X = torch.tensor(rng.uniform(-200.0, 0.0, (40, 30)), dtype=torch.float32)
    X[3, :5] = -torch.inf
    X[:, 7] = -torch.inf  # a column of padding: -inf when reduced along dim -2
    X[11, :] = -torch.inf  # a row of padding: -inf when reduced along dim -1
    want = torch.logsumexp(X, dim=dim)
    got = _logsumexp_(X.clone(), dim=dim)
    assert torch.equal(torch.isinf(got), torch.isinf(want)) and bool(torch.isinf(want).any())
    fin = torch.isfinite(want)
    torch.testing.assert_close(got[fin], want[fin], rtol=1e-6, atol=1e-5)


def test_out_receives_the_plan_and_a_wrong_out_is_refused(rng):
    C = torch.tensor(rng.uniform(0, 2, size=(3, 40, 30)), dtype=torch.float32)
    want = sinkhorn(C, eps=0.01)
    out = torch.full_like(C, float("nan"))
    got = sinkhorn(C, eps=0.01, out=out)
    assert got.data_ptr() == out.data_ptr()
    torch.testing.assert_close(got, want, atol=0, rtol=0)
    for bad in (torch.empty(3, 40, 29), torch.empty(3, 40, 30, dtype=torch.float64),
                torch.empty(3, 30, 40).transpose(-1, -2), C):
        with pytest.raises(OTInputError, match="out must be"):
            sinkhorn(C, eps=0.01, out=bad)


@pytest.mark.parametrize("method", ["stabilized", "log"])
def test_row_costs_are_the_plans_row_sums_of_c_times_p(rng, method):
    """`sinkhorn_row_costs` = (sinkhorn(...) * C).sum(-1), with padding, a mask, a batch, several chunks,
    POT's plan as the anchor; float32 as the rewarder calls it; numpy in, numpy out."""
    from otil.ot import sinkhorn_row_costs

    B, n, m = 3, 40, 30
    C = torch.tensor(rng.uniform(0, 2, size=(B, n, m)))
    b = torch.ones(B, m, dtype=C.dtype)
    b[1, 20:] = 0.0  # a padded demo
    mask = torch.ones(B, n, m, dtype=torch.bool)
    mask[2] = (torch.arange(n)[:, None] - torch.arange(m)[None, :]).abs() < 15  # a band
    kw = dict(eps=0.05, tol=1e-10, max_iter=100_000, method=method)
    for msk in (None, mask):
        rows, info = sinkhorn_row_costs(C, None, b, mask=msk, **kw)
        P = sinkhorn(C, None, b, mask=msk, **kw)
        np.testing.assert_allclose(rows.numpy(), (P * C).sum(-1).numpy(), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(info.value.numpy(), (P * C).sum((-2, -1)).numpy(), rtol=1e-9)
    ref = pot_plan(C[1, :, :20].numpy(), np.full(n, 1 / n), np.full(20, 1 / 20), 0.05)
    np.testing.assert_allclose(sinkhorn_row_costs(C, None, b, **kw)[0][1].numpy(),
                               (ref * C[1, :, :20].numpy()).sum(-1), rtol=1e-7)
    C32, b32 = C.float(), b.float()
    out = torch.empty_like(C32)
    r32, _ = sinkhorn_row_costs(C32, None, b32, eps=0.05, method=method, out=out)
    P32 = sinkhorn(C32, None, b32, eps=0.05, method=method)
    np.testing.assert_allclose(r32.numpy(), (P32 * C32).sum(-1).numpy(), rtol=1e-5)
    r_np, info_np = sinkhorn_row_costs(C.numpy(), None, b.numpy(), **kw)
    assert isinstance(r_np, np.ndarray) and r_np.shape == (B, n) and isinstance(info_np.value, np.ndarray)
    with pytest.raises(OTInputError, match="out must be"):
        sinkhorn_row_costs(C32, None, b32, out=torch.empty(2, 2))


def _shipped_demo_costs(task: str) -> list[torch.Tensor]:
    """Demo 0 of a shipped set against each other demo: the otil preset's agent-standardised cosine costs."""
    import os

    from otil.data import load_demos
    from otil.experiments.grid import DEMO_DIR

    obs = [np.asarray(o, np.float32) for o in load_demos(os.path.join(DEMO_DIR, f"{task}.npz")).observations]
    m, s = obs[0].mean(0), obs[0].std(0)
    s = np.where(s < 1e-6, 1.0, s)
    x = torch.tensor((obs[0] - m) / s)
    return [cosine_cost(x[None], torch.tensor((d - m) / s)[None]) for d in obs[1:]]


def test_the_reported_marginal_error_is_the_returned_plans():
    # A kernel rebuilt from the potentials after a block used to return the stale error of the block's iterate
    # (a hopper_stand demo: 2e-4 reported, 4.6e-2 in the plan, 40% of one demo's OT cost missing).
    for C in _shipped_demo_costs("hopper_stand_sb3"):
        P, info = sinkhorn(C, eps=0.01, return_info=True, warn=False)
        n, m = C.shape[-2:]
        true_err = float((P.sum(-1) - 1 / n).abs().sum() + (P.sum(-2) - 1 / m).abs().sum())
        assert true_err == pytest.approx(float(info.marginal_error.max()), rel=1e-3, abs=1e-6)
        assert info.converged and true_err < 1e-3


def test_omega_raised_from_the_rate_is_faster_on_slow_demo_sets_and_same_answer(monkeypatch):
    from otil.ot import _stabilized

    costs = [C.double() for C in _shipped_demo_costs("walker_walk")[:4]]  # float64: no rounding floor at tol
    fixed, adaptive = [], []
    for flag, out in ((False, fixed), (True, adaptive)):
        monkeypatch.setattr(_stabilized, "_ADAPT", flag)
        out.extend(sinkhorn(C, eps=0.01, tol=1e-6, max_iter=20_000, return_info=True) for C in costs)
    assert sum(i.iterations for _, i in adaptive) < 0.75 * sum(i.iterations for _, i in fixed)
    for (P1, _), (P2, _) in zip(fixed, adaptive):
        assert (P1 - P2).abs().sum() < 1e-5


def test_checks_are_spaced_by_the_observed_rate():
    from otil.ot._stabilized import _log_rate, _next_block

    def nb(last, now):
        return _next_block(_log_rate(last, now), now[0], now[1], 1e-3, 5)

    assert nb((0, float("inf")), (5, 0.5)) == 5  # no rate yet
    assert nb((10, 1e-1), (20, 1e-2)) == 10  # 10x per 10 iterations: 10 more
    assert nb((10, 1e-1), (20, 1e-1 * 0.9**10)) == 20  # slower: capped at the 20 done
    assert nb((10, 1e-2), (20, 2e-2)) == 5  # error rose: back to check_every
    assert nb((10, 1e-2), (20, 1.1e-3)) == 1


def _trajectory_costs(seed, n=300, m=250):
    """Cosine costs of an agent-like trajectory against a demo-like one (eps 0.01 takes 100+ iterations)."""
    X = torch.tensor(smooth_traj(m, 24, 99))[None]
    Y = torch.tensor(smooth_traj(n, 24, seed))[None]
    return cosine_cost(Y, X).double()


def test_warm_start_from_a_neighbouring_solve_is_the_same_plan_in_fewer_iterations():
    # the next agent episode against the same demo: the previous solve's column potentials as the start
    C0 = _trajectory_costs(1)
    noise = np.random.default_rng(3).normal(size=C0.shape)
    C1 = C0 + 0.0005 * torch.tensor(noise, dtype=C0.dtype)
    _, first = sinkhorn(C0, eps=0.01, tol=1e-6, return_info=True)
    assert first.g is not None and first.g.shape == (1, C0.shape[-1])
    _, again = sinkhorn(C0, eps=0.01, tol=1e-6, return_info=True, init_g=first.g)
    assert first.iterations > 20 and again.iterations <= 5  # from its own fixed point: done at the first check
    ref = pot_plan(C1[0].numpy(), np.ones(300) / 300, np.ones(250) / 250, 0.01)
    P_cold, cold = sinkhorn(C1, eps=0.01, tol=1e-6, return_info=True)
    P_warm, warm = sinkhorn(C1, eps=0.01, tol=1e-6, return_info=True, init_g=first.g)
    assert cold.converged and warm.converged and warm.iterations < cold.iterations
    for P in (P_cold, P_warm):  # both the fixed point, to the tolerance
        assert np.abs(P[0].numpy() - ref).sum() < 1e-5
    rows, info = sinkhorn_row_costs(C1, eps=0.01, tol=1e-6, init_g=first.g)
    assert info.iterations == warm.iterations
    torch.testing.assert_close(rows, (P_warm * C1).sum(-1), rtol=1e-6, atol=1e-9)


def test_a_far_off_warm_start_still_converges_to_the_plan(rng):
    # potentials that give some columns no mass at all (e^-500 below the rest): lifted, then iterated
    C = _trajectory_costs(2)
    bad = torch.tensor(rng.uniform(-5, 5, size=(1, C.shape[-1])), dtype=C.dtype)
    P, info = sinkhorn(C, eps=0.01, tol=1e-5, return_info=True, init_g=bad)
    ref = pot_plan(C[0].double().numpy(), np.ones(300) / 300, np.ones(250) / 250, 0.01)
    assert info.converged and torch.isfinite(P).all()
    assert np.abs(P[0].double().numpy() - ref).sum() < 1e-4


def test_warm_start_with_padded_columns(rng):
    C = torch.tensor(rng.uniform(0, 2, size=(2, 12, 15)))
    b = torch.zeros(2, 15, dtype=C.dtype)
    b[0, :15], b[1, :9] = 1 / 15, 1 / 9
    _, first = sinkhorn(C, None, b, eps=0.05, tol=1e-10, max_iter=100_000, return_info=True)
    assert first.g[1, 9:].abs().max() == 0  # padding has no potential
    P, info = sinkhorn(C + 0.01, None, b, eps=0.05, tol=1e-10, max_iter=100_000, return_info=True, init_g=first.g)
    ref = sinkhorn(C + 0.01, None, b, eps=0.05, tol=1e-10, max_iter=100_000)
    assert info.converged and P[1, :, 9:].abs().max() == 0
    torch.testing.assert_close(P, ref, atol=1e-9, rtol=0)


@pytest.mark.parametrize("init_g,kwargs,match", [
    (torch.zeros(1, 7), {}, "init_g must be a tensor of shape"),
    (torch.full((1, 5), float("nan")), {}, "non-finite"),
    (torch.zeros(1, 5), {"method": "log"}, "stabilised iteration only"),
])
def test_bad_warm_start(init_g, kwargs, match):
    with pytest.raises(OTInputError, match=match):
        sinkhorn(torch.rand(1, 4, 5), eps=0.1, init_g=init_g, **kwargs)


def test_a_rebuilt_kernel_with_padding_does_not_overflow(rng, monkeypatch):
    # The kernel is rebuilt from the potentials (exp(alpha_i + beta_j - C_ij / eps)) once the absorbed scalings
    # have drifted; forced here at every absorb. Costs in [1, 2] at eps 0.01 put alpha near 100-200, so a padded
    # column (potential 0, cost 0 here) would be exp(100+) = inf in float32 before it is zeroed: a warning on a
    # CPU, and inf * 0 = NaN where padding is zeroed by a product. Seen in a Freeway run (demos of unequal length).
    from otil.ot import _stabilized

    monkeypatch.setattr(_stabilized, "_ABSORB", 0.0)
    monkeypatch.setattr(_stabilized, "_REBUILD", 0.0)
    C = torch.tensor(rng.uniform(1, 2, size=(2, 40, 50)), dtype=torch.float32)
    C[1, :, 35:] = 0.0
    b = torch.zeros(2, 50)
    b[0], b[1, :35] = 1 / 50, 1 / 35
    with np.errstate(over="raise", invalid="raise"):
        P, info = sinkhorn(C, None, b, eps=0.01, tol=1e-4, max_iter=5_000, return_info=True)
    assert info.converged and torch.isfinite(P).all() and P[1, :, 35:].abs().max() == 0
    ref = pot_plan(C[1, :, :35].double().numpy(), np.full(40, 1 / 40), np.full(35, 1 / 35), 0.01)
    assert np.abs(P[1, :, :35].double().numpy() - ref).sum() < 1e-3
