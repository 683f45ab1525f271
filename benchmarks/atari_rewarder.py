"""Where an Atari rewarder's time goes, per episode, against the rest of a DQN run's episode.

Run:  python benchmarks/atari_rewarder.py --demos FREEWAY_DEMOS.npz [--env atari:Freeway] [--rounds 3]
      (make the demos with: otil demos --expert data/experts/Freeway --num 10 --out FREEWAY_DEMOS.npz)

The paper's Atari rewarder (Eq. 10: the DQN's convolutions as the embedding, synced every episode) re-embeds
every demo frame after each sync, and its cosine cost is a matmul over the convolutions' 3136 features:
on Freeway, 10 demos of 2048 steps, that is 20k frames through the Nature CNN and a 10 x 2048 x 2048 x 3136
product per episode. ``tcn_encoder`` and ``motion_encoder`` embed with frozen encoders of their own into 50
features, so the demos are embedded once. For each rewarder this times, per agent episode:

- embed: the agent episode through the preprocessor (median over ``--rounds``);
- demos: re-embedding the demos after a sync (0 for a frozen embedding: cached);
- solve: cost, Sinkhorn and the pseudo-rewards (the rest of the call);

and, for the share, one episode's DQN updates (one per 4 agent steps, Table 2, batch 64) and env steps.
The first two rewarders are timed on one agent episode (a demo held out of the set) called ``--rounds``
times, with cold solves. ``motion_encoder`` learns from the agent's play: it is fitted on ``--play-episodes`` uniformly random
episodes (the seed phase's kind), then timed over a sequence of different agent episodes (the random ones,
then the held-out demo), once with cold solves (``warm_start=False``) and once warm-started from the previous
episode's potentials (the default): a warm start timed on one episode called again would start at its own
fixed point. Prints seconds per episode, Sinkhorn iterations, and each rewarder's share of an episode.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from dataclasses import replace
from typing import Any

import numpy as np
import torch


def _median_time(fn: Any, rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--demos", required=True, help="an Atari demo set (otil demos --expert ...)")
    ap.add_argument("--env", default="atari:Freeway", help="the demos' game (default atari:Freeway)")
    ap.add_argument("--rounds", type=int, default=3, help="timed calls per rewarder; the median is reported")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: one core per run)")
    ap.add_argument("--play-episodes", type=int, default=4,
                    help="random-play episodes: motion_encoder's fit, then its sequence of agent episodes (default 4)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from otil.agents import DQN, DQNConfig
    from otil.data import PixelReplayBuffer, load_demos
    from otil.envs import make
    from otil.train.imitate import make_method_rewarder

    demos = load_demos(a.demos, obs="pixels")
    agent_obs = demos.observations[0][1:]  # an episode's next observations, as the loop hands them over
    rest = replace(demos, observations=demos.observations[1:], actions=demos.actions[1:], rewards=demos.rewards[1:])
    n = len(agent_obs)
    env = make(a.env, obs="pixels", seed=0)
    shape = env.observation_space.shape
    agent = DQN(obs_shape=shape, num_actions=int(env.action_space.n), config=DQNConfig(seed_frames=0),
                action_repeat=4, seed=0)
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, {a.threads} thread(s); "
          f"{a.env}: agent episode of {n} steps against {len(rest)} demos of "
          f"{', '.join(str(len(o)) for o in rest.observations[:3])}... steps")

    # the rest of an episode: its env steps and its DQN updates (one per update_every agent steps); the env
    # steps of uniformly random episodes, kept for motion_encoder
    play: list[tuple[np.ndarray, np.ndarray]] = []
    t0 = time.perf_counter()
    env.action_space.seed(0)
    for e in range(a.play_episodes):
        obs, _ = env.reset(seed=e)
        frames, acts = [obs], []
        while True:
            act = env.action_space.sample()
            obs, _, term, trunc, _ = env.step(act)
            frames.append(obs)
            acts.append(act)
            if term or trunc:
                break
        play.append((np.stack(frames), np.asarray(acts, np.int64)))
    env_s = (time.perf_counter() - t0) / max(sum(len(x) for _, x in play), 1) * n
    replay = PixelReplayBuffer(capacity=4 * n, frame_shape=(1, *shape[1:]), action_shape=(), frame_stack=shape[0],
                               action_dtype=np.int64, nstep=3, gamma=0.99)
    for o, act in zip(rest.observations[:3], rest.actions[:3]):
        replay.add_episode(obs=o[:-1], action=np.asarray(act, np.int64).reshape(len(o) - 1),
                           reward=np.zeros(len(o) - 1, np.float32), next_obs=o[1:], terminated=False)
    cfg = agent.config
    updates = n // cfg.update_every
    t_upd = _median_time(lambda: agent.update(replay, cfg.update_every), max(a.rounds, 5) * 4)
    update_s = t_upd * updates
    print(f"\nper episode: env.step {env_s:.2f} s, DQN updates {update_s:.2f} s ({updates} x {t_upd * 1e3:.1f} ms)")

    builds: list[str] = []
    print("\n| rewarder | embed (s) | demos after a sync (s) | solve (s) | rewarder per episode (s) | share of an episode |")
    print("|---|---:|---:|---:|---:|---:|")
    # cold solves: these two are timed on one episode called again, where a warm start would begin at its own plan
    for label, overrides, syncs in (("otil, the paper's (target_encoder, synced every episode), cold solves",
                                     {"warm_start": False}, True),
                                    ("otil --preprocessor tcn_encoder (frozen), cold solves",
                                     {"preprocessor": "tcn_encoder", "warm_start": False}, False)):
        t0 = time.perf_counter()
        rw = make_method_rewarder("otil", rest, agent=agent, setting="atari", device="cpu", seed=0,
                                  overrides=overrides)  # a target encoder is synced at build
        build_s = time.perf_counter() - t0
        rw(agent_obs)  # warm-up; a frozen embedding caches the demos here
        pre = rw.preprocessor
        embed = _median_time(lambda: pre.transform(agent_obs), a.rounds)
        demo_s = _median_time(lambda: [pre.transform(d) for d in rest.observations], a.rounds) if syncs else 0.0

        def call() -> None:
            if syncs:
                rw.sync(agent.encoder)  # what the loop does every episode (P = 1)
            r = rw(agent_obs)
            assert np.isfinite(r).all()

        total = _median_time(call, a.rounds)
        solve = max(total - embed - demo_s, 0.0)
        share = total / (total + env_s + update_s)
        print(f"| {label} | {embed:.2f} | {demo_s:.2f} | {solve:.2f} | {total:.2f} | {share:.1%} |", flush=True)
        if not syncs:
            builds.append(f"tcn_encoder's one-off build, its pretraining included: {build_s:.0f} s")

    # motion_encoder: fitted on random play, then a sequence of different agent episodes, cold and warm
    fit_obs = np.concatenate([f[1:] for f, _ in play[:-1]])  # o_t, with a_{t-1}: the loop's pairs
    fit_act = np.concatenate([x for _, x in play[:-1]])
    sequence = [f[1:] for f, _ in play[:-1]] + [play[-1][0][1:], agent_obs]
    for label, warm in (("otil --preprocessor motion_encoder --warm-start false (cold solves)", False),
                        ("otil --preprocessor motion_encoder (warm start, the default)", True)):
        rw = make_method_rewarder("otil", rest, agent=agent, setting="atari", device="cpu", seed=0,
                                  overrides={"preprocessor": "motion_encoder", "warm_start": warm})
        t0 = time.perf_counter()
        fit = rw.fit_play(fit_obs, fit_act, frame_channels=1, discrete=True, num_actions=int(env.action_space.n))
        fit_s = time.perf_counter() - t0
        rw(sequence[0])  # the demos embedded (cached), and the first solve: cold in both
        pre = rw.preprocessor
        embed = _median_time(lambda: pre.transform(agent_obs), a.rounds)
        calls, iters = [], []
        for obs in sequence[1:]:
            t0 = time.perf_counter()
            r = rw(obs)
            calls.append(time.perf_counter() - t0)
            iters.append(rw.last_info["iterations"])
            assert np.isfinite(r).all()
        total = statistics.median(calls)
        share = total / (total + env_s + update_s)
        print(f"| {label} | {embed:.2f} | 0.00 | {max(total - embed, 0.0):.2f} | {total:.2f} | {share:.1%} |",
              flush=True)
        builds.append(f"{label}: Sinkhorn iterations (the most of the 10 demos') per episode {iters}")
        if warm:
            builds.append(f"motion_encoder's one-off fit on {len(fit_act)} random-play pairs: {fit_s:.0f} s "
                          f"(held-out accuracy {fit['heldout_accuracy']:.2f})")
    print("\n" + "\n".join(f"- {b}" for b in builds))


if __name__ == "__main__":
    main()
