"""Stable-Baselines3's SAC imitating the shipped cartpole_swingup demos with the otil rewarder.

Run:  python examples/sb3_sac_cartpole.py [--frames 150000] [--seed 0] [--out runs/sb3_sac]

Observations only: the agent's rewards are OTIL's (agent standard-scaling,
cosine cost, Sinkhorn, top-3, scale 10), written into SB3's replay buffer by
:class:`otil.integrations.sb3.OTRelabelCallback` at each episode's end; the
true reward is used only to evaluate. The backbone is SB3's SAC sized like
otil's quickstart for a CPU (hidden 256, lr 1e-3, action repeat 8, 500 random
steps), training between episodes (train_freq one episode, one gradient step
per environment step). It prints the evaluation curve and the final true
return next to the expert's, and writes eval.csv to --out.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

import numpy as np  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.callbacks import CallbackList, EvalCallback  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402

from otil.data import load_demos  # noqa: E402
from otil.envs import make  # noqa: E402
from otil.integrations.sb3 import OTRelabelCallback  # noqa: E402
from otil.rewards import make_rewarder  # noqa: E402

ENV, REPEAT = "dmc:cartpole_swingup", 8
DEMOS = os.path.join(ROOT, "data", "demos", "cartpole_swingup.npz")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=150_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "sb3_sac"))
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    env = make(ENV, obs="states", seed=a.seed, action_repeat=REPEAT)
    eval_env = Monitor(make(ENV, obs="states", seed=a.seed + 10_000, action_repeat=REPEAT))
    demos = load_demos(DEMOS, obs="states", env_id=ENV, action_repeat=REPEAT)  # every 4th step of the demos
    rewarder = make_rewarder("otil", demos)
    model = SAC("MlpPolicy", env, learning_rate=1e-3, learning_starts=500, batch_size=256,
                train_freq=(1, "episode"), gradient_steps=-1, policy_kwargs={"net_arch": [256, 256]},
                seed=a.seed, verbose=0, device="cpu")
    # log_path: SB3 keeps the evaluation history (evaluations_results) only when it also writes it
    evaluator = EvalCallback(eval_env, n_eval_episodes=5, eval_freq=a.eval_every // REPEAT, deterministic=True,
                             log_path=a.out, verbose=1)
    relabel = OTRelabelCallback(rewarder=rewarder)
    t = time.time()
    model.learn(total_timesteps=a.frames // REPEAT, callback=CallbackList([relabel, evaluator]), progress_bar=False)
    wall = time.time() - t
    frames = [int(s) * REPEAT for s in evaluator.evaluations_timesteps]
    returns = [float(np.mean(r)) for r in evaluator.evaluations_results]
    expert = float(demos.returns.mean())
    with open(os.path.join(a.out, "eval.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "eval_return"])
        w.writerows(zip(frames, returns))
    for fr, r in zip(frames, returns):
        print(f"{fr:>7d} frames: true return {r:7.1f}  ({100 * r / expert:3.0f}% of expert)")
    print(f"SB3 SAC + otil rewarder: final true return {returns[-1]:.1f}, expert {expert:.1f} "
          f"({100 * returns[-1] / expert:.0f}%); {relabel.episodes} episodes relabelled; "
          f"{a.frames / wall:.0f} frames/s; wrote {os.path.join(a.out, 'eval.csv')}")


if __name__ == "__main__":
    main()
