"""Imitation from observations (Algorithm 1, paper Appendix C): ``otil train``.

    demos = load_demos(path, obs=...)          # states, or pixel stacks
    agent = SAC | DrQ-v2 | DQN                 # by observation type (Section 4.2); --backbone ddpg on states
    rewarder = make_rewarder(method, demos)    # Table 1 row, or DAC's discriminator
    train(..., reward_fn=LoopRewarder(...))    # relabel each episode at its end

Every method uses the same backbone, budget and exploration for a fair
comparison (Section 4.2). Per setting (Table 2): reward scale 10 / 200 / 1000
and top-K 3 / 1 / 1 for DMC states / DMC pixels / Atari.

The wiring the rewarders need from the loop lives in `LoopRewarder`:
the target encoder syncs from ``agent.encoder`` every P episodes (Eq. (10));
SIL's discriminator takes its adversarial step on each episode; DAC's
discriminator trains on replay batches after every agent update.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import asdict
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from otil import __version__
from otil.agents.compiled import check_mode
from otil.data import load_demos
from otil.data.demos import DemoError, DemoSet, file_sha256
from otil.rewards import OVERRIDES, PRESETS, make_rewarder, resolve_config
from otil.rewards.adversarial import DACRewarder
from otil.rewards.errors import RewarderInputError
from otil.suggest import did_you_mean
from otil.train import table2, warmstart
from otil.train.loop import LoopConfig, write_summary
from otil.train.provenance import provenance
from otil.train.rundir import prepare_new, write_json
from otil.train.scores import normalized_score, random_baseline
from otil.train.wandb_log import check_settings
from otil.train.run import Job, build, group_resume_args, resume_args, run_job, run_seeds, save_agent

METHODS = (*PRESETS, "dac")
#: the settings of DAC's discriminator an override may set (``--dac KEY=VALUE``; grid key ``dac.KEY``)
DAC_KEYS = ("grad_penalty", "lr", "batch_size", "update_every", "hidden")


def check_dac_overrides(overrides: dict[str, Any]) -> None:
    """DAC takes its discriminator's settings, not the OT rewarder's overrides."""
    unknown = sorted(set(overrides) - set(DAC_KEYS))
    if unknown:
        raise RewarderInputError(
            f"override(s) {', '.join(unknown)} do not apply to dac (a discriminator reward, not an OT rewarder; "
            f"they apply to {', '.join(PRESETS)}); dac takes {', '.join(DAC_KEYS)} (--dac KEY=VALUE)")


def warn_if_rarely_synced(rconf: dict[str, Any], agent_steps: int) -> None:
    """A target encoder synced every ``sync_steps`` agent steps is the agent's initial (random) encoder until
    the first sync: warn when that is more than a fifth of the run, since the reward then comes from an
    untrained encoder for that long (measured: an OTIL run from 64-pixel cartpole frames, first sync at 80% of
    the run, whose random-encoder reward ranked episodes at Spearman -0.42 against the true return;
    docs/benchmarks.md)."""
    sync = int(rconf.get("sync_steps") or 0)
    if rconf.get("preprocessor") == "target_encoder" and sync > agent_steps / 5:
        share = "the whole run" if sync > agent_steps else f"the first {sync / agent_steps:.0%} of the run"
        warnings.warn(f"the target encoder syncs every {sync} agent steps, and this run has {agent_steps}: its "
                      f"reward uses the initial, untrained encoder for {share}; pass a shorter period, "
                      f"e.g. --sync-steps {max(1, agent_steps // 10)}", UserWarning, stacklevel=3)


class LoopRewarder:
    """A rewarder as Algorithm 1 calls it: rewards at episode end, plus the rewarder's own upkeep.

    - ``target_encoder`` preprocessors: ``sync`` of the agent's embedder (`embedder`) every
      ``config.update_every`` (P) episodes, or every ``config.sync_steps`` agent steps when set
      (checked at episode ends, after the episode's rewards).
    - ``discriminator`` (SIL): one adversarial step on the episode.
    - DAC: ``update_step`` trains the discriminator on replay after each agent update.
    - ``motion_encoder``: until the agent's seed phase ends, episodes get zero rewards; one step before the
      agent's first update, ``update_step`` trains the embedding on the replay's transitions (the seed
      phase's random play: each o_t with the action a_{t-1} before it) and scores the stored episodes again
      (`PixelReplayBuffer.relabel`), so the agent never learns from an unfitted reward.
    """

    def __init__(self, *, rewarder: Any, agent: Any) -> None:
        self.rewarder, self.agent = rewarder, agent
        self.episodes = self.steps = self.synced_at = 0
        self.metrics: dict[str, float] = {}
        config = getattr(rewarder, "config", None)
        pre = getattr(config, "preprocessor", None)
        self.syncs = pre == "target_encoder"
        self.adversarial = pre == "discriminator"
        self.period = int(getattr(config, "update_every", 1) or 1)
        self.sync_steps = getattr(config, "sync_steps", None)
        self.embedder = embedder(agent, getattr(config, "embedding", "conv")) if self.syncs else None
        if hasattr(rewarder, "update_step"):
            self.update_step = rewarder.update_step
        self.learns_play = pre == "motion_encoder"
        if self.learns_play:
            self.update_step = self._fit_play_step
        self.fit_info: dict[str, Any] = {}

    def _fitted(self) -> bool:
        return bool(getattr(self.rewarder.preprocessor, "fitted", True))

    def _fit_play_step(self, replay: Any, step: int) -> dict[str, float]:
        """``motion_encoder``: fit on the seed phase's play and relabel the replay, once, just before the
        agent's first update (its ``seed_steps``; at once on an agent without a seed phase)."""
        if self._fitted() or step + 1 < int(getattr(self.agent, "seed_steps", 0)) or len(replay) < 20:
            return {}
        next_obs, actions = replay.recent_pairs()
        discrete = hasattr(self.agent, "num_actions")
        info = self.rewarder.fit_play(next_obs, actions, frame_channels=replay.channels, discrete=discrete,
                                      num_actions=getattr(self.agent, "num_actions", None))
        relabelled = replay.relabel(self.rewarder)
        self.fit_info = {**info, "fit_step": step, "relabelled_episodes": relabelled}
        score = (f"held-out accuracy {info['heldout_accuracy']:.2f} (chance {info['chance']:.2f})" if discrete
                 else f"held-out R^2 {info['heldout_r2']:.2f}")
        tqdm.write(f"motion_encoder: trained on {info['pairs']} transitions of the seed phase, {score}; "
                   f"{relabelled} stored episodes scored again")
        return {f"motion_{k}": float(v) for k, v in info.items() if isinstance(v, (int, float))}

    def __call__(self, next_obs: np.ndarray) -> np.ndarray:
        if self.learns_play and not self._fitted():  # scored again when the embedding is trained
            self.episodes += 1
            self.steps += len(next_obs)
            self.metrics = {}
            return np.zeros(len(next_obs), np.float32)
        rewards = self.rewarder(next_obs)
        self.episodes += 1
        self.steps += len(next_obs)
        due = (self.steps - self.synced_at >= self.sync_steps if self.sync_steps
               else self.episodes % self.period == 0)
        if self.syncs and due:
            self.rewarder.sync(self.embedder)
            self.synced_at = self.steps
        info = getattr(self.rewarder, "last_info", {})
        self.metrics = {k: float(v) for k, v in info.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        if self.adversarial:
            self.metrics.update(self.rewarder.update(next_obs))
        return rewards

    def state_dict(self) -> dict[str, Any]:
        return {"episodes": self.episodes, "steps": self.steps, "synced_at": self.synced_at,
                "rewarder": self.rewarder.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state["episodes"])
        self.steps, self.synced_at = int(state.get("steps", 0)), int(state.get("synced_at", 0))
        self.rewarder.load_state_dict(state["rewarder"])  # holds the target encoder as of the last sync


def embedder(agent: Any, embedding: str) -> Any:
    """The module an encoder-based rewarder embeds with: the agent's encoder (``conv``), or the encoder
    followed by its actor's trunk (``trunk``: DrQ-v2's Linear-LayerNorm-Tanh to the feature dim, as ROT
    embeds), or the encoder followed by the compressor of its temporal-contrast head (``contrast``: ATC's
    latent, `otil.agents.drqv2.TemporalContrast`). An agent without an actor trunk (DQN) embeds with its
    encoder under ``trunk``."""
    if embedding == "contrast":
        head = getattr(agent, "contrast", None)
        if head is None:
            raise ValueError("embedding='contrast' embeds with the agent's temporal-contrast head, which this agent "
                             "has not got: train DrQ-v2 from pixels with --agent temporal_contrast_weight=1 (or use "
                             "--embedding conv / trunk)")
        return torch.nn.Sequential(agent.encoder, head.compressor)
    trunk = getattr(getattr(agent, "actor", None), "trunk", None)
    if embedding == "trunk" and trunk is not None and getattr(agent, "pixels", True):
        return torch.nn.Sequential(agent.encoder, trunk)
    return agent.encoder


def setting_of(env_id: str, obs: str) -> str:
    """Table 2's setting: atari, pixels (DMC) or states."""
    return "atari" if env_id.startswith("atari:") else obs


def demo_identity(path: str, demos: DemoSet) -> dict[str, Any]:
    """What identifies a demo set in a run's config: file, sha256, and its own meta."""
    meta = demos.meta
    return {"path": os.path.abspath(path), "sha256": file_sha256(path), "env_id": meta.get("env_id"), "obs": demos.obs,
            "num_demos": len(demos), "returns": [float(r) for r in demos.returns], "mean_return": float(demos.returns.mean()),
            "made_by": meta.get("made_by"), "created": meta.get("created")}


def make_method_rewarder(
    method: str, demos: DemoSet, *, agent: Any, setting: str, device: str, seed: int,
    overrides: dict[str, Any] | None = None, env_id: str | None = None,
) -> Any:
    """The rewarder of ``method`` (``METHODS``) on ``demos``, wired to ``agent``'s encoder where it needs one.

    DAC's ``overrides`` are its discriminator's settings (`DAC_KEYS`), on top of Table 2's
    per-task defaults for ``env_id`` (`otil.train.table2.dac_defaults`).
    """
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    if method not in METHODS:
        raise RewarderInputError(f"unknown method {method!r}{did_you_mean(method, METHODS)}; valid: {', '.join(METHODS)}")
    if method == "dac":
        check_dac_overrides(overrides)
        kind = "pixels" if demos.observations[0].ndim == 4 else "states"
        return DACRewarder(demos=demos, device=device, seed=seed,
                           **{**(table2.dac_defaults(env_id, kind) if env_id else {}), **overrides})
    pre = overrides.get("preprocessor")
    pixels = demos.observations[0].ndim == 4
    wants_encoder = pre in ("target_encoder", "encoder", "random_encoder") or (pre is None and method == "otil" and pixels)
    embedding = resolve_config(method, pixels=pixels, setting=setting, overrides=overrides)["embedding"]
    return make_rewarder(method, demos, encoder=embedder(agent, embedding) if wants_encoder else None,
                         setting=setting, device=device, seed=seed, **overrides)


def _frame_stack(env: Any, env_id: str, obs: str) -> int:
    if obs != "pixels":
        return 1
    return env.observation_space.shape[0] // (1 if env_id.startswith("atari:") else 3)


def check_demos(demos: DemoSet, env: Any, obs: str) -> None:
    """Demo observations must be shaped as the run's (environment and kind are checked by load_demos)."""
    want = tuple(env.observation_space.shape)
    got = tuple(demos.observations[0].shape[1:])
    if got != want:
        hint = ""
        if obs == "pixels" and len(want) == 3 and len(got) == 3 and got[1:] != want[1:]:
            hint = (f"; render the demos at the run's frame size (otil demos --expert EXPERT --pixels --frame-size "
                    f"{want[-1]}) or train at theirs (--frame-size {got[-1]})")
        raise DemoError(f"demo observations have per-step shape {got}, the environment's {obs} are {want}{hint}")


def write_demo_set(demos: DemoSet, out: str, *, env_id: str, resume: bool, overwrite: bool) -> str:
    """``out/demos.npz``, holding an in-memory demo set, so that the run records, checks and resumes from a
    file as it does for ``--demos FILE``. Pixel stacks are written as their newest frames (3 RGB channels on
    DMC, 1 grey on Atari), from which loading stacks them again."""
    from otil.data.demos import save_demos

    path = os.path.join(out, "demos.npz")
    if os.path.exists(path):
        if resume:
            return path  # the run's own copy; resuming checks it against the run's record
        if not overwrite:
            raise DemoError(f"{path} already exists; pass overwrite=True to replace it, or pass its path as demos")
    os.makedirs(out, exist_ok=True)
    pixels = demos.obs == "pixels"
    c = 1 if env_id.startswith("atari:") else 3
    obs = [np.asarray(o) for o in demos.observations]
    save_demos(path, env_id=demos.meta.get("env_id") or env_id, states=None if pixels else obs,
               pixels=[o[:, -c:] for o in obs] if pixels else None, actions=list(demos.actions),
               rewards=list(demos.rewards), made_by={"kind": "DemoSet passed to otil.imitate"},
               action_repeat=demos.meta.get("action_repeat"), random_return=demos.meta.get("random_return"))
    return path


def imitate(
    *,
    env_id: str,
    demos: str | DemoSet,
    out: str,
    method: str = "otil",
    obs: str | None = None,
    frames: int = 100_000,
    seed: int = 0,
    eval_every: int = 10_000,
    eval_episodes: int = 5,
    device: str = "cpu",
    progress: bool | str = True,
    checkpoint_every: int = 50_000,
    video: bool = False,
    action_repeat: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    agent_overrides: dict[str, Any] | None = None,
    reward_overrides: dict[str, Any] | None = None,
    backbone: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    seeds: list[int] | None = None,
    matmul_dtype: str = "float32",
    seed_dirs: list[str] | None = None,
    wandb: dict[str, Any] | None = None,
    compile_mode: str | None = None,
    init_from: str | None = None,
) -> dict[str, Any]:
    """Train ``method`` from the observations in the demo file ``demos`` (Algorithm 1).

    ``demos`` may also be a [`otil.data.DemoSet`][otil.data.DemoSet] already in memory: it is written to ``out/demos.npz``
    (`write_demo_set`) and the run goes on from that file.

    ``reward_overrides`` are any of `otil.rewards.OVERRIDES` (each ablation
    of Figures 7-12 is one of them); ``agent_overrides`` any field of the
    backbone's config; ``backbone`` picks one of `otil.train.run.BACKBONES`
    (states: ``sac``, the default, or ``ddpg``). ``action_repeat`` overrides the environment's (DMC: 2);
    demos recorded at a smaller repeat that divides it are subsampled to match
    ([`otil.data.load_demos`][otil.data.load_demos]'s ``stride``). Everything is checked before
    training starts. ``env_kwargs`` go to [`otil.envs.make`][otil.envs.make]. The run
    directory gets ``config.json`` (resolved config, otil version, demo
    identity), logs, checkpoints, ``agent.pt`` and ``summary.json`` (with the
    expert's return and the normalised score, `otil.train.scores`). A directory that already holds
    a run is refused unless ``resume`` (a finished run: nothing changes) or
    ``overwrite`` (`otil.train.rundir`); one process at a time writes it. ``seeds``: train those
    seeds (SAC or DDPG from states) in this process as one batched computation, each a run of its own under
    ``out/seed_<s>`` with its own rewarder ([`otil.train.seeds`][otil.train.seeds]); ``seed`` is then unused.
    ``seed_dirs``: the seeds' run directories instead (a sweep's cells; no ``out/seeds.json``).
    ``wandb``: log to Weights & Biases too, with these settings ([`otil.train.wandb_log`][otil.train.wandb_log]).
    ``compile_mode``: ``torch.compile`` the backbone's losses ([`otil.agents.compiled`][otil.agents.compiled]; None: eager).
    ``init_from``: start the agent from this finished run's ([`otil.train.warmstart`][otil.train.warmstart]: ORCA as its authors
    train it, after TemporalOT); one run at a time.
    """
    if isinstance(demos, DemoSet):
        if seeds is not None:
            raise ValueError("demos=DemoSet with seeds: save the set first (otil.data.save_demos) and pass its path")
        demos = write_demo_set(demos, out, env_id=env_id, resume=resume, overwrite=overwrite)
    elif not isinstance(demos, (str, os.PathLike)):
        raise DemoError(f"demos must be a demo file's path or an otil.data.DemoSet, got {type(demos).__name__}")
    kw = dict(env_id=env_id, demos=os.fspath(demos), method=method, obs=obs, frames=frames, eval_every=eval_every,
              eval_episodes=eval_episodes, device=device, checkpoint_every=checkpoint_every, video=video,
              action_repeat=action_repeat, env_kwargs=env_kwargs, agent_overrides=agent_overrides,
              reward_overrides=reward_overrides, backbone=backbone, wandb=wandb, compile_mode=compile_mode)
    if seeds is not None:
        if init_from is not None:
            raise ValueError("--init-from warm-starts one run: give --seed, not --seeds (one run per seed)")
        from otil.train.seeds import seed_dir

        if seed_dirs is not None and len(seed_dirs) != len(seeds):
            raise ValueError(f"seed_dirs: one run directory per seed ({len(seeds)}), got {len(seed_dirs)}")
        dirs = seed_dirs or [seed_dir(out, s) for s in seeds]
        from otil.train.run import seed_jobs

        jobs = seed_jobs(lambda seed, out: imitate_job(out=out, seed=seed, **kw), list(seeds), list(dirs))
        return run_seeds(jobs, out=out,
                         command="train", resume=resume, overwrite=overwrite, progress=progress,
                         matmul_dtype=matmul_dtype, group_file=seed_dirs is None)
    return run_job(imitate_job(out=out, seed=seed, init_from=init_from, **kw), resume=resume, overwrite=overwrite,
                   progress=progress)


def imitate_job(
    *, env_id: str, demos: str, out: str, method: str, obs: str | None, frames: int, seed: int, eval_every: int,
    eval_episodes: int, device: str, checkpoint_every: int, video: bool, action_repeat: int | None,
    env_kwargs: dict[str, Any] | None, agent_overrides: dict[str, Any] | None,
    reward_overrides: dict[str, Any] | None, backbone: str | None, wandb: dict[str, Any] | None = None,
    compile_mode: str | None = None, init_from: str | None = None,
) -> Job:
    """The [`otil.train.run.Job`][otil.train.run.Job] of one ``otil train`` run (see `imitate`), everything checked."""
    wandb, compile_mode = check_settings(wandb), check_mode(compile_mode)
    if method not in METHODS:
        raise RewarderInputError(f"unknown method {method!r}{did_you_mean(method, METHODS)}; valid: {', '.join(METHODS)}")
    if method == "dac":
        check_dac_overrides(reward_overrides or {})
    elif unknown := sorted(set(reward_overrides or {}) - set(OVERRIDES)):
        raise RewarderInputError(f"unknown reward override(s) {', '.join(unknown)}; valid: {', '.join(OVERRIDES)}")
    obs = obs or ("pixels" if env_id.startswith("atari:") else "states")
    np.random.seed(seed)
    torch.manual_seed(seed)
    env_kwargs = {**(env_kwargs or {}), **({} if action_repeat is None else {"action_repeat": action_repeat})}
    built = dict(env_id=env_id, obs=obs, frames=frames, seed=seed, device=device, env_kwargs=env_kwargs,
                 backbone=backbone)
    env, eval_env, agent, replay, name, agent_config = build(agent_overrides=agent_overrides, **built)
    if init_from is not None:
        if os.path.abspath(init_from) == os.path.abspath(out):
            raise ValueError(f"--init-from {init_from} is --out itself: warm-start a new run directory from it")
        if (warm := warmstart.defaults(agent_overrides, agent_config)) != (agent_overrides or {}):
            agent_overrides = warm  # the authors' seed phase and actor delay, unless given: built again with them
            env, eval_env, agent, replay, name, agent_config = build(agent_overrides=agent_overrides, **built)
    demo_set = load_demos(demos, obs=obs, env_id=env_id, frame_stack=_frame_stack(env, env_id, obs),
                          action_repeat=int(getattr(env, "action_repeat", 1)))
    check_demos(demo_set, env, obs)
    setting = setting_of(env_id, obs)
    rewarder = make_method_rewarder(method, demo_set, agent=agent, setting=setting, device=device, seed=seed, env_id=env_id,
                                    overrides=reward_overrides)
    loop = LoopConfig(frames=frames, eval_every=eval_every, eval_episodes=eval_episodes, seed=seed,
                      checkpoint_every=checkpoint_every, video=video)
    expert_return = float(demo_set.returns.mean())
    args = {"env_id": env_id, "demos": demos, "method": method, "obs": obs, "frames": frames, "seed": seed,
            "eval_every": eval_every, "eval_episodes": eval_episodes, "device": device,
            "checkpoint_every": checkpoint_every, "video": video, "action_repeat": action_repeat,
            "env_kwargs": dict(env_kwargs), "agent_overrides": dict(agent_overrides or {}),
            "reward_overrides": dict(reward_overrides or {}), "backbone": backbone, **({"wandb": wandb} if wandb else {}),
            **({"compile_mode": compile_mode} if compile_mode else {}), **({"init_from": init_from} if init_from else {})}
    rconf = rewarder.config.to_dict() if hasattr(rewarder.config, "to_dict") else dict(rewarder.config)
    warn_if_rarely_synced(rconf, frames // int(getattr(env, "action_repeat", 1)))
    identity = demo_identity(demos, demo_set)
    config_path = os.path.join(out, "config.json")
    random: list[float | None] = [None]
    effective: dict[str, Any] = {"action_repeat": int(getattr(env, "action_repeat", 1)),
                                 **({"solver": rewarder.solver_settings()} if hasattr(rewarder, "solver_settings") else {})}

    def start(resume: bool, overwrite: bool) -> None:
        if resume and os.path.exists(config_path):
            with open(config_path) as f:
                started = json.load(f)["demos"]
            if started["sha256"] != identity["sha256"]:
                raise DemoError(f"{demos} changed since the run started; resume with the demos it was started with")
            random[0] = started.get("random_return")
            return
        if not resume:
            if init_from is not None:  # before the directory is cleared: a bad --init-from leaves it as it was
                effective["init_from"] = warmstart.warm_start(agent, init_from, env_id=env_id, obs=obs, backbone=name)
            prepare_new(out, overwrite=overwrite, command="train")
        # one random-play return per environment and action repeat (shipped, cached, or measured once), not
        # the demo file's (measured at the demos' repeat) nor one per seed; kept in config.json
        baseline = random_baseline(env_id, action_repeat=int(getattr(env, "action_repeat", 1)),
                                   env_kwargs=env_kwargs, obs=obs)
        random[0] = float(baseline["mean"])
        identity["random_return"] = random[0]
        identity["random_baseline"] = {k: baseline[k] for k in ("key", "sem", "episodes", "seed", "source")}
        write_json(config_path, {"otil_version": __version__, "command": "train", "args": args, "method": method,
                                 "obs": obs, "setting": setting, "agent": name, "agent_config": asdict(agent_config),
                                 "rewarder": rconf, "loop": asdict(loop), "demos": identity, "effective": effective,
                                 "provenance": provenance()})

    def finish(summary: dict[str, Any]) -> dict[str, Any]:
        if hasattr(rewarder, "non_converged"):  # solves that stopped at max_iter (the rewarder warned once)
            summary["non_converged_solves"] = int(rewarder.non_converged)
        summary["expert_return"], summary["random_return"] = expert_return, random[0]
        if summary.get("final_eval_return") is not None:
            summary["normalized_return"] = normalized_score(summary["final_eval_return"], expert_return, random[0])
        write_summary(out, {k: v for k, v in summary.items() if k != "already_finished"})
        save_agent(agent, out, summary)
        return summary

    return Job(out=out, env=env, eval_env=eval_env, agent=agent, replay=replay, loop=loop, backbone=name,
               start=start, finish=finish, reward_fn=LoopRewarder(rewarder=rewarder, agent=agent), wandb=wandb,
               compile_mode=compile_mode)


def resume_imitate(run_dir: str, *, frames: int | None = None, progress: bool | str = True, device: str | None = None
                   ) -> dict[str, Any]:
    """Continue an ``otil train`` run from its last checkpoint, with the configuration it was started with.

    ``frames``: a new budget, at least the frames already run; the run goes on from its last checkpoint, finished or not.
    A group of seeds (``otil train --seeds``) continues as one.
    """
    args = group_resume_args(run_dir, "train", frames, device) or resume_args(run_dir, "train", frames, device)
    return imitate(out=run_dir, progress=progress, resume=True, **args)
