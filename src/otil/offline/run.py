"""``otil offline``: train an offline learner (`otil.offline.learners`) on a dataset, with ``otil train``'s run
conventions.

- The run directory is the user's (`otil.train.rundir`): a new run refuses one that holds a run unless
  ``overwrite``; one process at a time; ``resume`` continues from ``checkpoint.pt`` (atomic, written every
  ``checkpoint_every`` updates and at SIGINT or SIGTERM; after a SIGKILL the last one stands), and the logs
  are cut back to it, so a resumed run's rows follow on with no gap and no duplicate.
- The dataset is checked against the environment (observation and action shapes, actions within the
  action bounds, finite values) and recorded by path and sha256 in ``config.json``; a resume refuses a
  dataset file that changed since.
- Every ``eval_every`` updates the deterministic policy plays ``eval_episodes`` episodes of the real
  environment (true return): ``eval.csv`` (its ``frame`` column counts gradient updates, ``config.json``
  says so under ``x_unit``), TensorBoard under ``tb``, one line per evaluation off a terminal.
  ``train.csv`` logs the losses every ``log_every`` updates. ``summary.json`` at the end, and ``agent.pt``
  (the learner's state, for `otil eval`-like use through `load_offline`).
- Rewards: the dataset's ``rewards`` (a labelled copy's, `otil.offline.label`); the true rewards the file
  keeps (``infos/true_reward``) are never used for learning, only reported (``true_return`` of the episodes).
"""

from __future__ import annotations

import json
import os
import signal
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from otil import __version__
from otil.offline.datasets import DatasetError, Episode, is_hdf5, read_dataset
from otil.offline.learners import OfflineLearner, make_config
from otil.train import checkpoint as ckpt
from otil.train.loop import LINES, CSVLog, EvalLines, evaluate, write_summary
from otil.train.provenance import provenance
from otil.train.rundir import claim, prepare_new, write_json

X_UNIT = "gradient updates"


@dataclass
class OfflineData:
    """A dataset as flat transition arrays, ready to sample: ``obs``, ``action``, ``reward`` (scaled as the
    learner asks), ``next_obs``, ``terminated``; ``obs_mean`` / ``obs_std`` (TD3+BC standardises with them)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    returns: np.ndarray
    """each episode's return under ``rewards`` (before scaling)"""
    true_returns: np.ndarray | None
    """each episode's true return, where the file keeps it (``infos/true_reward``; else its ``rewards``)"""
    reward_scale: float = 1.0
    obs_mean: np.ndarray | None = None
    obs_std: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.reward)

    @classmethod
    def from_episodes(cls, episodes: list[Episode], *, reward_scale: str = "none", standardize: bool = False
                      ) -> OfflineData:
        obs = np.concatenate([e.observations[:-1] for e in episodes]).astype(np.float32)
        nxt = np.concatenate([e.observations[1:] for e in episodes]).astype(np.float32)
        act = np.concatenate([e.actions for e in episodes]).astype(np.float32).reshape(len(obs), -1)
        rew = np.concatenate([e.rewards for e in episodes]).astype(np.float32)
        term = np.concatenate([np.arange(len(e)) == len(e) - 1 if e.terminated else np.zeros(len(e), bool)
                               for e in episodes]).astype(np.float32)
        for name, x in (("observations", obs), ("next observations", nxt), ("actions", act), ("rewards", rew)):
            if not np.isfinite(x).all():
                raise DatasetError(f"the dataset's {name} hold NaN or inf")
        returns = np.array([float(e.rewards.sum()) for e in episodes])
        true = (np.array([float(e.infos["true_reward"].sum()) for e in episodes])
                if all("true_reward" in e.infos for e in episodes) else None)
        scale = 1.0
        if reward_scale == "returns":  # IQL's locomotion rule: 1000 over the dataset's range of returns
            span = float(returns.max() - returns.min())
            scale = 1000.0 / span if span > 1e-8 else 1.0
        mean = std = None
        if standardize:  # TD3+BC's state normalisation
            mean, std = obs.mean(0), obs.std(0) + 1e-3
            obs, nxt = (obs - mean) / std, (nxt - mean) / std
        return cls(obs=obs, action=act, reward=rew * scale, next_obs=nxt, terminated=term, returns=returns,
                   true_returns=true, reward_scale=scale, obs_mean=mean, obs_std=std)

    def sample(self, batch_size: int, rng: np.random.Generator, device: torch.device | str = "cpu"
               ) -> dict[str, torch.Tensor]:
        idx = rng.integers(0, len(self), size=batch_size)
        return {k: torch.as_tensor(getattr(self, k)[idx], device=device)
                for k in ("obs", "action", "reward", "next_obs", "terminated")}


