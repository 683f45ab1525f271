"""Reward ranking: does an imitation reward order a run's episodes as the true reward does?

An agent that maximises an imitation reward improves on the task only while
that reward tells its better episodes from its worse ones. ``otil rescore``
measures this on a finished (or checkpointed) run. The run's checkpoint holds
its replay buffer, so the observations of its last episodes, in order. A window
of those episodes is scored again by one or more rewarders: the run's own, or
any preset with overrides (the parts of Table 1, as in Figures 7-12). For each
rewarder it compares the episodes' imitation returns ``R_imit = sum_t r_t``
(Eq. (5), squashed and aggregated) with their true returns by

- Spearman's rank correlation rho (Pearson's correlation of the ranks), and
- Kendall's tau (the share of concordant minus discordant episode pairs).

rho near 1 means the reward ranks the episodes as the task does. rho near 0,
on a window where the true returns still vary, means the reward cannot tell
them apart; a learning curve that levels off below the expert there is then
explained by the reward, not by the RL backbone. The logged imitation returns
(what the agent was trained on, row "logged") come first; an ``otil rl`` run, which
learned from the true reward, has none and is scored against the demos given.

How episodes are scored: in their order, through the rewarder as in training
(``observe`` the episode, then transform). The rewarders are stateless except
for their preprocessor:

- ``expert_standardize``, ``identity``: fixed. The run's own rewarder then
  gives exactly the logged imitation returns.
- ``agent_standardize`` at P = 1 (the default): the statistics of the scored
  episode itself, so also exactly the logged returns. At P > 1 the statistics
  are refreshed every P episodes from the window's start.
- ``discriminator`` (SIL), ``motion_encoder`` (trained on the run's seed phase),
  and DAC's discriminator (variant ``dac``): only the run's own, loaded from its
  checkpoint and held fixed. This is the final reward applied to past episodes,
  so it is not what each episode was trained on.

Pixel runs (DMC): the pixel replay keeps each frame once, so each stored
episode's observation stacks are rebuilt from its frames (`pixel_replay_episodes`).
Encoder preprocessors there: ``random_encoder`` (a fresh network, as a run's reward
is before its first sync), ``tcn_encoder`` (trained on the demos' frames first,
`otil.rewards.pretrain`), and ``target_encoder`` / ``encoder``, which embed with the
run's agent encoder as checkpointed (the reward as it would be after a sync then).
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from otil.rewards.presets import OVERRIDE_TYPES
from otil.train import checkpoint as ckpt

_AGENT_PRE = ("target_encoder", "encoder", "random_encoder")  # embed with (a copy of) the agent's encoder


class RescoreError(ValueError):
    """A run or a rewarder variant that cannot be rescored; the message says why and what to do."""


@dataclass(frozen=True)
class Variant:
    """A rewarder to score with: a preset of Table 1 and overrides of its parts."""

    label: str
    preset: str
    overrides: dict[str, Any] = field(default_factory=dict)


def parse_variant(text: str) -> Variant:
    """``"LABEL=PRESET[,key=value,...]"`` or ``"PRESET[,key=value,...]"``.

    E.g. ``"euclid+expert=otil,cost=euclidean,preprocessor=expert_standardize"``.
    Keys are the reward overrides (``OVERRIDE_TYPES``); values are converted to their type.
    """
    from otil.rewards import PRESETS

    head, *pairs = [p.strip() for p in text.split(",")]
    label, _, preset = head.rpartition("=")
    label = label or text
    if preset not in (*PRESETS, "dac"):
        raise RescoreError(f"variant {text!r}: unknown preset {preset!r}; valid: {', '.join(PRESETS)}, dac "
                           "(form: LABEL=PRESET,key=value,...)")
    if preset == "dac" and pairs:
        raise RescoreError(f"variant {text!r}: dac takes no overrides (it is the run's own discriminator)")
    overrides: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in OVERRIDE_TYPES:
            hint = " (a LABEL may not contain ',')" if value.strip() in (*PRESETS, "dac") else ""
            raise RescoreError(f"variant {text!r}: {pair!r} is not key=value with key one of "
                               f"{', '.join(OVERRIDE_TYPES)}{hint}")
        try:
            overrides[key] = OVERRIDE_TYPES[key](value.strip())
        except ValueError as exc:
            raise RescoreError(f"variant {text!r}: {key} must be a {OVERRIDE_TYPES[key].__name__}, got {value!r}") from exc
    return Variant(label=label, preset=preset, overrides=overrides)


def replay_episodes(replay: dict[str, Any], lengths: list[int]) -> list[np.ndarray]:
    """The last episodes held by a saved replay buffer, oldest first, as arrays ``(T, d)`` of ``next_obs``.

    ``replay`` is ``ReplayBuffer.state_dict()``; ``lengths`` are the run's episode
    lengths in agent steps, in order (train.csv). Storage is a ring: the oldest
    transition sits at ``pos`` once the buffer is full. Episodes end where
    ``steps_left`` is 1. The oldest one may have lost its start to the ring, which
    ``steps_left`` cannot show, so each episode is matched against its logged
    length and the first mismatch (going back in time) ends the list.
    """
    order, spans = _stored_spans(replay, lengths)
    next_obs = np.asarray(replay["next_obs"])[order]
    return [next_obs[start:stop] for start, stop in spans]


def _stored_spans(replay: dict[str, Any], lengths: list[int]) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The ring's transitions oldest first (indices), and the (start, stop) of its intact last episodes in that
    order, oldest first (see `replay_episodes`)."""
    size, pos = int(replay["size"]), int(replay["pos"])
    order = np.roll(np.arange(size), -pos)  # not yet full: pos == size, and this is the identity
    steps_left = np.asarray(replay["steps_left"])[order]
    spans: list[tuple[int, int]] = []
    stop = size
    for length in reversed(lengths):
        start = stop - length
        if start < 0 or steps_left[start] != length or steps_left[stop - 1] != 1:
            break  # the oldest episode lost its start to the ring (or the log and the buffer disagree)
        spans.append((start, stop))
        stop = start
    return order, spans[::-1]


