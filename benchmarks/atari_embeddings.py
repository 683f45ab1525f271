"""Screen reward embeddings for Atari with the ranking proxy: do they order episodes as the true return does?

Run:  python benchmarks/atari_embeddings.py --demos FREEWAY_DEMOS.npz [--env atari:Freeway]
      [--expert data/experts/Freeway] [--inverse-steps 1500]
      (make the demos with: otil demos --expert data/experts/Freeway --num 10 --out FREEWAY_DEMOS.npz)

The proxy of issue 42 (`otil rescore` on a finished run), on a fixed episode set instead of a run's own:
the shipped DQN expert played epsilon-greedily at epsilon 1 (four episodes: random play), 0.9, 0.8, ..., 0
(one each), so that the true returns spread from 0 to the expert's. Each candidate embedding is put in the
OTIL preset (Eq. 10's rewarder, cosine cost, Sinkhorn, top-1) as a frozen encoder, every episode is scored
against the demos, and Spearman's rho of the imitation returns with the true returns is printed, over all
episodes and over those at epsilon < 1 only (random play excluded). Beside it, the per-step credit at
epsilon 1, 0.7, 0.4 and 0.1: within one episode, the mean reward of the steps that took the expert's own
action minus that of the others (what DQN learns from; an embedding can rank whole episodes right and still
pay the expert's action less, as the first motion encoder did). Candidates, each observation-only on the
demonstrator's side:

- ``random``: a randomly initialised Nature CNN (the paper's embedding before its first sync);
- ``tcn``, ``tcn_conv``: the ``tcn_encoder`` preprocessor's network (`otil.rewards.pretrain`, nature arch,
  trained on the demos' frames), with and without its 50-d trunk;
- ``pool4``, ``pool2``: the newest frame average-pooled to 21 x 21 or 42 x 42 (no learning);
- ``pool4_diff``: the same with the difference to the stack's oldest frame (motion) beside it;
- ``inverse``: a Nature CNN + trunk trained as the encoder of an inverse-dynamics model, a_t from
  (f(o_t), f(o_{t+1})) (Pathak et al. 2017, "Curiosity-driven Exploration by Self-supervised Prediction",
  Section 2.2: features of what the agent controls), on ``--random-episodes`` episodes of random play (the
  seed phase of a run; the agent's own actions, never the demonstrator's). Its held-out accuracy is printed
  (chance 1/3 on Freeway's three actions).
- ``motion``: the ``motion_encoder`` preprocessor's network (`otil.rewards.motion`): an inverse-dynamics model
  on one observation, the action a_{t-1} from the difference of o_t's newest frame to the frame before it
  (both in o_t's stack: what the last action moved), through two convolutions max-pooled over the image
  and a linear layer whose 50 outputs are the embedding, trained on the same random play (``--motion-steps``).
"""

from __future__ import annotations

import argparse
import functools
import platform
import time
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from scipy.stats import spearmanr
from torch import nn

EPSILONS = (1.0, 1.0, 1.0, 1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.0)
#: the episodes whose per-step credit is printed (the first episode at each)
CREDIT_EPSILONS = (1.0, 0.7, 0.4, 0.1)


def play(env: Any, policy: Any, epsilon: float, rng: np.random.Generator, seed: int) -> tuple[np.ndarray, ...]:
    """One episode: (stacked observations T+1, actions T, true return, the policy's own action at each step T)."""
    obs, _ = env.reset(seed=seed)
    observations, actions, greedy, ret, done = [obs], [], [], 0.0, False
    while not done:
        greedy.append(policy(obs))
        a = int(rng.integers(env.action_space.n)) if rng.random() < epsilon else greedy[-1]
        obs, r, term, trunc, _ = env.step(a)
        observations.append(obs)
        actions.append(a)
        ret += float(r)
        done = term or trunc
    return np.stack(observations), np.asarray(actions), np.float64(ret), np.asarray(greedy)


class Pool(nn.Module):
    """The newest frame average-pooled by ``k`` (and, with ``diff``, its difference to the oldest frame)."""

    def __init__(self, k: int, diff: bool = False) -> None:
        super().__init__()
        self.k, self.diff = k, diff

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.float() / 255.0
        parts = [x[:, -1:], x[:, -1:] - x[:, :1]] if self.diff else [x[:, -1:]]
        return F.avg_pool2d(torch.cat(parts, 1), self.k).flatten(1)


def train_inverse(episodes: list[tuple[np.ndarray, np.ndarray]], num_actions: int, steps: int,
                  seed: int = 0) -> tuple[nn.Module, float]:
    """An inverse-dynamics model's encoder (`TCNEncoder`, nature arch), and its held-out action accuracy."""
    from otil.rewards.pretrain import TCNEncoder

    torch.manual_seed(seed)
    enc = TCNEncoder(obs_shape=tuple(episodes[0][0].shape[1:]), arch="nature")  # type: ignore[arg-type]
    head = nn.Sequential(nn.Linear(100, 256), nn.ReLU(), nn.Linear(256, num_actions))
    opt = torch.optim.Adam([*enc.parameters(), *head.parameters()], lr=3e-4)
    o = np.concatenate([obs[:-1] for obs, _ in episodes])
    o2 = np.concatenate([obs[1:] for obs, _ in episodes])
    a = torch.as_tensor(np.concatenate([act for _, act in episodes]))
    n, rng = len(a) * 9 // 10, np.random.default_rng(seed)

    def logits(i: np.ndarray) -> torch.Tensor:
        return head(torch.cat([enc(torch.as_tensor(o[i])), enc(torch.as_tensor(o2[i]))], -1))

    for _ in range(steps):
        i = rng.integers(0, n, 128)
        loss = F.cross_entropy(logits(i), a[i])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        held = np.arange(n, len(a))
        acc = float((logits(held).argmax(-1) == a[held]).float().mean())
    return enc.eval().requires_grad_(False), acc


