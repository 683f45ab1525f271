"""DrQ-v2 from pixels on CPU: agent steps/s of each speed-up, each row against the one before, in one run.

Run:  python benchmarks/pixels.py [--rounds 8] [--compile] [--paper]

Times DrQ-v2's update and action on dmc:cartpole_swingup pixels at the CPU-sized setting of the issue-22
learning curves (64-pixel frames, 16-channel convolutions, hidden 256, batch 128, action repeat 8, one
update every 2 agent steps), one thread, every row interleaved with the others (`measure`), and the env
step once; agent steps/s = 1 / (env.step + action + update / update_every). The first row is that
setting as otil ran it before issue 42, rebuilt here from transcriptions of the code it replaced (a bilinear ``grid_sample`` random shift on the float batch, the x / 255 - 0.5 pass
before the first convolution, NCHW float32 convolutions). Each further row adds one change:

1. the random shift done by the replay (padded frames, a strided crop at sampling);
2. the scaling folded into the first convolution;
3. channels-last convolutions (otil's float32 path: ``--agent precision=float32``);
4. the conv encoder under bfloat16 autocast (NCHW);
5. the trunk's Linear in bfloat16 too (otil's bfloat16 path, ``precision=auto`` where native);
6. (``--compile``) ``torch.compile`` of the two losses.

The last rows are the ``--config pixels-cpu`` preset (one update per agent step, DrQ's benchmark setting)
in float32 and in bfloat16. Reported: milliseconds per update and per action, agent steps/s and frames/s,
and the ratio to the row before and to the first row. ``--paper`` adds the paper's configuration (84 px,
32 channels, hidden 1024, batch 256, repeat 2) as a second table.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.agents import DrQv2, DrQv2Config  # noqa: E402
from otil.agents.compiled import compile_losses  # noqa: E402
from otil.agents.drqv2 import SHIFT_PAD  # noqa: E402
from otil.data import PixelReplayBuffer  # noqa: E402
from otil.envs import make  # noqa: E402



def legacy_random_shift(x: torch.Tensor, pad: int = 4) -> torch.Tensor:
    """The random shift otil used before issue 42 (DrQ-v2's: replicate pad, one bilinear grid_sample)."""
    n, _, h, w = x.shape
    x = F.pad(x, (pad,) * 4, mode="replicate")
    eps = 1.0 / (h + 2 * pad)
    arange = torch.linspace(-1.0 + eps, 1.0 - eps, h + 2 * pad)[:h]
    arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
    base = torch.cat([arange, arange.transpose(1, 0)], dim=2).unsqueeze(0).repeat(n, 1, 1, 1)
    shift = torch.randint(0, 2 * pad + 1, size=(n, 1, 1, 2), dtype=x.dtype) * (2.0 / (h + 2 * pad))
    return F.grid_sample(x, base + shift, padding_mode="zeros", align_corners=False)


def _legacy_scaling(encoder: Any) -> None:
    """The encoder's forward before the fold: a float pass x / 255 - 0.5, then the convolutions."""
    encoder.forward = lambda obs: encoder.convnet(obs.float() / 255.0 - 0.5).flatten(1)


def _nchw(encoder: Any) -> None:
    encoder.channels_last = False
    encoder.to(memory_format=torch.contiguous_format)


def _fp32_trunks(agent: Any) -> None:
    agent.actor.trunk.bf16 = agent.critic.trunk.bf16 = agent.critic_target.trunk.bf16 = False


#: what each row changes, as patches of a freshly built agent (with its replay's shift)
def _rows(compile_too: bool) -> list[tuple[str, str, bool, Callable[[Any], None]]]:
    def before(agent: Any) -> None:
        _nchw(agent.encoder)
        _legacy_scaling(agent.encoder)
        agent._augment = lambda x: legacy_random_shift(x.float())

    def shift_only(agent: Any) -> None:
        _nchw(agent.encoder)
        _legacy_scaling(agent.encoder)

    def bf16_encoder(agent: Any) -> None:
        _nchw(agent.encoder)
        _fp32_trunks(agent)

    rows = [
        ("before issue 42: float32 NCHW, grid_sample shift, scaling pass", "float32", False, before),
        ("+ random shift by the replay (strided crop)", "float32", True, shift_only),
        ("+ scaling folded into conv 1", "float32", True, lambda a: _nchw(a.encoder)),
        ("+ channels-last convolutions (otil float32)", "float32", True, lambda a: None),
        ("bfloat16 encoder (NCHW), float32 trunk", "bfloat16", True, bf16_encoder),
        ("+ bfloat16 trunk Linear (otil bfloat16)", "bfloat16", True, lambda a: None),
    ]
    if compile_too:
        rows.append(("+ torch.compile of the losses", "bfloat16", True, lambda a: compile_losses(a, mode="default")))
    return rows


def _episodes(env: Any, n: int) -> list[dict[str, np.ndarray]]:
    """``n`` random-action episodes of ``env`` (the replay contents every row updates from)."""
    rng, out = np.random.default_rng(0), []
    for i in range(n):
        obs, _ = env.reset(seed=i)
        ep: dict[str, list] = {"obs": [], "action": [], "reward": [], "next_obs": []}
        done = False
        while not done:
            a = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
            nobs, r, term, trunc, _ = env.step(a)
            for k, v in (("obs", obs), ("action", a), ("reward", r), ("next_obs", nobs)):
                ep[k].append(v)
            obs, done = nobs, term or trunc
        out.append({k: np.asarray(v, np.float32) if k == "reward" else np.asarray(v) for k, v in ep.items()})
    return out


def _replay(episodes: list[dict[str, np.ndarray]], shift: bool, size: int) -> PixelReplayBuffer:
    rb = PixelReplayBuffer(capacity=sum(len(e["action"]) for e in episodes) + 10, frame_shape=(3, size, size),
                           action_shape=episodes[0]["action"].shape[1:], shift=SHIFT_PAD if shift else 0)
    for e in episodes:
        rb.add_episode(obs=e["obs"], action=e["action"], reward=e["reward"], next_obs=e["next_obs"], terminated=False)
    return rb


def measure(rows: list[tuple[str, DrQv2Config, bool, Callable[[Any], None]]], *, size: int, repeat: int,
            rounds: int, per_round: int) -> tuple[list[tuple[float, float]], float]:
    """Milliseconds per update and per action of each row, and seconds per env.step.

    The rows are timed interleaved: ``rounds`` rounds, each giving every row ``per_round`` updates, and the
    median of its rounds is its figure. Load from other processes then changes every row alike, which
    timing one row after another (as this script did before issue 42) does not: on a shared 2-core machine
    a row's time moved by 50% when another process started.
    """
    env = make("dmc:cartpole_swingup", obs="pixels", seed=0, size=size, action_repeat=repeat)
    t0 = time.perf_counter()
    episodes = _episodes(env, 2)
    env_s = (time.perf_counter() - t0) / sum(len(e["action"]) for e in episodes)
    replays = {flag: _replay(episodes, flag, size) for flag in (False, True)}
    agents = []
    for _, cfg, shift, patch in rows:
        agent = DrQv2(obs_shape=(9, size, size), action_dim=1, config=cfg, action_repeat=repeat, seed=0)
        patch(agent)
        agent.update(replays[shift], agent.seed_steps + 2)  # warm-up (and compilation)
        agents.append(agent)
    update_ms: list[list[float]] = [[] for _ in rows]
    act_ms: list[list[float]] = [[] for _ in rows]
    obs = episodes[0]["obs"][0]
    for _ in range(rounds):
        for i, (agent, (_, _, shift, _)) in enumerate(zip(agents, rows)):
            step = agent.seed_steps + 2  # a step that updates whatever update_every is
            t0 = time.perf_counter()
            for _ in range(per_round):
                agent.update(replays[shift], step)
            update_ms[i].append(1000 * (time.perf_counter() - t0) / per_round)
            t0 = time.perf_counter()
            for _ in range(5):
                agent.act(obs, 10**9, eval_mode=False)
            act_ms[i].append(1000 * (time.perf_counter() - t0) / 5)
    return [(float(np.median(u)), float(np.median(a))) for u, a in zip(update_ms, act_ms)], env_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=8, help="interleaved rounds (default 8; the median is reported)")
    ap.add_argument("--per-round", type=int, default=3, help="updates per row per round (default 3)")
    ap.add_argument("--compile", action="store_true", help="add a row with torch.compile of the losses")
    ap.add_argument("--paper", action="store_true", help="also time the paper's configuration (84 px, 32 channels, "
                    "hidden 1024, batch 256, repeat 2) in float32 and bfloat16, as a second table")
    args = ap.parse_args()
    torch.set_num_threads(1)
    base = DrQv2Config.cpu(encoder_channels=16, seed_frames=0, update_every=2)
    rows = [(name, dataclasses.replace(base, precision=p), shift, patch) for name, p, shift, patch in _rows(args.compile)]
    for p in ("float32", "bfloat16"):
        rows.append((f"--config pixels-cpu ({p}: update every agent step)",
                     dataclasses.replace(base, precision=p, update_every=1, lr=1e-3), True, lambda a: None))
    tables = [("64 px, 16 channels, hidden 256, batch 128, action repeat 8", rows, 64, 8)]
    if args.paper:
        tables.append(("the paper's: 84 px, 32 channels, hidden 1024, batch 256, action repeat 2",
                       [(f"paper ({p})", DrQv2Config(precision=p, seed_frames=0), True, lambda a: None)
                        for p in ("float32", "bfloat16")], 84, 2))
    print(f"torch {torch.__version__}, one thread; {args.rounds} interleaved rounds of {args.per_round} updates per row")
    for title, trows, size, repeat in tables:
        res, env_s = measure(trows, size=size, repeat=repeat, rounds=args.rounds, per_round=args.per_round)
        print(f"\n{title}; env.step (physics + rendering) {1000 * env_s:.1f} ms per agent step\n")
        print("| DrQ-v2 setting | ms per update | ms per action | agent steps/s | frames/s | x row before | x first row |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        first = last = None
        for (name, cfg, _, _), (u, a) in zip(trows, res):
            sps = 1000.0 / (1000 * env_s + a + u / cfg.update_every)
            first = sps if first is None else first
            before = f"{sps / last:.2f}x" if last else "-"
            print(f"| {name} | {u:.0f} | {a:.1f} | {sps:.2f} | {repeat * sps:.1f} | {before} | {sps / first:.2f}x |",
                  flush=True)
            last = sps


if __name__ == "__main__":
    main()