def pixel_replay_episodes(replay: dict[str, Any], lengths: list[int], *, frame_stack: int,
                          frame_size: int) -> list[np.ndarray]:
    """`replay_episodes` for a saved `otil.data.PixelReplayBuffer`: each episode's ``next_obs`` stacks
    ``(T, frame_stack * c, frame_size, frame_size)``, rebuilt from its frames (padded frames are cropped
    back to their centre).

    The saved ring holds ``min(frames written, ring size)`` frames, so ring indices are taken modulo
    that count: when the ring has wrapped it is the ring size, and before, no index reaches it.
    """
    order, spans = _stored_spans(replay, lengths)
    ep_start, offset = np.asarray(replay["ep_start"])[order], np.asarray(replay["offset"])[order]
    frames = np.asarray(replay["frames"])
    s = (frames.shape[-1] - frame_size) // 2
    if s < 0 or frames.shape[-1] - 2 * s != frame_size:
        raise RescoreError(f"the replay's frames are {frames.shape[-1]} pixels wide, not {frame_size} (+ padding)")
    cap = len(frames)
    episodes = []
    for start, stop in spans:
        st, off = ep_start[start:stop], offset[start:stop] + 1  # next_obs_t ends at frame t + 1
        idx = np.stack([(st + np.maximum(off - j, 0)) % cap for j in range(frame_stack - 1, -1, -1)], axis=1)
        stacks = frames[idx][..., s:s + frame_size, s:s + frame_size]  # (T, k, c, size, size)
        episodes.append(stacks.reshape(stop - start, -1, frame_size, frame_size))
    return episodes


