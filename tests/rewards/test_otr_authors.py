"""The otr preset against a direct transcription of OTR's rewarder (Luo, Jiang, Sun and Rocktäschel, ICLR 2023).

From the authors' code (ethanluoyc/optimal_transport_reward): ``otr/agents/otil/rewarder.py``
(``OTILRewarder`` with the default ``NoOpPreprocessor``, ott's ``Cosine`` cost, ``sinkhorn`` at epsilon
0.01 for at most 100 iterations with threshold 1e-9, the coupling from the potentials, per-step costs
``einsum('ij,ij->i', P, C)``, ``aggregate_top_k`` with k = 1, which ranks demos by the sum of their squashed
rewards) and ``otr/train_offline.py`` with ``configs/otr_iql_mujoco.py`` (``squashing_exponential`` with
alpha 5 and beta 5 * episode_length / atom_size). ott's lse-mode Sinkhorn is written out as we read it:
a column (g) update, then a row (f) update, in float64.
"""

import numpy as np
import pytest
from scipy.special import logsumexp

from otil.rewards import make_rewarder, preset_defaults
from tests.conftest import smooth_traj


def _authors_otr(agent, demos, *, eps=0.01, iters=100, alpha=5.0, beta=5.0):
    x = np.asarray(agent, np.float64)
    n, d = x.shape
    rewards = []
    for demo in demos:
        y = np.asarray(demo, np.float64)
        C = 1.0 - (x @ y.T) / (np.linalg.norm(x, axis=1)[:, None] * np.linalg.norm(y, axis=1)[None, :])
        loga, logb = np.full(n, -np.log(n)), np.full(len(y), -np.log(len(y)))
        f, g = np.zeros(n), np.zeros(len(y))
        for _ in range(iters):
            g = eps * logb - eps * logsumexp((f[:, None] - C) / eps, axis=0)
            f = eps * loga - eps * logsumexp((g[None, :] - C) / eps, axis=1)
        P = np.exp((f[:, None] + g[None, :] - C) / eps)
        ot_costs = np.einsum("ij,ij->i", P, C)
        rewards.append(alpha * np.exp(beta * n / d * -ot_costs))  # squashing_exponential(beta * T / atom_size)
    rewards = np.stack(rewards)
    return rewards[int(np.argmax(rewards.sum(-1)))]  # aggregate_top_k, k = 1


def test_the_preset_is_the_authors_choices():
    d = preset_defaults("otr", pixels=False)
    assert (d["preprocessor"], d["cost"], d["solver"], d["eps"], d["max_iter"], d["squash"], d["scale"], d["beta"],
            d["aggregate"], d["top_k"], d["reward_norm"]) == ("identity", "cosine", "sinkhorn_log", 0.01, 100,
                                                              "exp_atom", 5.0, 5.0, "topk_reward", 1, "none")


@pytest.mark.parametrize("T", [40, 150])
def test_otr_equals_the_authors_reward(T):
    demos = [smooth_traj(T, 6, i) + 1.5 for i in range(4)]
    r = make_rewarder("otr", demos)
    for seed in (20, 21, 22):
        agent = smooth_traj(T, 6, seed) + 1.5
        got, want = r(agent), _authors_otr(agent, demos)
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6 * np.abs(want).max())
    assert r.last_info["non_converged"] >= 0  # 100 iterations, as published: counted, not warned about


def test_each_of_otrs_choices_matters():
    # (the demo ranking is tested below: on these trajectories the closest demo is also the best rewarded)
    T = 60
    demos = [smooth_traj(T, 6, i) + 1.5 for i in range(4)]
    agent = smooth_traj(T, 6, 30) + 1.5
    want = _authors_otr(agent, demos)
    for kw in ({"squash": "exp"}, {"preprocessor": "agent_standardize"}, {"beta": 2.0}):
        got = make_rewarder("otr", demos, **kw)(agent)
        assert np.abs(got - want).max() > 1e-3 * np.abs(want).max(), kw


def test_topk_reward_ranks_demos_by_their_squashed_rewards_not_their_ot_cost():
    import torch

    from otil.rewards.aggregate import aggregate

    R = torch.tensor([[1.0, 1.0, 1.0], [0.1, 0.1, 9.0], [2.0, 0.0, 0.0]])  # sums 3, 9.2, 2
    costs = torch.tensor([0.1, 0.5, 0.2])  # demo 0 is the closest
    assert aggregate(R, costs, kind="topk", top_k=1)[1] == [0]
    assert aggregate(R, costs, kind="topk_reward", top_k=1)[1] == [1]
    out, chosen = aggregate(R, costs, kind="topk_reward", top_k=2)
    assert chosen == [1, 0] and torch.allclose(out, (R[1] + R[0]) / 2)
