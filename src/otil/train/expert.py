"""Experts and their demonstrations (Section 4.1): the best of N seeds on the true reward, rolled out into a demo set.

The paper trains its experts on the environment's reward, keeps the best of 10 seeds and rolls
out 10 deterministic episodes as the demonstrations; the imitation agents see only the
observations of those episodes. `expert` is ``otil expert``, `make_demos` is
``otil demos``.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from otil.data.demos import DemoError, check_new_demo_file
from otil.envs import check_frame_size, make
from otil.train.run import resume_rl, rl, run_args, run_env_kwargs
from otil.train.saved import load_run
from otil.train.scores import random_baseline

#: ``rl`` arguments that may change between two calls of `expert` on one directory (the rest define the run)
_FREE = ("frames", "device")
BEST = "best.json"


def _summary(run_dir: str) -> dict[str, Any] | None:
    path = os.path.join(run_dir, "summary.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def _final_return(run_dir: str) -> float | None:
    summary = _summary(run_dir)
    return None if summary is None else summary.get("final_eval_return")


def _check_same_run(run_dir: str, args: dict[str, Any]) -> None:
    """Refuse to continue ``run_dir`` with other settings than it was started with (frames and device may change)."""
    had = run_args(run_dir, "rl")  # also refuses a directory made by another command
    differ = sorted(k for k in args if k in had and k not in _FREE and had[k] != args[k])
    if differ:
        shown = ", ".join(f"{k}: {had.get(k)!r} there, {args[k]!r} now" for k in differ)
        raise ValueError(f"{run_dir} was started with other settings ({shown}); rerun with the flags it was started "
                         "with (its config.json), or give another --out")


def expert(*, env_id: str, out: str, seeds: list[int], frames: int, progress: bool = True, demos: int = 0,
           demos_out: str | None = None, pixels: bool = False, demo_seed: int = 1000, overwrite_demos: bool = False,
           **kw: Any) -> dict[str, Any]:
    """Train one ``rl`` run per seed (Section 4.1: 10 seeds) and keep the best by final evaluation return.

    Runs live in ``<out>/seed_<s>`` and take every [`otil.train.run.rl`][otil.train.run.rl] keyword (``backbone``,
    ``obs``, ``device``, ``eval_every``, ``eval_episodes``, ``checkpoint_every``, ...). A finished seed
    is not rerun; one that finished with fewer frames than ``frames`` trains further from its final
    checkpoint; an interrupted one resumes. A seed started with other settings is refused.
    ``<out>/best.json`` names the winner with its backbone, frames and return. ``demos > 0`` then rolls
    the winner out into ``demos_out`` (default ``<out>/demos.npz``; ``pixels`` adds frames) in the same call.
    """
    demos_out = demos_out or os.path.join(out, "demos.npz")
    if demos:  # before hours of training, not after
        check_new_demo_file(demos_out, overwrite_demos, flag="--overwrite-demos", out_flag="--demos-out")
    results: dict[int, float] = {}
    for s in seeds:
        run = os.path.join(out, f"seed_{s}")
        args = {"env_id": env_id, "seed": s, "frames": frames, **kw}
        summary = _summary(run)
        started = os.path.exists(os.path.join(run, "checkpoint.pt")) or (
            summary is not None and os.path.exists(os.path.join(run, "agent.pt")))
        if started:
            _check_same_run(run, args)
            if summary is not None and not summary.get("interrupted") and summary["frames"] >= frames:
                results[s] = summary["final_eval_return"]
                continue
            summary = resume_rl(run, frames=frames, progress=progress, device=kw.get("device"))
        else:  # expert owns its seed directories: one without a checkpoint (a failed start) starts over
            summary = rl(out=run, progress=progress, overwrite=True, **args)
        if summary.get("interrupted"):
            raise KeyboardInterrupt(f"interrupted during seed {s}; rerun the same command to continue")
        results[s] = summary["final_eval_return"]
    best = max(results, key=lambda k: results[k])
    best_run = os.path.join(out, f"seed_{best}")
    with open(os.path.join(best_run, "config.json")) as f:
        cfg = json.load(f)
    info: dict[str, Any] = {"env_id": env_id, "returns": {str(k): v for k, v in results.items()}, "best_seed": best,
                            "best_return": results[best], "best_run": best_run, "backbone": cfg["agent"],
                            "frames": cfg["args"]["frames"]}
    if demos:
        made = make_demos(expert=best_run, out=demos_out, num_demos=demos,
                          seed=demo_seed, pixels=pixels, progress=progress, overwrite=overwrite_demos)
        info["demos"] = {k: made[k] for k in ("path", "num_demos", "mean_return")}
    with open(os.path.join(out, BEST), "w") as f:
        json.dump(info, f, indent=2)
    return info


def make_demos(*, expert: str, out: str, num_demos: int = 10, seed: int = 1000, pixels: bool = False,
               frame_size: int | None = None, progress: bool = True, overwrite: bool = False) -> dict[str, Any]:
    """Roll out an expert's deterministic policy into a demo set.

    State experts (SAC or DDPG) record states, and frames with ``pixels``; pixel
    experts record frames and, on DMC, the states too; Atari experts (DQN)
    record grey frames only. ``frame_size``: the side of a DMC state expert's
    frames (default 84); a pixel expert records at the size it was trained on.
    The meta's ``made_by`` names the expert, its backbone, frames and
    evaluation return. An existing ``out`` is refused unless ``overwrite``.
    """
    from tqdm import tqdm

    from otil.data import save_demos

    if num_demos < 1:
        raise DemoError(f"the number of demos must be at least 1, got {num_demos}")
    check_new_demo_file(out, overwrite)
    agent, _, cfg = load_run(expert)
    env_id = cfg["args"]["env_id"]
    kind = cfg.get("obs") or cfg["args"].get("obs") or "states"
    atari = env_id.startswith("atari:")
    env_kwargs = run_env_kwargs(cfg["args"])
    check_frame_size(env_id, frame_size)
    if frame_size is not None:
        if kind == "pixels" and frame_size != env_kwargs.get("size", 84):
            raise DemoError(f"{expert} is a pixel expert trained on {env_kwargs.get('size', 84)}-pixel frames; its "
                            f"policy cannot act on {frame_size}-pixel ones (drop --frame-size)")
        if not (pixels or kind == "pixels"):
            raise DemoError("--frame-size sets the side of the recorded frames; add --pixels")
        env_kwargs["size"] = frame_size
    dmc_states = env_id.startswith("dmc:") and kind != "pixels"
    if pixels and kind != "pixels" and not dmc_states:
        raise DemoError(f"--pixels records DMC frames beside a state expert's states; {env_id} is not a DMC task "
                        "(record a pixel run's demos instead: otil rl --obs pixels, then otil demos)")
    env = make(env_id, obs=kind, seed=seed, **env_kwargs, **({"record_pixels": pixels} if dmc_states else {}))
    pixels = pixels or kind == "pixels"

    def record(obs: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray | None, np.ndarray | None]:
        if atari:
            return None, np.asarray(obs[-1:], np.uint8)  # the newest grey frame
        state = obs if kind == "states" else info["state"]
        return np.asarray(state, np.float32), (info["pixels"] if pixels else None)

    states, frames, actions, rewards = [], [], [], []
    for i in tqdm(range(num_demos), desc="demos", disable=not progress):
        obs, info = env.reset(seed=seed + i)
        s0, p0 = record(obs, info)
        s, p, a, r = [s0], [p0], [], []
        done = False
        while not done:
            act = agent.act(obs, 0, eval_mode=True)
            obs, rew, term, trunc, info = env.step(act)
            si, pi = record(obs, info)
            s.append(si)
            p.append(pi)
            a.append(act)
            r.append(rew)
            done = term or trunc
        if not atari:
            states.append(np.asarray(s, np.float32))
        if pixels:
            frames.append(np.asarray(p, np.uint8))
        actions.append(np.asarray(a))
        rewards.append(np.asarray(r, np.float32))
    space = env.action_space
    action_space = ({"kind": "discrete", "n": int(space.n)} if hasattr(space, "n") else
                    {"kind": "box", "shape": list(space.shape), "low": -1.0, "high": 1.0})
    random = random_baseline(env_id, action_repeat=int(getattr(env, "action_repeat", 1)),  # for normalised scores
                             env_kwargs=run_env_kwargs(cfg["args"]), obs=kind)["mean"]  # at the demos' repeat
    save_demos(out, env_id=env_id, states=None if atari else states, actions=actions, rewards=rewards,
               random_return=random,
               action_repeat=int(getattr(env, "action_repeat", 1)),
               pixels=frames if pixels else None, action_space=action_space,
               made_by={"command": "otil demos", "expert": os.path.abspath(expert), "seed": seed,
                        "expert_eval_return": _final_return(expert), "expert_backbone": cfg.get("agent"),
                        "expert_frames": cfg["args"].get("frames"), "expert_seed": cfg["args"].get("seed")})
    returns = [float(x.sum()) for x in rewards]
    return {"path": out, "num_demos": num_demos, "returns": returns, "mean_return": float(np.mean(returns))}