def _run_rewarder_variant(cfg: dict[str, Any]) -> Variant | None:
    r = cfg.get("rewarder") or {}
    if cfg.get("method") == "dac" and r.get("method") == "dac":
        return Variant(label="dac (the run's)", preset="dac",
                       overrides=dict((cfg.get("args") or {}).get("reward_overrides") or {}))
    if "preset" not in r:
        return None
    return Variant(label=f"{r['preset']} (the run's)", preset=r["preset"],
                   overrides={k: r[k] for k in r.get("overrides", [])})


def _frames_window(text: str | None) -> tuple[int | None, int | None]:
    if text is None:
        return None, None
    lo, sep, hi = text.partition(":")
    try:
        if sep:
            return (int(float(lo)) if lo else None), (int(float(hi)) if hi else None)
    except ValueError:
        pass
    raise RescoreError(f"frames window must be START:END in frames (either may be left out), got {text!r}")


def rescore(run_dir: str, *, variants: list[Variant] | None = None, frames: str | tuple[int | None, int | None] | None = None,
            demos: str | None = None, device: str = "cpu", progress: bool = True) -> dict[str, Any]:
    """Score a window of ``run_dir``'s stored episodes with ``variants`` (default: the run's own rewarder).

    ``run_dir`` is an ``otil train`` run on states, or an ``otil rl`` run (the true
    reward: how would a reward rank a learner that gets the task?), which needs
    ``demos`` and ``variants``. ``demos``: the demonstration set to score against
    (default: the run's own, checked unchanged). ``frames``: ``"START:END"`` (or
    a tuple) selects the episodes that ended in (START, END] frames; default the
    last third of the stored episodes. Returns ``{"run", "frames", "episodes",
    "true", "rows"}``: for a train run ``rows[0]`` is the logged imitation return;
    then one row per variant with ``label``, ``spec``, ``returns``, ``spearman``,
    ``kendall`` and ``seconds_per_episode``.
    """
    from scipy.stats import kendalltau, spearmanr
    from tqdm import tqdm

    from otil.data import load_demos
    from otil.data.demos import DemoError, file_sha256
    from otil.rewards import RewarderInputError, resolve_config
    from otil.train.imitate import make_method_rewarder, setting_of

    cfg_path, ckpt_path = os.path.join(run_dir, "config.json"), os.path.join(run_dir, ckpt.CHECKPOINT)
    if not os.path.exists(cfg_path):
        raise RescoreError(f"{run_dir} has no config.json: not an otil run directory")
    with open(cfg_path) as f:
        cfg = json.load(f)
    command = cfg.get("command")
    if command == "rl" and (demos is None or not variants):
        raise RescoreError(f"{run_dir} was made by 'otil rl': it learned from the true reward and has no imitation reward "
                           "of its own; give the demos to score against and the rewarders, e.g. --demos "
                           "data/demos/TASK.npz --variant otil")
    if command not in ("train", "rl"):
        raise RescoreError(f"{run_dir} was made by 'otil {command}', not 'otil train' or 'otil rl': it has no "
                           "episodes of a task to rescore")
    obs = cfg.get("obs")
    if obs not in ("states", "pixels") or cfg["args"]["env_id"].startswith("atari:"):
        raise RescoreError(f"{run_dir} learns from {obs} ({cfg['args']['env_id']}); rescore works on DMC state "
                           "and pixel runs")
    if not os.path.exists(ckpt_path):
        raise RescoreError(f"{run_dir} has no {ckpt.CHECKPOINT} (runs write one every --checkpoint-every frames and at the end)")
    setting = cfg.get("setting") or setting_of(cfg["args"]["env_id"], obs)  # an rl run's config has none
    own = _run_rewarder_variant(cfg)
    variants = list(variants) if variants else ([own] if own else [])
    if not variants:
        raise RescoreError(f"{run_dir} records no rewarder in its config.json; give rewarders to score its "
                           "episodes with, e.g. --variant otil")
    for v in variants:
        if v.preset == "dac":
            if own is None or own.preset != "dac":
                raise RescoreError(f"variant {v.label!r} needs a trained DAC discriminator; only a dac run's own "
                                   "(saved in its checkpoint) can be rescored")
            continue
        try:
            pre = resolve_config(v.preset, pixels=obs == "pixels", setting=setting, overrides=v.overrides)["preprocessor"]
        except RewarderInputError as exc:
            raise RescoreError(f"variant {v.label!r}: {exc}") from exc
        if (pre in _AGENT_PRE or pre in ("tcn_encoder", "motion_encoder")) != (obs == "pixels"):
            raise RescoreError(f"variant {v.label!r}: preprocessor {pre!r} does not fit a {obs} run; pixel runs take "
                               f"{', '.join(_AGENT_PRE)}, tcn_encoder and (the run's own) motion_encoder, state runs "
                               "identity, expert_standardize, agent_standardize and (the run's own) discriminator")
        if pre == "discriminator" and (own is None or (v.preset, v.overrides) != (own.preset, own.overrides)):
            raise RescoreError(f"variant {v.label!r} needs a trained discriminator; only the run's own sil rewarder "
                               "(saved in its checkpoint) can be rescored")
        if pre == "motion_encoder" and (own is None or (v.preset, v.overrides) != (own.preset, own.overrides)):
            raise RescoreError(f"variant {v.label!r}: motion_encoder learns from a run's own seed phase; only the "
                               "run's own (trained, in its checkpoint) can be rescored")

    with open(os.path.join(run_dir, "train.csv")) as f:
        rows = list(csv.DictReader(f))
    state = ckpt.load(ckpt_path)
    rows = rows[: int(state["counters"]["episode"])]  # the log may run past an older checkpoint
    lengths = [int(r["length"]) for r in rows]
    if obs == "pixels":
        env_kwargs = cfg["args"].get("env_kwargs") or {}
        stored = pixel_replay_episodes(state["replay"], lengths, frame_stack=int(env_kwargs.get("frame_stack", 3)),
                                       frame_size=int(env_kwargs.get("size", 84)))
    else:
        stored = replay_episodes(state["replay"], lengths)
    first = len(rows) - len(stored)
    end_frames = np.array([int(r["frame"]) for r in rows[first:]])
    lo, hi = frames if isinstance(frames, tuple) else _frames_window(frames)
    if lo is None and hi is None:
        pick = np.arange(len(stored))[-max(len(stored) // 3, 1):]
    else:
        pick = np.flatnonzero((end_frames > (lo if lo is not None else -1)) & (end_frames <= (hi if hi is not None else np.inf)))
    if len(pick) < 3:
        have = f"{int(end_frames[0])}-{int(end_frames[-1])}" if len(end_frames) else "none"
        window = "default (the last third)" if lo is None and hi is None else \
            f"{'' if lo is None else lo}:{'' if hi is None else hi}"
        raise RescoreError(f"the frames window {window} holds {len(pick)} stored episode(s); need at least 3 "
                           f"(the checkpoint holds episodes ending at frames {have})")
    episodes = [stored[i] for i in pick]
    idx = first + pick
    true = np.array([float(rows[i]["true_return"]) for i in idx])
    if np.ptp(true) == 0:
        raise RescoreError("every episode in the window has the same true return; there is nothing to rank")

    if demos is None:
        demos_cfg = cfg["demos"]
        if not os.path.exists(demos_cfg["path"]):
            raise RescoreError(f"the run's demos {demos_cfg['path']} are gone; rescore needs them (or give --demos)")
        if file_sha256(demos_cfg["path"]) != demos_cfg["sha256"]:
            raise RescoreError(f"{demos_cfg['path']} changed since the run; rescore needs the demos it was trained on "
                               "(or give --demos to score against another set)")
        demos = demos_cfg["path"]
    repeat = max(int(rows[0]["frame"]) // max(int(rows[0]["step"]), 1), 1)
    try:  # another task's or observation type's demos are refused here, naming both
        demo_set = load_demos(demos, obs=obs, env_id=cfg["args"]["env_id"], action_repeat=repeat)
    except DemoError as exc:
        raise RescoreError(str(exc)) from exc

    def row(label: str, spec: str, returns: np.ndarray, seconds: float | None) -> dict[str, Any]:
        rho, tau = (0.0, 0.0) if np.ptp(returns) == 0 else (float(spearmanr(returns, true)[0]), float(kendalltau(returns, true)[0]))
        return {"label": label, "spec": spec, "returns": returns, "spearman": rho, "kendall": tau, "seconds_per_episode": seconds}

    out_rows = []  # an rl run logs no imitation return
    if command == "train":
        out_rows.append(row("logged", "as trained", np.array([float(rows[i]["imitation_return"]) for i in idx]), None))
    seed = int(cfg["args"].get("seed", 0))
    bar = tqdm(total=len(variants) * len(episodes), unit="episode", disable=not progress, desc="rescore")
    agent = None
    if obs == "pixels":  # the agent as checkpointed (with its episodes), for the variants that embed with its encoder
        from otil.train.run import build, run_env_kwargs

        args = cfg["args"]
        agent = build(env_id=args["env_id"], obs=obs, frames=1000, seed=seed, device=device,
                      agent_overrides=cfg["agent_config"], env_kwargs=run_env_kwargs(args), backbone=cfg.get("agent"))[2]
        agent.load_state_dict(state["agent"])
    for v in variants:
        # as otil train builds it
        rewarder = make_method_rewarder(v.preset, demo_set, agent=agent, setting=setting, device=device,
                                        seed=seed, overrides=v.overrides, env_id=cfg["args"]["env_id"])
        if v.preset == "dac" or rewarder.config.preprocessor in ("discriminator", "motion_encoder"):  # trained, fixed
            rewarder.load_state_dict(state["rewarder"]["rewarder"])
        t0 = time.perf_counter()
        returns = []
        for ep in episodes:
            returns.append(float(np.sum(rewarder(ep), dtype=np.float64)))
            bar.update(1)
        spec = ",".join([v.preset, *(f"{k}={val}" for k, val in v.overrides.items())])
        out_rows.append(row(v.label, spec, np.array(returns), (time.perf_counter() - t0) / len(episodes)))
    bar.close()
    return {"run": run_dir, "frames": (int(end_frames[pick[0]]), int(end_frames[pick[-1]])), "episodes": len(episodes),
            "true": true, "rows": out_rows}


def markdown(result: dict[str, Any]) -> str:
    """The result as a Markdown table, with the window's true returns above it."""
    t = result["true"]
    lines = [f"{result['episodes']} episodes ending at frames {result['frames'][0]}-{result['frames'][1]}, "
             f"true return {t.mean():.1f} +- {t.std():.1f} (min {t.min():.1f}, max {t.max():.1f})", "",
             "| rewarder | spec | Spearman rho | Kendall tau | mean imitation return | s / episode |",
             "|---|---|---:|---:|---:|---:|"]
    for r in result["rows"]:
        sec = "" if r["seconds_per_episode"] is None else f"{r['seconds_per_episode']:.3f}"
        lines.append(f"| {r['label']} | {r['spec']} | {r['spearman']:+.2f} | {r['kendall']:+.2f} | "
                     f"{r['returns'].mean():.3g} | {sec} |")
    return "\n".join(lines)


def plot(result: dict[str, Any], path: str) -> str:
    """One scatter per rewarder: imitation return against true return, with rho in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    cols = min(len(rows), 4)
    nrows = -(-len(rows) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.9 * nrows), squeeze=False)
    for ax, r in zip(axes.flat, rows):
        ax.scatter(result["true"], r["returns"], s=10, alpha=0.7)
        ax.set_title(f"{r['label']}\nrho = {r['spearman']:+.2f}", fontsize=9)
        ax.set_xlabel("true return", fontsize=8)
        ax.set_ylabel("imitation return", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(rows):]:
        ax.axis("off")
    fig.suptitle(f"{os.path.basename(os.path.normpath(result['run']))}: frames {result['frames'][0]}-{result['frames'][1]}",
                 fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