def credit(step_rewards: np.ndarray, actions: np.ndarray, greedy: np.ndarray) -> float:
    """The per-step credit DQN learns from: the mean reward of the steps that took the expert's own action
    minus that of the steps that took another (positive: the reward points at the expert's play)."""
    took = actions == greedy
    if took.all() or not took.any():
        return float("nan")
    return float(step_rewards[took].mean() - step_rewards[~took].mean())


def _motion(episodes: list[tuple[np.ndarray, np.ndarray]], num_actions: int, steps: int) -> tuple[nn.Module, float]:
    """The ``motion_encoder`` preprocessor's network (`otil.rewards.motion`) on (o_{t+1}, a_t) of ``episodes``."""
    from otil.rewards.motion import train_motion

    net, info = train_motion(np.concatenate([obs[1:] for obs, _ in episodes]),
                             np.concatenate([act for _, act in episodes]), frame_channels=1, discrete=True,
                             num_actions=num_actions, steps=steps, seed=0)
    return net, info["heldout_accuracy"]


def _with_acc(trained: tuple[nn.Module, float]) -> tuple[nn.Module, str]:
    return trained[0], f" (held-out accuracy {trained[1]:.2f})"


def main() -> None:
    from otil import envs
    from otil.agents.dqn import NatureEncoder
    from otil.data.demos import load_demos
    from otil.rewards import make_rewarder
    from otil.rewards.pretrain import train_tcn
    from otil.train.saved import load_run

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--demos", required=True, help="the demo set the rewarders score against")
    ap.add_argument("--env", default="atari:Freeway")
    ap.add_argument("--expert", default="data/experts/Freeway", help="the run whose epsilon-greedy play is scored")
    ap.add_argument("--inverse-steps", type=int, default=1500, help="inverse-dynamics training steps (batch 128)")
    ap.add_argument("--motion-steps", type=int, default=2000, help="the motion model's training steps (batch 64)")
    ap.add_argument("--random-episodes", type=int, default=10, help="random-play episodes it trains on")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--only", nargs="+", help="screen these candidates only (default: all)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    demos = load_demos(args.demos, "pixels", env_id=args.env)
    agent, env, _ = load_run(args.expert, seed=0)
    rng = np.random.default_rng(0)
    policy = lambda obs: int(agent.act(obs, 10**9, eval_mode=True))  # noqa: E731
    scored = [play(env, policy, e, rng, 100 + k) for k, e in enumerate(EPSILONS)]
    true = np.array([ret for _, _, ret, _ in scored])
    print(f"# {platform.processor() or platform.machine()}, {args.env}: {len(scored)} episodes at epsilon "
          f"{', '.join(f'{e:g}' for e in EPSILONS)}; true returns {', '.join(f'{r:g}' for r in true)}")
    random_play = [play(env, policy, 1.0, rng, 5000 + k)[:2] for k in range(args.random_episodes)]

    n_act = int(env.action_space.n)

    @functools.cache
    def tcn() -> nn.Module:  # trained once for both of its candidates
        return train_tcn([np.asarray(d) for d in demos.observations], steps=400, seed=0, arch="nature")[0]

    builders = {
        "random": lambda: (NatureEncoder(demos.observations[0].shape[1]), ""),
        "tcn": lambda: (tcn(), ""),
        "tcn_conv": lambda: (tcn().conv, ""),
        "pool4": lambda: (Pool(4), ""), "pool2": lambda: (Pool(2), ""), "pool4_diff": lambda: (Pool(4, diff=True), ""),
        "inverse": lambda: _with_acc(train_inverse(random_play, n_act, args.inverse_steps)),
        "motion": lambda: _with_acc(_motion(random_play, n_act, args.motion_steps)),
    }
    unknown = set(args.only or ()) - set(builders)
    if unknown:
        raise SystemExit(f"unknown --only {', '.join(sorted(unknown))}; valid: {', '.join(builders)}")
    candidates = {}
    for name in args.only or builders:
        torch.manual_seed(0)
        net, note = builders[name]()
        candidates[name + note] = net
    credit_at = [EPSILONS.index(e) for e in CREDIT_EPSILONS]
    print("| embedding | rho, all episodes | rho, epsilon < 1 | "
          + " | ".join(f"credit, epsilon {EPSILONS[k]:g}" for k in credit_at) + " | seconds |\n|---|---:|---:|"
          + "---:|" * len(credit_at) + "---:|")
    for name, net in candidates.items():
        t0 = time.perf_counter()
        rewarder = make_rewarder("otil", demos, encoder=net, preprocessor="target_encoder", setting="atari")
        steps = [rewarder(obs[1:]) for obs, _, _, _ in scored]
        imit = np.array([r.sum() for r in steps])
        keep = np.array(EPSILONS) < 1
        print(f"| {name} | {spearmanr(imit, true).statistic:+.2f} | {spearmanr(imit[keep], true[keep]).statistic:+.2f} | "
              + " | ".join(f"{credit(steps[k], *scored[k][1::2]):+.3g}" for k in credit_at)
              + f" | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
