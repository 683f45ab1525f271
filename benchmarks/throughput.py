"""Training throughput: otil's SAC loop against Stable-Baselines3's SAC, same settings, one process.

Run:  python benchmarks/throughput.py [--steps 2000] [--hidden 256 1024]

Both train SAC on dmc:cartpole_swingup from states through the same
environment object (otil.envs.make, action repeat 2) with identical
settings: two hidden layers of width H for actor and critics, batch 256,
Adam lr 1e-4, one gradient step every 2 agent steps, tau 0.01, gamma 0.99,
initial temperature 0.1 with automatic tuning. Each first takes ``--seed-steps``
random steps (not timed); then ``--steps`` agent steps with updates are timed
and reported as environment frames per second (steps x 2). Also reports how
much of otil's loop is environment stepping. Needs ``pip install stable-baselines3``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import date

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.agents import SAC, SACConfig  # noqa: E402
from otil.data import ReplayBuffer  # noqa: E402
from otil.envs import make  # noqa: E402

from _loop import timed_loop  # noqa: E402

ENV = "dmc:cartpole_swingup"


def otil_fps(hidden: int, seed_steps: int, steps: int) -> tuple[float, float]:
    """Frames/s of otil's loop body (act, env step, episode-level replay insertion, update)."""
    env = make(ENV, seed=0)
    cfg = SACConfig(hidden_dim=hidden, seed_frames=2 * seed_steps)
    agent = SAC(obs_dim=5, action_dim=1, config=cfg, action_repeat=2, seed=0)
    rb = ReplayBuffer(capacity=seed_steps + steps + 10, obs_shape=(5,), action_shape=(1,))
    return timed_loop(env, agent, rb, seed_steps, steps)


def sb3_fps(hidden: int, seed_steps: int, steps: int) -> float:
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0 = None

        def _on_step(self) -> bool:
            if self.num_timesteps == seed_steps:
                self.t0 = time.perf_counter()
            return True

    env = make(ENV, seed=0)
    model = SB3SAC("MlpPolicy", env, learning_rate=1e-4, batch_size=256, train_freq=2, gradient_steps=1,
                   learning_starts=seed_steps, tau=0.01, gamma=0.99, ent_coef="auto_0.1", buffer_size=seed_steps + steps + 10,
                   policy_kwargs={"net_arch": [hidden, hidden]}, device="cpu", seed=0, verbose=0)
    clock = Clock()
    model.learn(total_timesteps=seed_steps + steps, callback=clock)
    return 2 * steps / (time.perf_counter() - clock.t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000, help="timed agent steps (default 2000)")
    ap.add_argument("--seed-steps", type=int, default=1000, help="untimed random steps first (default 1000)")
    ap.add_argument("--hidden", type=int, nargs="+", default=[256, 1024])
    args = ap.parse_args()
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), date {date.today()}; {ENV}, {args.steps} timed steps\n")
    print("| hidden | otil frames/s | SB3 frames/s | otil / SB3 | env share of otil's loop |")
    print("|---:|---:|---:|---:|---:|")
    for h in args.hidden:
        fo, env_share = otil_fps(h, args.seed_steps, args.steps)
        fs = sb3_fps(h, args.seed_steps, args.steps)
        print(f"| {h} | {fo:.0f} | {fs:.0f} | {fo / fs:.2f}x | {env_share:.0%} |", flush=True)


if __name__ == "__main__":
    main()
