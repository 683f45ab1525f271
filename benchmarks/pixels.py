"""DrQ-v2 from pixels on CPU: training frames/s and how much of it is rendering.

Run:  python benchmarks/pixels.py [--steps 500]

Times ``--steps`` agent steps with updates (after ``--seed-steps`` random ones)
of DrQ-v2 on dmc:cartpole_swingup pixels, for the paper's configuration
(hidden 1024, batch 256) and the CPU preset (hidden 256, batch 128), and
reports the share of wall time spent in env.step (physics plus MuJoCo EGL
rendering of one 84x84 frame per agent step) and in rendering alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.agents import DrQv2, DrQv2Config  # noqa: E402
from otil.data import PixelReplayBuffer  # noqa: E402
from otil.envs import make  # noqa: E402

from _loop import timed_loop  # noqa: E402


def measure(config: DrQv2Config, seed_steps: int, steps: int) -> tuple[float, float, float]:
    env = make("dmc:cartpole_swingup", obs="pixels", seed=0)
    agent = DrQv2(obs_shape=(9, 84, 84), action_dim=1, config=config, action_repeat=2, seed=0)
    rb = PixelReplayBuffer(capacity=seed_steps + steps + 10, frame_shape=(3, 84, 84), action_shape=(1,))
    fps, env_share = timed_loop(env, agent, rb, seed_steps, steps)
    wall = 2 * steps / fps
    tr = time.perf_counter()
    for _ in range(50):
        env.render()
    render = (time.perf_counter() - tr) / 50 * steps
    return fps, env_share, render / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--seed-steps", type=int, default=500, help="must exceed one episode (500 steps) so replay has data")
    args = ap.parse_args()
    print("| DrQ-v2 config | frames/s | env.step share | rendering share |")
    print("|---|---:|---:|---:|")
    for name, cfg in (("paper (hidden 1024, batch 256)", DrQv2Config(seed_frames=2 * args.seed_steps)),
                      ("CPU preset (hidden 256, batch 128)", DrQv2Config.cpu(seed_frames=2 * args.seed_steps))):
        fps, env_share, render_share = measure(cfg, args.seed_steps, args.steps)
        print(f"| {name} | {fps:.1f} | {env_share:.0%} | {render_share:.0%} |", flush=True)


if __name__ == "__main__":
    main()
