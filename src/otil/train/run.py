"""Build and run a training job from ids and numbers (what the ``otil`` commands call)."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np
import torch

from otil import __version__
from otil.agents import DQN, SAC, DQNConfig, DrQv2, DrQv2Config, SACConfig
from otil.agents.compiled import check_mode, compile_losses
from otil.agents.drqv2 import SHIFT_PAD
from otil.data import PixelReplayBuffer, ReplayBuffer
from otil.device import check_device, resolve_precision
from otil.memory import available_memory
from otil.envs import make
from otil.train import checkpoint as ckpt
from otil.train import table2
from otil.train.loop import LoopConfig, train
from otil.train.provenance import provenance
from otil.train.wandb_log import check_settings, wandb_run
from otil.train.rundir import RunDirError, claim, prepare_new, write_json


def _agent_config(cls: type, overrides: dict[str, Any]) -> Any:
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} setting(s) {', '.join(unknown)}; valid: {', '.join(valid)}")
    return cls(**overrides)


#: the backbones each kind of observation can train with; the first is the default (Section 4's pairing)
BACKBONES = {"states": ("sac", "ddpg"), "pixels": ("drqv2",), "discrete": ("dqn",)}


def check_backbone(backbone: str | None, kind: str) -> str:
    """``backbone`` for observations of ``kind`` (a key of `BACKBONES`), or the default when None."""
    valid = BACKBONES[kind]
    if backbone is None:
        return valid[0]
    if backbone not in valid:
        every = sorted({b for bs in BACKBONES.values() for b in bs})
        if backbone not in every:
            raise ValueError(f"unknown backbone {backbone!r}; valid: {', '.join(every)}")
        what = "discrete actions" if kind == "discrete" else f"{kind} with continuous actions"
        raise ValueError(f"backbone {backbone!r} does not train from {what}; valid there: {', '.join(valid)}")
    return backbone


def check_agent_overrides(env_id: str, obs: str, backbone: str | None, overrides: dict[str, Any]) -> None:
    """Raise what `build` would for these backbone settings, without making an environment (a sweep's
    cells are checked before any starts). ``gym:`` ids are checked against the backbone of their observation
    kind as given (their action space decides DQN only at start)."""
    overrides = dict(overrides)
    overrides.pop("std_schedule_frames", None)  # converted at start, by the environment's repeat
    kind = "discrete" if env_id.startswith("atari:") else obs
    backbone = check_backbone(backbone, kind)
    if kind == "discrete":
        _agent_config(DQNConfig, overrides)
    elif kind == "pixels":
        _agent_config(DrQv2Config, {**table2.agent_defaults(env_id, "pixels"), **overrides})
    elif backbone == "ddpg":
        _agent_config(DrQv2Config, {"std_schedule_steps": 1_000_000, "nstep": 1, **overrides})
    else:
        _agent_config(SACConfig, overrides)


def build(
    *, env_id: str, obs: str | None, frames: int, seed: int, hidden_dim: int | None = None,
    seed_frames: int | None = None, device: str = "cpu", agent_overrides: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None, backbone: str | None = None,
) -> tuple[Any, Any, Any, Any, str, Any]:
    """Environment pair, backbone and replay for an observation type (Section 4's pairing).

    States with a continuous action space: SAC (or ``backbone="ddpg"``: DrQ-v2's
    DDPG on states, noise std linear(1, 0.1) over 1M agent steps (2M frames at repeat 2) as Table 2 lists for
    states; n-step 1). Pixels with continuous actions (DMC): DrQ-v2 with a
    frame-once replay, n-step 3, buffer 150000 (quadruped: 1M, and a 1M-step noise
    schedule; `otil.train.table2`). Discrete actions (Atari): DQN,
    n-step 3, buffer 1M. Returns (env, eval_env, agent, replay, agent name,
    agent config). ``agent_overrides`` sets any field of the backbone's config
    (e.g. ``{"lr": 3e-4}``); ``env_kwargs`` go to [`otil.envs.make`][otil.envs.make] (e.g.
    ``{"action_repeat": 8}``).
    """
    check_device(device)
    env = make(env_id, obs=obs, seed=seed, **(env_kwargs or {}))
    eval_env = make(env_id, obs=obs, seed=seed + 10_000, **(env_kwargs or {}))
    repeat = int(getattr(env, "action_repeat", 1))
    overrides = {k: v for k, v in (("hidden_dim", hidden_dim), ("seed_frames", seed_frames)) if v is not None}
    overrides.update(agent_overrides or {})
    if "std_schedule_frames" in overrides:  # runs made before the schedule counted agent steps (DrQ-v2's unit)
        overrides["std_schedule_steps"] = max(int(overrides.pop("std_schedule_frames")) // repeat, 1)
    steps = max(frames // repeat, 1)
    space, shape = env.action_space, env.observation_space.shape
    kind = "discrete" if hasattr(space, "n") else "pixels" if len(shape) == 3 else "states"
    backbone = check_backbone(backbone, kind)
    if kind == "discrete":
        config: Any = _agent_config(DQNConfig, overrides)
        agent: Any = DQN(obs_shape=shape, num_actions=int(space.n), config=config, action_repeat=repeat, device=device, seed=seed)
        replay: Any = PixelReplayBuffer(capacity=min(steps, 1_000_000), frame_shape=(1, *shape[1:]), action_shape=(),
                                        frame_stack=shape[0], action_dtype=np.int64, nstep=config.nstep,
                                        gamma=config.discount)
        return env, eval_env, agent, replay, "dqn", config
    if kind == "pixels":
        config = _agent_config(DrQv2Config, {**table2.agent_defaults(env_id, "pixels"), **overrides})
        # config.json records the arithmetic the run used, not "auto"
        config = replace(config, precision=resolve_precision(config.precision, device))
        agent = DrQv2(obs_shape=shape, action_dim=space.shape[0], config=config, action_repeat=repeat, device=device, seed=seed)
        capacity = table2.replay_capacity(env_id, "pixels", 150_000)
        replay = PixelReplayBuffer(capacity=min(steps, capacity), frame_shape=(3, *shape[1:]), action_shape=space.shape,
                                   frame_stack=shape[0] // 3, nstep=config.nstep, gamma=config.discount,
                                   shift=SHIFT_PAD)  # DrQ-v2's augmentation, done by the replay
        return env, eval_env, agent, replay, "drqv2", config
    if backbone == "ddpg":
        config = _agent_config(DrQv2Config, {"std_schedule_steps": 1_000_000, "nstep": 1, **overrides})  # Table 2: states
        agent = DrQv2(obs_shape=shape, action_dim=space.shape[0], config=config, action_repeat=repeat, device=device,
                      seed=seed)
    else:
        config = _agent_config(SACConfig, overrides)
        agent = SAC(obs_dim=shape[0], action_dim=space.shape[0], config=config, action_repeat=repeat, device=device,
                    seed=seed)
    replay = ReplayBuffer(capacity=steps, obs_shape=shape, action_shape=space.shape, nstep=config.nstep,
                          gamma=config.discount)
    return env, eval_env, agent, replay, backbone, config


@dataclass
class Job:
    """One run, built and checked but not started: what `rl` and [`otil.train.imitate.imitate`][otil.train.imitate.imitate]
    hand to the loop (one at a time, or K seeds together: `run_seeds`)."""

    out: str
    env: Any
    eval_env: Any
    agent: Any
    replay: Any
    loop: LoopConfig
    backbone: str
    start: Callable[[bool, bool], None]
    """(resume, overwrite): refuse or clear the directory (`otil.train.rundir`) and write config.json"""
    finish: Callable[[dict[str, Any]], dict[str, Any]]
    """after training: the summary's extras and agent.pt; returns the summary"""
    reward_fn: Any = None
    wandb: dict[str, Any] | None = None
    """W&B settings ([`otil.train.wandb_log`][otil.train.wandb_log]); None: off"""
    compile_mode: str | None = None
    """``torch.compile`` the agent's losses in this mode ([`otil.agents.compiled`][otil.agents.compiled]); None: eager"""


def run_job(job: Job, *, resume: bool, overwrite: bool, progress: bool | str) -> dict[str, Any]:
    """Train one run in its directory, held by this process for the whole run."""
    with claim(job.out):
        job.start(resume, overwrite)
        compile_losses(job.agent, mode=job.compile_mode)
        with wandb_run(job.out, job.wandb):
            summary = train(env=job.env, eval_env=job.eval_env, agent=job.agent, replay=job.replay, config=job.loop,
                            out=job.out, reward_fn=job.reward_fn, progress=progress, resume=resume,
                            on_resume=lambda: record_budget(job.out, job.loop.frames))
        return job.finish(summary)


def run_seeds(jobs: list[Job], *, out: str, command: str, resume: bool, overwrite: bool, progress: bool | str,
              matmul_dtype: str = "float32", group_file: bool = True) -> dict[str, Any]:
    """Train the runs of K seeds (``OUT/seed_<s>``) in one process, one batched agent ([`otil.train.seeds`][otil.train.seeds]).

    ``group_file``: write ``OUT/seeds.json``, which ``--resume OUT`` reads (a sweep, which keeps its
    cells itself, does not). Returns ``{"seeds", "runs", "summaries", ...}`` with the mean final return
    and the process's frames/s.
    """
    from otil.agents.batched import MATMUL_DTYPES, BatchedDDPG, BatchedSAC
    from otil.train.seeds import SeedRun, train_seeds, write_group

    seeds = [j.loop.seed for j in jobs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds lists a seed twice: {seeds}")
    batched = {"sac": BatchedSAC, "ddpg": BatchedDDPG}
    if jobs[0].backbone not in batched:
        raise ValueError(f"--seeds trains SAC or DDPG from states as one batched computation; {jobs[0].backbone} runs "
                         "one seed per process: give --seed, or run the seeds side by side with otil sweep --workers")
    if any(j.wandb for j in jobs):
        raise ValueError("--wandb logs one run per process; with --seeds run the seeds as a sweep "
                         "(otil sweep --wandb: one W&B run per cell) or log the TensorBoard files (wandb sync --sync-tensorboard)")
    if matmul_dtype not in MATMUL_DTYPES:
        raise ValueError(f"--matmul-dtype must be one of {', '.join(MATMUL_DTYPES)}, got {matmul_dtype!r}")
    with contextlib.ExitStack() as stack:
        for j in jobs:
            os.makedirs(j.out, exist_ok=True)
            stack.enter_context(claim(j.out))
        for j in jobs:
            try:
                j.start(resume, overwrite)
            except RunDirError as exc:
                raise RunDirError(f"{exc}; the whole group of seeds: otil {command} --resume {out}"
                                  if group_file else str(exc)) from None
        if group_file and not resume:
            write_group(out, command=command, seeds=seeds, matmul_dtype=matmul_dtype)
        a0, env = jobs[0].agent, jobs[0].env
        agent = batched[jobs[0].backbone](obs_dim=env.observation_space.shape[0], action_dim=env.action_space.shape[0],
                                          seeds=seeds, config=a0.config, action_repeat=int(getattr(env, "action_repeat", 1)),
                                          device=str(a0.device), matmul_dtype=matmul_dtype)
        agent.load_agents([j.agent for j in jobs])
        compile_losses(agent, mode=jobs[0].compile_mode)
        np.random.seed(seeds[0])
        torch.manual_seed(seeds[0])
        runs = [SeedRun(out=j.out, env=j.env, eval_env=j.eval_env, replay=j.replay, reward_fn=j.reward_fn,
                        seed=j.loop.seed) for j in jobs]
        summaries = train_seeds(runs=runs, agent=agent, config=jobs[0].loop, progress=progress, resume=resume,
                                on_resume=lambda: [record_budget(j.out, j.loop.frames) for j in jobs])
        for i, j in enumerate(jobs):
            agent.agent(i)  # seed i's weights into its plain agent (j.agent), which finish() saves as agent.pt
        summaries = [j.finish(s) for j, s in zip(jobs, summaries)]
    finals = [s.get("final_eval_return") for s in summaries]
    done = [f for f in finals if f is not None]
    return {"seeds": seeds, "runs": [j.out for j in jobs], "summaries": summaries, "out": out,
            "final_eval_return": float(np.mean(done)) if len(done) == len(finals) else None,
            "frames": summaries[0]["frames"], "fps": summaries[0].get("process_fps", summaries[0]["fps"]),
            "interrupted": any(s.get("interrupted") for s in summaries)}


def rl(
    *,
    env_id: str,
    out: str,
    obs: str | None = None,
    frames: int = 100_000,
    seed: int = 0,
    hidden_dim: int | None = None,
    seed_frames: int | None = None,
    eval_every: int = 10_000,
    eval_episodes: int = 5,
    device: str = "cpu",
    progress: bool | str = True,
    checkpoint_every: int = 50_000,
    resume: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    agent_overrides: dict[str, Any] | None = None,
    backbone: str | None = None,
    overwrite: bool = False,
    seeds: list[int] | None = None,
    matmul_dtype: str = "float32",
    wandb: dict[str, Any] | None = None,
    compile_mode: str | None = None,
) -> dict[str, Any]:
    """RL on the environment's true reward (how experts are made, Section 4.1).

    SAC (or ``backbone="ddpg"``) from states, DrQ-v2 from pixels, DQN on Atari (see `build`).
    ``resume=True`` continues the run in ``out`` from its last checkpoint (a finished run: nothing
    changes). A directory that already holds a run is refused unless ``resume`` or ``overwrite``
    (`otil.train.rundir`); one process at a time writes it. ``seeds``: train those seeds (SAC
    from states) in this process as one batched computation, each a run of its own under
    ``out/seed_<s>`` ([`otil.train.seeds`][otil.train.seeds]; ``matmul_dtype="bfloat16"`` for the hidden layers'
    products; SAC and DDPG); ``seed`` is then unused. ``wandb``: log to Weights & Biases too, with these settings
    ([`otil.train.wandb_log`][otil.train.wandb_log]: project, group, name, ...; ``{}`` is off). ``compile_mode``: ``torch.compile``
    the backbone's losses (``"default"``, or ``"reduce-overhead"`` for CUDA graphs; [`otil.agents.compiled`][otil.agents.compiled]).
    """
    kw = dict(env_id=env_id, obs=obs, frames=frames, hidden_dim=hidden_dim, seed_frames=seed_frames,
              eval_every=eval_every, eval_episodes=eval_episodes, device=device, checkpoint_every=checkpoint_every,
              env_kwargs=env_kwargs, agent_overrides=agent_overrides, backbone=backbone, wandb=wandb,
              compile_mode=compile_mode)
    if seeds is not None:
        from otil.train.seeds import seed_dir

        jobs = seed_jobs(lambda seed, out: rl_job(out=out, seed=seed, **kw), list(seeds),
                         [seed_dir(out, s) for s in seeds])
        return run_seeds(jobs, out=out, command="rl",
                         resume=resume, overwrite=overwrite, progress=progress, matmul_dtype=matmul_dtype)
    return run_job(rl_job(out=out, seed=seed, **kw), resume=resume, overwrite=overwrite, progress=progress)


#: the most seeds one process trains together (each holds its own environments, replay buffer and networks)
MAX_SEEDS = 1024


def seed_jobs(make: Any, seeds: list[int], dirs: list[str]) -> list[Job]:
    """``[make(seed=s, out=d) ...]`` for a group of seeds, after checking up front that the group fits: at most
    `MAX_SEEDS`, and K replay buffers within the memory available (measured on the first seed's job;
    ``--seeds 0-100000`` grew to 13 GB before it was killed)."""
    if not seeds:
        raise ValueError("--seeds names no seed")
    if len(seeds) > MAX_SEEDS:
        raise ValueError(f"--seeds asks for {len(seeds)} seeds in one process; at most {MAX_SEEDS} (each holds its "
                         "own environments, replay buffer and networks): split them over several processes or a "
                         "sweep (otil sweep --grid seed=...)")
    first = make(seed=seeds[0], out=dirs[0])
    replay = first.replay
    per_seed = sum(int(getattr(replay, k).nbytes) for k in vars(replay)
                   if isinstance(getattr(replay, k), np.ndarray))
    need, have = per_seed * len(seeds), available_memory()
    if have is not None and need > 0.8 * have:
        raise ValueError(f"--seeds: {len(seeds)} seeds need about {need / 2**30:.1f} GiB of replay buffers "
                         f"({per_seed / 2**20:.0f} MiB each for {replay.capacity} transitions), but "
                         f"{have / 2**30:.1f} GiB is available: fewer seeds per process, or fewer --frames")
    return [first, *(make(seed=s, out=d) for s, d in zip(seeds[1:], dirs[1:]))]


def rl_job(*, env_id: str, out: str, obs: str | None, frames: int, seed: int, hidden_dim: int | None,
           seed_frames: int | None, eval_every: int, eval_episodes: int, device: str, checkpoint_every: int,
           env_kwargs: dict[str, Any] | None, agent_overrides: dict[str, Any] | None, backbone: str | None,
           wandb: dict[str, Any] | None = None, compile_mode: str | None = None) -> Job:
    """The `Job` of one ``otil rl`` run (see `rl`)."""
    wandb, compile_mode = check_settings(wandb), check_mode(compile_mode)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, eval_env, agent, replay, name, config = build(env_id=env_id, obs=obs, frames=frames, seed=seed,
                                                       hidden_dim=hidden_dim, seed_frames=seed_frames, device=device,
                                                       env_kwargs=env_kwargs, agent_overrides=agent_overrides,
                                                       backbone=backbone)
    loop = LoopConfig(frames=frames, eval_every=eval_every, eval_episodes=eval_episodes, seed=seed,
                      checkpoint_every=checkpoint_every)
    args = {"env_id": env_id, "obs": obs, "frames": frames, "seed": seed, "hidden_dim": hidden_dim,
            "seed_frames": seed_frames, "eval_every": eval_every, "eval_episodes": eval_episodes, "device": device,
            "checkpoint_every": checkpoint_every, "env_kwargs": dict(env_kwargs or {}),
            "agent_overrides": dict(agent_overrides or {}), "backbone": backbone, **({"wandb": wandb} if wandb else {}),
            **({"compile_mode": compile_mode} if compile_mode else {})}

    def start(resume: bool, overwrite: bool) -> None:
        if not resume:
            prepare_new(out, overwrite=overwrite, command="rl")
            write_json(os.path.join(out, "config.json"),
                       {"otil_version": __version__, "command": "rl", "args": args,
                        "obs": env.obs_kind if hasattr(env, "obs_kind") else obs, "agent": name,
                        "agent_config": asdict(config), "loop": asdict(loop),
                        "effective": {"action_repeat": int(getattr(env, "action_repeat", 1))},
                        "provenance": provenance()})

    def finish(summary: dict[str, Any]) -> dict[str, Any]:
        save_agent(agent, out, summary)
        return summary

    return Job(out=out, env=env, eval_env=eval_env, agent=agent, replay=replay, loop=loop, backbone=name,
               start=start, finish=finish, wandb=wandb, compile_mode=compile_mode)


def save_agent(agent: Any, out: str, summary: dict[str, Any]) -> None:
    """``<out>/agent.pt`` of a run that finished (atomic); a run resumed after it finished keeps its own."""
    path = os.path.join(out, "agent.pt")
    if summary.get("interrupted") or (summary.get("already_finished") and os.path.exists(path)):
        return
    ckpt.save_atomic(agent.state_dict(), path)


def run_args(run_dir: str, command: str) -> dict[str, Any]:
    """The arguments an ``otil <command>`` run was started with (its config.json), checked to be of that command."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{run_dir} has no config.json: not an otil run directory")
    try:
        with open(path) as f:
            cfg = json.load(f)
    except ValueError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}); it was edited or damaged") from None
    if not isinstance(cfg, dict) or cfg.get("command") != command:
        made = cfg.get("command") if isinstance(cfg, dict) else None
        raise ValueError(f"{run_dir} was made by 'otil {made}', not 'otil {command}'")
    args = cfg.get("args")
    if not isinstance(args, dict):
        raise ValueError(f"{path} has no 'args' record; it was edited or damaged")
    check_run_args(args, path)
    return args


#: the type of each argument a run's config.json records (None allowed where the value may be unset)
_ARG_TYPES: dict[str, tuple[type, ...]] = {
    "env_id": (str,), "demos": (str,), "method": (str,), "obs": (str, type(None)), "device": (str,),
    "frames": (int,), "seed": (int,), "eval_every": (int,), "eval_episodes": (int,), "checkpoint_every": (int,),
    "hidden_dim": (int, type(None)), "seed_frames": (int, type(None)), "action_repeat": (int, type(None)),
    "video": (bool,), "backbone": (str, type(None)), "init_from": (str, type(None)),
    "compile_mode": (str, type(None)), "agent_overrides": (dict,), "reward_overrides": (dict,),
    "env_kwargs": (dict,), "wandb": (dict,),
}


def check_run_args(args: dict[str, Any], path: str) -> None:
    """Each recorded argument of a known name has its type (a hand-edited ``"frames": "abc"`` or ``-5`` gets
    this message, not a traceback at the first use)."""
    for key, value in args.items():
        types = _ARG_TYPES.get(key)
        if types is None:
            continue
        low = 0 if key in ("seed", "checkpoint_every") else 1
        wrong = not isinstance(value, types) or (isinstance(value, bool) and bool not in types)
        if not wrong and isinstance(value, int) and not isinstance(value, bool):
            wrong = value < low
        if wrong:
            names = " or ".join("null" if t is type(None) else {"int": f"an integer >= {low}", "str": "a string",
                                                                 "dict": "a mapping", "bool": "true or false"}[t.__name__]
                                for t in types)
            raise ValueError(f"{path}: args.{key} must be {names}, got {value!r}; the file was edited or damaged")


def resume_args(run_dir: str, command: str, frames: int | None = None, device: str | None = None) -> dict[str, Any]:
    """`run_args`, with the frame budget and the torch device replaced by ``frames`` / ``device`` when given."""
    args = run_args(run_dir, command)
    with open(os.path.join(run_dir, "config.json")) as f:
        cfg = json.load(f)
    if cfg.get("agent") == "drqv2" and "precision" not in (cfg.get("agent_config") or {}):
        # a DrQ-v2 pixel run made before DrQv2Config.precision ran in float32: it goes on in float32, not "auto"
        args = {**args, "agent_overrides": {**(args.get("agent_overrides") or {}), "precision": "float32"}}
    return {**args, **({} if frames is None else {"frames": frames}), **({} if device is None else {"device": device})}


def record_budget(run_dir: str, frames: int) -> None:
    """Write a resumed run's (possibly changed) frame budget into its config.json; earlier budgets go to ``extended_from``."""
    path = os.path.join(run_dir, "config.json")
    with open(path) as f:
        cfg = json.load(f)
    if cfg["args"]["frames"] != frames:
        cfg.setdefault("extended_from", []).append(cfg["args"]["frames"])
        cfg["args"]["frames"] = cfg["loop"]["frames"] = frames
        with open(path, "w") as f:
            json.dump(cfg, f, indent=2)


def group_resume_args(run_dir: str, command: str, frames: int | None, device: str | None) -> dict[str, Any] | None:
    """The arguments to resume a group of seeds (``run_dir/seeds.json``) with, or None for a single run."""
    from otil.train.seeds import read_group, seed_dir

    group = read_group(run_dir)
    if group is None:
        return None
    if group.get("command") != command:
        raise ValueError(f"{run_dir} holds seeds of 'otil {group.get('command')}', not 'otil {command}'")
    args = resume_args(seed_dir(run_dir, group["seeds"][0]), command, frames, device)
    return {**args, "seeds": group["seeds"], "matmul_dtype": group.get("matmul_dtype", "float32")}


def resume_rl(run_dir: str, *, frames: int | None = None, progress: bool | str = True, device: str | None = None
              ) -> dict[str, Any]:
    """Continue an ``otil rl`` run from its last checkpoint, with the configuration it was started with.

    ``frames``: a new budget (e.g. to train an expert further), at least the
    frames already run; the run goes on from its last checkpoint, finished or not.
    A group of seeds (``otil rl --seeds``) continues as one.
    """
    args = group_resume_args(run_dir, "rl", frames, device) or resume_args(run_dir, "rl", frames, device)
    return rl(out=run_dir, progress=progress, resume=True, **args)


def run_env_kwargs(args: dict[str, Any]) -> dict[str, Any]:
    """The environment options a run was made with (its ``env_kwargs`` and ``action_repeat``)."""
    kw = dict(args.get("env_kwargs") or {})
    if args.get("action_repeat"):
        kw["action_repeat"] = args["action_repeat"]
    return kw