@dataclass(frozen=True)
class OfflineLoopConfig:
    """Budgets and intervals of an offline run, in gradient updates."""

    updates: int = 100_000
    eval_every: int = 10_000
    eval_episodes: int = 5
    checkpoint_every: int = 10_000
    log_every: int = 1_000
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("updates", "eval_every", "eval_episodes", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")


def check_dataset(episodes: list[Episode], env: Any, source: str) -> None:
    """Refuse a dataset whose observations or actions do not fit ``env``, naming the mismatch."""
    obs_shape = tuple(env.observation_space.shape)
    act_shape = tuple(env.action_space.shape)
    got_obs = tuple(episodes[0].observations.shape[1:])
    got_act = tuple(np.asarray(episodes[0].actions).shape[1:]) or (1,)
    if got_obs != obs_shape:
        raise DatasetError(f"{source}: observations are shaped {got_obs}, the environment's {obs_shape}: a dataset "
                           "of another task (give its --env), or of pixels")
    if got_act != act_shape:
        raise DatasetError(f"{source}: actions are shaped {got_act}, the environment's {act_shape}")
    lo, hi = env.action_space.low, env.action_space.high
    acts = np.concatenate([np.asarray(e.actions).reshape(len(e), -1) for e in episodes])
    if (acts < lo - 1e-6).any() or (acts > hi + 1e-6).any():
        raise DatasetError(f"{source}: actions lie outside the environment's bounds [{lo.min()}, {hi.max()}] "
                           f"(found {acts.min():.3g} to {acts.max():.3g}): rescale them to the action space")


def dataset_identity(source: str) -> dict[str, Any]:
    """Path and sha256 of an HDF5 dataset (a Minari one: its id and the sha256 of its data file)."""
    from otil.data.demos import file_sha256

    if is_hdf5(source):
        return {"path": os.path.abspath(source), "sha256": file_sha256(source)}
    import minari

    path = os.path.join(minari.storage.get_dataset_path(source), "data", "main_data.hdf5")
    return {"minari_id": source, "sha256": file_sha256(path) if os.path.exists(path) else None}


def offline(*, dataset: str, out: str, algo: str = "iql", env_id: str | None = None, action_repeat: int | None = None,
            updates: int = 100_000, eval_every: int = 10_000, eval_episodes: int = 5, checkpoint_every: int = 10_000,
            log_every: int = 1_000, seed: int = 0, agent_overrides: dict[str, Any] | None = None,
            resume: bool = False, overwrite: bool = False, progress: bool | str = True, device: str = "cpu"
            ) -> dict[str, Any]:
    """Train ``algo`` on ``dataset`` into ``out`` (see the module doc); returns the run's summary.

    ``env_id`` / ``action_repeat``: the environment to evaluate in; by default the dataset's own record
    (otil's datasets carry both). ``resume``: continue ``out`` (its config.json gives every setting but
    ``updates``, which may be raised).
    """
    from otil.envs import make

    if resume:
        cfg_path = os.path.join(out, "config.json")
        if not os.path.exists(cfg_path):
            raise FileNotFoundError(f"--resume: {out} has no config.json; nothing to resume")
        with open(cfg_path) as f:
            saved = json.load(f)
        if saved.get("command") != "offline":
            raise ValueError(f"--resume: {out} is an `otil {saved.get('command')}` run, not an offline one")
        a = saved["args"]
        dataset, algo, env_id, action_repeat = a["dataset"], a["algo"], a["env_id"], a["action_repeat"]
        eval_every, eval_episodes, checkpoint_every, log_every, seed = (
            a["eval_every"], a["eval_episodes"], a["checkpoint_every"], a["log_every"], a["seed"])
        agent_overrides = a["agent_overrides"]
        if dataset_identity(dataset)["sha256"] != saved["dataset"]["sha256"]:
            raise DatasetError(f"--resume: {dataset} changed since {out} started (its sha256 differs); resume with "
                               "the original file, or start a new run")
    loop = OfflineLoopConfig(updates=updates, eval_every=eval_every, eval_episodes=eval_episodes,
                             checkpoint_every=checkpoint_every, log_every=log_every, seed=seed)
    config = make_config(algo, agent_overrides)
    episodes, meta = read_dataset(dataset)
    env_id = env_id or meta.get("env_id")
    if not env_id:
        raise DatasetError(f"{dataset} does not say which environment it is of: give --env (e.g. dmc:walker_walk)")
    if meta.get("env_id") and meta["env_id"] != env_id:
        raise DatasetError(f"{dataset} is a dataset of {meta['env_id']}, not of {env_id}")
    if action_repeat is None and meta.get("action_repeat") is not None:
        action_repeat = int(meta["action_repeat"])
    env_kwargs = {"action_repeat": int(action_repeat)} if action_repeat is not None and env_id.startswith("dmc:") else {}
    env = make(env_id, obs="states", seed=seed + 10_000, **env_kwargs)
    check_dataset(episodes, env, dataset)
    data = OfflineData.from_episodes(episodes, reward_scale=config.reward_scale, standardize=algo == "td3bc")
    learner = OfflineLearner(algo=algo, obs_dim=data.obs.shape[1], action_dim=data.action.shape[1], config=config,
                             total_updates=updates, obs_mean=data.obs_mean, obs_std=data.obs_std, seed=seed,
                             device=device)
    os.makedirs(out, exist_ok=True)
    with claim(out):
        if not resume:
            prepare_new(out, overwrite=overwrite, command="offline")
            label = _label_of(dataset)
            write_json(os.path.join(out, "config.json"), {
                "otil_version": __version__, "command": "offline", "method": method_name(algo, label),
                "x_unit": X_UNIT, "demos": _demos_of(label),
                "args": {"dataset": dataset, "algo": algo, "env_id": env_id,
                         "action_repeat": int(getattr(env, "action_repeat", 1)), "updates": updates,
                         "eval_every": eval_every, "eval_episodes": eval_episodes,
                         "checkpoint_every": checkpoint_every, "log_every": log_every, "seed": seed,
                         "agent_overrides": dict(agent_overrides or {})},
                "agent": algo, "agent_config": asdict(config),
                "dataset": {**dataset_identity(dataset), "episodes": len(episodes), "transitions": len(data),
                            "mean_return": float(data.returns.mean()),
                            "mean_true_return": None if data.true_returns is None else float(data.true_returns.mean()),
                            "reward_scale": data.reward_scale, "label": label},
                "provenance": provenance()})
        elif updates != saved["args"]["updates"]:  # a budget raised on resume: the config says the new one
            saved["args"]["updates"] = updates
            write_json(os.path.join(out, "config.json"), saved)
        return _train(data=data, learner=learner, env=env, loop=loop, out=out, resume=resume, progress=progress)


def _label_of(dataset: str) -> dict[str, Any] | None:
    """What labelled ``dataset`` (`otil.offline.label.label_record`: preset, overrides, demos), or None."""
    from otil.offline.label import label_record

    try:
        rec = label_record(dataset)
    except DatasetError:
        return None
    return None if rec is None else {k: rec.get(k) for k in ("preset", "overrides", "demos")}


def method_name(algo: str, label: dict[str, Any] | None) -> str:
    """How `otil report` names a run: the learner and the rewards it learnt from, e.g. ``iql on otr (1 demo)``
    or ``iql on the file's rewards``; runs on two labellings are two curves, never one."""
    if label is None:
        return f"{algo} on the file's rewards"
    n = _num_demos(label)
    rest = ",".join(f"{k}={v}" for k, v in sorted((label.get("overrides") or {}).items()) if k != "num_demos")
    return f"{algo} on {label.get('preset')}{' ' + rest if rest else ''} ({n} demo{'s' if n != 1 else ''})"


def _num_demos(label: dict[str, Any]) -> int | None:
    """How many demos labelled the file: a ``num_demos`` override, else every demo of the set."""
    return (label.get("overrides") or {}).get("num_demos") or (label.get("demos") or {}).get("num_demos")


def _demos_of(label: dict[str, Any] | None) -> dict[str, Any] | None:
    """The demonstrations a labelled dataset was scored against, as a run records its demos (their mean return
    is the demonstrator's, for normalised scores; their sha256 keeps runs on two demo sets apart)."""
    if label is None or not label.get("demos"):
        return None
    d = label["demos"]
    n = _num_demos(label)
    returns = (d.get("returns") or [])[:n]
    return {"path": d.get("path"), "sha256": d.get("sha256"), "num_demos": n,
            "mean_return": float(sum(returns) / len(returns)) if returns else None}


def _train(*, data: OfflineData, learner: OfflineLearner, env: Any, loop: OfflineLoopConfig, out: str, resume: bool,
           progress: bool | str) -> dict[str, Any]:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    ckpt_path = os.path.join(out, ckpt.CHECKPOINT)
    counters: dict[str, Any] = {"updates": 0, "wall": 0.0, "eval_rows": 0, "train_rows": 0, "last_eval": None,
                                "next_eval": 0}
    rng = np.random.default_rng(loop.seed)
    if resume:
        if not os.path.exists(ckpt_path):
            raise FileNotFoundError(f"--resume: no {ckpt.CHECKPOINT} in {out}; nothing to resume")
        with ckpt.readable(ckpt_path):
            state = ckpt.load(ckpt_path)
            if not isinstance(state, dict) or not {"learner", "counters", "rng", "sampler"} <= set(state):
                raise ckpt.CheckpointError(f"{ckpt_path} is not a checkpoint of an offline run")
            learner.load_state_dict(state["learner"])
            counters = state["counters"]
            ckpt.set_global_rng_state(state["rng"])
            rng.bit_generator.state = state["sampler"]
            ckpt.set_env_rng_state(env, state["env_rng"])
        if loop.updates < counters["updates"]:
            raise ValueError(f"--updates {loop.updates} is below the {counters['updates']} updates {out} has run")
        if counters.get("done") and loop.updates > counters["updates"]:
            counters["done"] = False
            counters["next_eval"] = counters["updates"] + loop.eval_every
        ckpt.truncate_csv(os.path.join(out, "eval.csv"), counters["eval_rows"])
        ckpt.truncate_csv(os.path.join(out, "train.csv"), counters["train_rows"])
    else:
        env.reset(seed=loop.seed + 10_000)
    eval_log = CSVLog(os.path.join(out, "eval.csv"), ["frame", "step", "episode", "eval_return", "wall_time", "fps"])
    train_log = CSVLog(os.path.join(out, "train.csv"), ["frame", "loss_actor", "loss_qvalue", "loss_value", "wall_time"])
    tb = SummaryWriter(os.path.join(out, "tb"), purge_step=counters["updates"] + 1 if resume else None)
    t0 = time.time() - counters["wall"]
    shown = EvalLines(progress, total=loop.updates, start=counters["updates"], unit="update")
    stop = {"signal": None}
    old = {sig: signal.signal(sig, lambda s, _f: stop.__setitem__("signal", s)) for sig in (signal.SIGINT, signal.SIGTERM)}
    n = counters["updates"]

    def save() -> None:
        counters.update(updates=n, wall=time.time() - t0)
        ckpt.save_atomic({"learner": learner.state_dict(), "counters": dict(counters), "rng": ckpt.global_rng_state(),
                          "sampler": rng.bit_generator.state, "env_rng": ckpt.env_rng_state(env)}, ckpt_path)

    def run_eval() -> float:
        ret = evaluate(env, learner, loop.eval_episodes, n)
        eval_log.write({"frame": n, "step": n, "episode": 0, "eval_return": ret, "wall_time": time.time() - t0,
                        "fps": n / max(time.time() - t0, 1e-9)})
        tb.add_scalar("eval/return", ret, n)
        counters["eval_rows"] += 1
        counters["last_eval"] = ret
        shown(n, ret)
        return ret

    bar = tqdm(total=loop.updates, initial=n, unit="update", disable=not shown.bar, dynamic_ncols=True)
    final = None
    try:
        if counters.get("done"):
            final = counters["last_eval"]
        while not counters.get("done"):
            if n >= counters["next_eval"] and n < loop.updates:
                run_eval()
                counters["next_eval"] += loop.eval_every
            if n >= loop.updates:
                final = run_eval()
                counters["done"] = True
                save()
                break
            metrics = learner.update(data.sample(learner.config.batch_size, rng, learner.device))
            n += 1
            bar.update(1)
            if n % loop.log_every == 0:
                train_log.write({"frame": n, **metrics, "wall_time": time.time() - t0})
                counters["train_rows"] += 1
                for k, v in metrics.items():
                    tb.add_scalar(f"agent/{k}", v, n)
            if stop["signal"] is not None or n % loop.checkpoint_every == 0:
                save()
                if stop["signal"] is not None:
                    break
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        bar.close()
        tb.close()
        eval_log.close()
        train_log.close()
    wall = time.time() - t0
    interrupted = stop["signal"] is not None and not counters.get("done")
    if not interrupted:
        ckpt.save_atomic(learner.state_dict(), os.path.join(out, "agent.pt"))
    summary = {"final_eval_return": final, "updates": n, "wall_time": wall, "updates_per_s": n / max(wall, 1e-9),
               "interrupted": interrupted,
               "dataset_mean_true_return": None if data.true_returns is None else float(data.true_returns.mean())}
    write_summary(out, summary)
    return summary


def load_offline(run_dir: str, cfg: dict[str, Any], *, device: str = "cpu", seed: int = 0
                 ) -> tuple[OfflineLearner, Any, dict[str, Any]]:
    """(learner, evaluation environment, config) of a finished offline run (`otil eval` reads it through
    `otil.train.saved.load_run`); ``agent.pt`` is read with ``weights_only``."""
    from otil.envs import make

    a = cfg["args"]
    env = make(a["env_id"], obs="states", seed=seed,
               **({"action_repeat": int(a["action_repeat"])} if a["env_id"].startswith("dmc:") else {}))
    path = os.path.join(run_dir, "agent.pt")
    with ckpt.readable(path):
        state = ckpt.load(path, map_location=device)
    learner = OfflineLearner(algo=a["algo"], obs_dim=int(env.observation_space.shape[0]),
                             action_dim=int(env.action_space.shape[0]), config=make_config(a["algo"], a["agent_overrides"]),
                             total_updates=a["updates"], device=device)
    learner.load_state_dict(state)
    return learner, env, cfg


def resume_offline(run_dir: str, *, updates: int | None = None, progress: bool | str = LINES) -> dict[str, Any]:
    """Continue an interrupted (or extend a finished) offline run."""
    with open(os.path.join(run_dir, "config.json")) as f:
        args = json.load(f)["args"]
    return offline(dataset=args["dataset"], out=run_dir, updates=updates or args["updates"], resume=True,
                   progress=progress)
