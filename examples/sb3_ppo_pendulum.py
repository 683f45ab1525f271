"""Stable-Baselines3's PPO imitating a PPO expert on Pendulum-v1 from observations, with OT rewards.

Run:  python examples/sb3_ppo_pendulum.py [--steps 100000] [--seed 0] [--method otil] [--out runs/sb3_ppo]

1. An expert: PPO on Pendulum's true reward (RL Zoo's tuned settings: 4 environments, 1000 steps per
   rollout, gamma 0.9, GAE 0.95, 10 epochs, lr 1e-3, gSDE).
2. 10 demonstrations of its deterministic policy, observations only (cos, sin, angular velocity).
3. A new PPO, same settings, on OT rewards only: :class:`otil.integrations.sb3.OTRolloutCallback`
   relabels each rollout with ``make_rewarder(--method, demos)`` and recomputes the advantages. The
   rollout (1000 steps) is a multiple of Pendulum's 200-step episodes, so no episode is cut.

The true reward only evaluates. Prints the expert's, a random policy's and the imitator's mean return
over 10 episodes and the normalised score (R - R_random) / (R_expert - R_random); writes
``--out/result.json``. About 10 minutes on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from otil.integrations.sb3 import OTRolloutCallback  # noqa: E402
from otil.rewards import make_rewarder  # noqa: E402

ENV = "Pendulum-v1"
#: RL Zoo's PPO settings for Pendulum-v1 (hyperparams/ppo.yml)
PPO_KW = dict(n_steps=1000, batch_size=80, gae_lambda=0.95, gamma=0.9, n_epochs=10, ent_coef=0.0, learning_rate=1e-3,
              clip_range=0.2, use_sde=True, sde_sample_freq=4)


def rollouts(policy, episodes: int, seed: int) -> tuple[list[np.ndarray], list[float]]:
    """(observation sequences o_1..o_T, true returns) of ``policy(obs) -> action`` (None: uniform random)."""
    env = gym.make(ENV)
    obs_seqs, returns = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        seq, total, done = [], 0.0, False
        while not done:
            action = env.action_space.sample() if policy is None else policy(obs)
            obs, r, term, trunc, _ = env.step(action)
            seq.append(obs)
            total += float(r)
            done = term or trunc
        obs_seqs.append(np.asarray(seq, np.float32))
        returns.append(total)
    return obs_seqs, returns


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=100_000, help="environment steps of the expert and the imitator")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", default="otil", help="the rewarder preset (default otil)")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "sb3_ppo"))
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    t0 = time.time()

    expert = PPO("MlpPolicy", make_vec_env(ENV, n_envs=4, seed=a.seed), seed=a.seed, **PPO_KW)
    expert.learn(a.steps)
    act = lambda model: (lambda obs: model.predict(obs, deterministic=True)[0])  # noqa: E731
    demos, demo_returns = rollouts(act(expert), 10, seed=1000)
    _, expert_returns = rollouts(act(expert), 10, seed=5000)
    _, random_returns = rollouts(None, 10, seed=5000)
    print(f"expert: {np.mean(expert_returns):.1f} (demos {np.min(demo_returns):.0f} to {np.max(demo_returns):.0f}), "
          f"random: {np.mean(random_returns):.1f}  [{(time.time() - t0) / 60:.1f} min]", flush=True)

    rewarder = make_rewarder(a.method, demos)
    imitator = PPO("MlpPolicy", make_vec_env(ENV, n_envs=4, seed=a.seed + 1), seed=a.seed + 1, **PPO_KW)
    imitator.learn(a.steps, callback=OTRolloutCallback(rewarder=rewarder))
    _, returns = rollouts(act(imitator), 10, seed=5000)
    R, Re, Rr = float(np.mean(returns)), float(np.mean(expert_returns)), float(np.mean(random_returns))
    score = (R - Rr) / (Re - Rr)
    result = {"env": ENV, "method": a.method, "steps": a.steps, "seed": a.seed, "imitator_return": R,
              "expert_return": Re, "random_return": Rr, "normalized": score, "minutes": (time.time() - t0) / 60}
    with open(os.path.join(a.out, "result.json"), "w") as f:
        json.dump(result, f, indent=2)
    print(f"{a.method} from observations: {R:.1f}, normalised {score:.2f} (expert {Re:.1f}, random {Rr:.1f}); "
          f"{result['minutes']:.1f} min; {a.out}/result.json")


if __name__ == "__main__":
    main()
