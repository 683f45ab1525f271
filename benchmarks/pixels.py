"""DrQ-v2 from pixels on CPU: agent steps/s of each speed-up, each row against the one before, in one run.

Run:  python benchmarks/pixels.py [--steps 300] [--compile] [--paper]

Times ``--steps`` agent steps with updates (after ``--seed-steps`` random ones, untimed) of DrQ-v2 on
dmc:cartpole_swingup pixels at the CPU-sized setting of the issue-22 learning curves (64-pixel frames,
16-channel convolutions, hidden 256, batch 128, action repeat 8, one update every 2 agent steps), one
thread. The first row is that setting as otil ran it before issue 42, rebuilt here from transcriptions of
the code it replaced (a bilinear ``grid_sample`` random shift on the float batch, the x / 255 - 0.5 pass
before the first convolution, NCHW float32 convolutions). Each further row adds one change:

1. the random shift done by the replay (padded frames, a strided crop at sampling);
2. the scaling folded into the first convolution;
3. channels-last convolutions (otil's float32 path: ``--agent precision=float32``);
4. the conv encoder under bfloat16 autocast (NCHW);
5. the trunk's Linear in bfloat16 too (otil's bfloat16 path, ``precision=auto`` where native);
6. (``--compile``) ``torch.compile`` of the two losses.

The last rows are the ``--config pixels-cpu`` preset (one update per agent step, DrQ's benchmark setting)
in float32 and in bfloat16. Reported: agent steps/s, frames/s, milliseconds per update (wall time less
the env and acting, per update), the ratio to the row before and to the first row, and env.step's share.
``--paper`` adds the paper's configuration (84 px, 32 channels, hidden 1024, batch 256, repeat 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.agents import DrQv2, DrQv2Config  # noqa: E402
from otil.agents.compiled import compile_losses  # noqa: E402
from otil.agents.drqv2 import SHIFT_PAD  # noqa: E402
from otil.data import PixelReplayBuffer  # noqa: E402
from otil.envs import make  # noqa: E402

from _loop import timed_loop  # noqa: E402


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


def measure(config: DrQv2Config, seed_steps: int, steps: int, *, patch: Callable[[Any], None], shift: bool,
            size: int = 64, repeat: int = 8) -> tuple[float, float, float, float]:
    """(agent steps/s, frames/s, ms per update, env.step share) of ``steps`` timed steps with updates."""
    env = make("dmc:cartpole_swingup", obs="pixels", seed=0, size=size, action_repeat=repeat)
    agent = DrQv2(obs_shape=(9, size, size), action_dim=1, config=config, action_repeat=repeat, seed=0)
    patch(agent)
    rb = PixelReplayBuffer(capacity=seed_steps + steps + 10, frame_shape=(3, size, size), action_shape=(1,),
                           shift=SHIFT_PAD if shift else 0)
    t_act = _act_seconds(agent, env)
    fps2, env_share = timed_loop(env, agent, rb, seed_steps, steps, warmup=2)
    wall = 2 * steps / fps2  # timed_loop counts frames at repeat 2
    updates = steps // config.update_every
    update_ms = 1000 * (wall * (1 - env_share) - steps * t_act) / max(updates, 1)
    return steps / wall, repeat * steps / wall, update_ms, env_share


def _act_seconds(agent: Any, env: Any, n: int = 20) -> float:
    """Seconds per policy action (one encoder pass on one stack)."""
    obs, _ = env.reset(seed=0)
    agent.act(obs, 10**9, eval_mode=True)
    t0 = time.perf_counter()
    for _ in range(n):
        agent.act(obs, 10**9, eval_mode=True)
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="timed agent steps per row (default 300)")
    ap.add_argument("--seed-steps", type=int, default=260, help="untimed random steps first; replay must hold a "
                    "batch (128) when updates start: two 125-step episodes at repeat 8 (default 260)")
    ap.add_argument("--compile", action="store_true", help="add a row with torch.compile of the losses")
    ap.add_argument("--paper", action="store_true", help="add the paper's configuration (84 px, 32 channels, "
                    "hidden 1024, batch 256, repeat 2) in float32 and bfloat16")
    args = ap.parse_args()
    torch.set_num_threads(1)
    base = DrQv2Config.cpu(encoder_channels=16, seed_frames=8 * args.seed_steps, update_every=2)
    print(f"torch {torch.__version__}, one thread; 64 px, 16 channels, hidden 256, batch 128, repeat 8\n")
    print("| DrQ-v2 setting | agent steps/s | frames/s | ms per update | x row before | x first row | env.step share |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    first = last = None
    rows: list[tuple[str, DrQv2Config, bool, Callable[[Any], None], int, int]] = [
        (name, dataclasses.replace(base, precision=p), shift, patch, 64, 8) for name, p, shift, patch in _rows(args.compile)]
    for p in ("float32", "bfloat16"):
        rows.append((f"--config pixels-cpu ({p}: lr 1e-3, update every step)",
                     dataclasses.replace(base, precision=p, update_every=1, lr=1e-3), True, lambda a: None, 64, 8))
    if args.paper:
        for p in ("float32", "bfloat16"):
            rows.append((f"paper (84 px, 32 channels, hidden 1024, batch 256, repeat 2; {p})",
                         DrQv2Config(precision=p, seed_frames=2 * 510), True, lambda a: None, 84, 2))
    for name, cfg, shift, patch, size, repeat in rows:
        seed_steps = args.seed_steps if repeat == 8 else 510
        sps, fps, ums, env_share = measure(cfg, seed_steps, args.steps, patch=patch, shift=shift, size=size, repeat=repeat)
        first = sps if first is None else first
        step_ratio = f"{sps / last:.2f}x" if last else "-"
        print(f"| {name} | {sps:.2f} | {fps:.1f} | {ums:.0f} | {step_ratio} | {sps / first:.2f}x | {env_share:.0%} |",
              flush=True)
        last = sps


if __name__ == "__main__":
    main()
