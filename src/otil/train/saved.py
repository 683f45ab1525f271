"""A finished run on disk: load it, score it, export it.

`load_run` is the one place that turns a run directory (``otil rl``, ``otil train``, ``otil expert`` or an
exported policy-only run) into its agent, evaluation environment and config: `load_agent` (state experts,
for demos), `evaluate_run` (``otil eval``) and `export_policy` (``otil export policy``) read runs through
it. The agent is built as the run was (`otil.train.run.build`) and its weights come from ``agent.pt``
(`otil.train.policy.load_agent_state`: a full state or a policy-only one), loaded with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import json
import os
import shutil
from typing import Any

import numpy as np

from otil.agents import SAC, DrQv2
from otil.train import checkpoint as ckpt
from otil.train.policy import AGENT, COPIED, load_agent_state, policy_state
from otil.train.rundir import RunDirError, existing_run_files
from otil.train.run import BACKBONES, build, run_env_kwargs
from otil.train.scores import normalized_score


def load_run(run_dir: str, *, device: str = "cpu", seed: int = 0) -> tuple[Any, Any, dict[str, Any]]:
    """(agent, evaluation environment, config) of a finished ``otil rl`` or ``otil train`` run."""
    for name in ("config.json", "agent.pt"):
        if not os.path.exists(os.path.join(run_dir, name)):
            raise FileNotFoundError(f"{run_dir} has no {name}: not a finished otil run "
                                    "(an interrupted one continues with --resume)")
    with open(os.path.join(run_dir, "config.json")) as f:
        cfg = json.load(f)
    if cfg.get("command") == "offline":  # an offline learner (otil.offline sits above train: imported here only)
        from otil.offline.run import load_offline

        return load_offline(run_dir, cfg, device=device, seed=seed)
    args = cfg["args"]
    _, env, agent, _, _, _ = build(env_id=args["env_id"], obs=cfg.get("obs") or args.get("obs"), frames=1000,
                                   seed=seed, device=device, agent_overrides=cfg["agent_config"],
                                   env_kwargs=run_env_kwargs(args), backbone=cfg.get("agent"))
    path = os.path.join(run_dir, "agent.pt")
    with ckpt.readable(path):
        load_agent_state(agent, ckpt.load(path, map_location=device))  # full or policy-only
    return agent, env, cfg


def load_agent(run_dir: str, *, device: str = "cpu") -> tuple[SAC | DrQv2, dict[str, Any]]:
    """The trained state-based agent (SAC or DDPG) of an ``otil rl`` run: the experts demos are rolled out from."""
    agent, _, cfg = load_run(run_dir, device=device)
    if cfg.get("agent") not in BACKBONES["states"]:
        raise ValueError(f"{run_dir}: demos are rolled out from state-based experts "
                         f"({' or '.join(BACKBONES['states'])}), this run used {cfg.get('agent')}")
    return agent, cfg


def evaluate_run(run_dir: str, *, episodes: int = 10, seed: int = 20_000, video: str | None = None,
                 device: str = "cpu") -> dict[str, Any]:
    """Score a saved agent on the true return (deterministic policy), optionally writing an mp4 of episode 1."""
    from otil.train.loop import evaluate
    from otil.train.video import check_video_path

    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if video is not None:
        check_video_path(video, run_dir=run_dir)
    agent, env, cfg = load_run(run_dir, device=device, seed=seed)
    env.reset(seed=seed)
    returns = []
    for i in range(episodes):
        returns.append(evaluate(env, agent, 1, 10**9, video=video if i == 0 else None))
    out = {"run": run_dir, "env_id": cfg["args"]["env_id"], "episodes": episodes, "returns": returns,
           "mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)), "video": video}
    demos = cfg.get("demos") or {}
    if demos.get("mean_return") is not None:
        out["expert_return"], out["random_return"] = demos["mean_return"], demos.get("random_return")
        out["normalized_return"] = normalized_score(out["mean_return"], demos["mean_return"], demos.get("random_return"))
    return out


def export_policy(run: str, out: str, *, overwrite: bool = False) -> dict[str, Any]:
    """Write ``out``: ``run``'s config, evaluation curve and summary, and a policy-only ``agent.pt``.

    ``run`` is a finished ``otil rl`` or ``otil train`` run (or an exported one). ``out`` may not hold
    a run unless ``overwrite`` (then its run files are replaced); it may not be ``run`` itself.
    Returns the sizes of the agent file before and after, in bytes.
    """
    if os.path.abspath(out) == os.path.abspath(run):
        raise RunDirError(f"--out {out} is the run itself: export to another directory")
    agent, _, _ = load_run(run)  # a finished run, with an agent of the kind its config names
    state = ckpt.load(os.path.join(run, AGENT))
    policy = state if state.get("policy_only") else policy_state(agent, state)
    found = existing_run_files(out)
    if found and not overwrite:
        raise RunDirError(f"{out} already holds a run ({', '.join(found)}); pick another --out or replace it "
                          "with --overwrite")
    os.makedirs(out, exist_ok=True)
    for name in found:
        path = os.path.join(out, name)
        shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
    for name in COPIED:
        if os.path.exists(os.path.join(run, name)):
            shutil.copy2(os.path.join(run, name), os.path.join(out, name))
    ckpt.save_atomic(policy, os.path.join(out, AGENT))
    return {"run": run, "out": out, "bytes_before": os.path.getsize(os.path.join(run, AGENT)),
            "bytes_after": os.path.getsize(os.path.join(out, AGENT))}
