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

Then the seeds table (issue 24): K seeds of the same loop as one process with
:class:`otil.agents.batched.BatchedSAC` (K environments in lockstep, one
batched act and update per step) against K separate processes started
together (one torch thread each), as total frames/s over the K seeds.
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

from otil.agents.batched import BatchedSAC  # noqa: E402
from otil.agents.compiled import compile_losses  # noqa: E402

from _loop import timed_batched_loop, timed_loop  # noqa: E402

ENV = "dmc:cartpole_swingup"


def otil_fps(hidden: int, seed_steps: int, steps: int, device: str = "cpu", compile_mode: str | None = None
             ) -> tuple[float, float]:
    """Frames/s of otil's loop body (act, env step, episode-level replay insertion, update).

    ``compile_mode``: the agent's losses compiled (``--compile``), compilation before the timed steps."""
    env = make(ENV, seed=0)
    cfg = SACConfig(hidden_dim=hidden, seed_frames=2 * seed_steps)
    agent = compile_losses(SAC(obs_dim=5, action_dim=1, config=cfg, action_repeat=2, seed=0, device=device),
                           mode=compile_mode)
    rb = ReplayBuffer(capacity=seed_steps + steps + 10, obs_shape=(5,), action_shape=(1,))
    return timed_loop(env, agent, rb, seed_steps, steps, warmup=3 if compile_mode else 0)


def batched_fps(hidden: int, k: int, seed_steps: int, steps: int, matmul_dtype: str = "float32",
                device: str = "cpu", compile_mode: str | None = None) -> float:
    """Total frames/s of K seeds in one process (BatchedSAC, K environments in lockstep)."""
    cfg = SACConfig(hidden_dim=hidden, seed_frames=2 * seed_steps)
    envs = [make(ENV, seed=s) for s in range(k)]
    agent = compile_losses(BatchedSAC(obs_dim=5, action_dim=1, seeds=list(range(k)), config=cfg, action_repeat=2,
                                      matmul_dtype=matmul_dtype, device=device), mode=compile_mode)
    rbs = [ReplayBuffer(capacity=seed_steps + steps + 10, obs_shape=(5,), action_shape=(1,)) for _ in range(k)]
    return timed_batched_loop(envs, agent, rbs, seed_steps, steps, warmup=3 if compile_mode else 0)


def separate_fps(hidden: int, k: int, seed_steps: int, steps: int, device: str = "cpu") -> float:
    """Total frames/s of K separate processes (one torch thread each unless K = 1), started together.

    Each process times its own ``steps`` after its seed steps; the total is the sum of their rates,
    which overlap in time (they start together and run the same work).
    """
    import subprocess

    threads = torch.get_num_threads() if k == 1 else 1
    cmd = [sys.executable, os.path.abspath(__file__), "--one", str(hidden), "--steps", str(steps),
           "--seed-steps", str(seed_steps), "--device", device]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env) for _ in range(k)]
    return sum(float(p.communicate()[0].split()[-1]) for p in procs)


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
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 4, 10],
                    help="K for the seeds table: K seeds in one batched process against K processes (default 1 4 10)")
    ap.add_argument("--seeds-only", action="store_true", help="only the seeds table (no SB3)")
    ap.add_argument("--compile", nargs="?", const="default", default=None, metavar="MODE",
                    help="only the compile table: eager against --compile MODE (default 'default'; 'reduce-overhead' "
                    "on CUDA), one seed (SAC) and the largest K (BatchedSAC), compilation not timed")
    ap.add_argument("--device", default="cpu", help="torch device of the agents, e.g. cuda (the seeds table; SB3 stays on CPU)")
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)  # a child of separate_fps: print fps
    args = ap.parse_args()
    if args.one is not None:
        print(otil_fps(args.one, args.seed_steps, args.steps, args.device)[0])
        return
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), date {date.today()}; {ENV}, {args.steps} timed steps\n")
    if args.compile:
        compile_table(args)
        return
    if not args.seeds_only:
        print("| hidden | otil frames/s | SB3 frames/s | otil / SB3 | env share of otil's loop |")
        print("|---:|---:|---:|---:|---:|")
        for h in args.hidden:
            fo, env_share = otil_fps(h, args.seed_steps, args.steps)
            fs = sb3_fps(h, args.seed_steps, args.steps)
            print(f"| {h} | {fo:.0f} | {fs:.0f} | {fo / fs:.2f}x | {env_share:.0%} |", flush=True)
        print()
    print(f"Seeds: total frames/s of K SAC seeds on {args.device}, one batched process (BatchedSAC) against K processes\n")
    print("| hidden | K | K processes | batched, 1 process | batched / separate | batched, bf16 products | bf16 / separate |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for h in args.hidden:
        for k in args.seeds:
            fk = separate_fps(h, k, args.seed_steps, args.steps, args.device)
            fb = batched_fps(h, k, args.seed_steps, args.steps, device=args.device)
            f16 = batched_fps(h, k, args.seed_steps, args.steps, matmul_dtype="bfloat16", device=args.device)
            print(f"| {h} | {k} | {fk:.0f} | {fb:.0f} | {fb / fk:.2f}x | {f16:.0f} | {f16 / fk:.2f}x |", flush=True)


def compile_table(args: argparse.Namespace) -> None:
    """Eager against compiled losses (otil.agents.compiled), same loop and process, interleaved twice."""
    k = max(args.seeds)
    print(f"Compiled losses (--compile {args.compile}) against eager, on {args.device}: frames/s (total over K seeds)\n")
    print("| hidden | agent | eager | compiled | compiled / eager |")
    print("|---:|---|---:|---:|---:|")
    for h in args.hidden:
        for name, fps in (("SAC, K = 1", lambda m: otil_fps(h, args.seed_steps, args.steps, args.device, m)[0]),
                          (f"BatchedSAC, K = {k}", lambda m: batched_fps(h, k, args.seed_steps, args.steps,
                                                                          device=args.device, compile_mode=m))):
            runs = [(m, fps(m)) for m in (None, args.compile, None, args.compile)]  # interleaved
            e = max(f for m, f in runs if m is None)  # the better of two, each
            c = max(f for m, f in runs if m is not None)
            print(f"| {h} | {name} | {e:.0f} | {c:.0f} | {c / e:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
