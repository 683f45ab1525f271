"""Stable-Baselines3: OT rewards in an off-policy replay buffer (`OTRelabelCallback`) or an
on-policy rollout buffer (`OTRolloutCallback`, PPO and A2C).

    from stable_baselines3 import SAC
    from otil.integrations.sb3 import OTRelabelCallback

    model = SAC("MlpPolicy", env, train_freq=(1, "episode"), gradient_steps=-1)
    model.learn(150_000, callback=OTRelabelCallback(rewarder=make_rewarder("otil", demos)))

SB3 calls a callback's ``on_step`` after ``env.step`` and before the step's
transition enters the replay buffer. The callback:

- at every step, sets the step's reward to 0 before it is stored, so the agent
  never learns from the true reward (observation-only imitation);
- when an environment's episode ends, scores its next observations o_1..o_T
  (the earlier ones read back from the buffer, the last one SB3's
  ``terminal_observation``) with the rewarder, writes rewards 1..T-1 into the
  buffer rows the episode occupies, and the last one into the transition
  about to be stored.

Algorithm 1 relabels an episode before the agent trains on it. With SB3's
default ``train_freq=1`` the agent also samples the current episode's
transitions while their reward is still 0; ``train_freq=(1, "episode")`` with
``gradient_steps=-1`` trains only between episodes, when every stored
transition has its OT reward.

Works with any off-policy algorithm (SAC, TD3, DDPG, DQN) and any number of
environments, on array observations. Not supported (a clear error):
``optimize_memory_usage=True`` (next observations are not stored), dict
observation spaces, and VecNormalize (it stores rewards of its own).
"""

from __future__ import annotations

from collections.abc import Callable
import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback


class OTRelabelCallback(BaseCallback):
    """Replace the rewards of an SB3 off-policy run by OT rewards, one finished episode at a time.

    Args:
        rewarder: a callable ``(T, d) next observations -> (T,) rewards``
            ([`otil.rewards.make_rewarder`][otil.rewards.make_rewarder]'s result).
        verbose: SB3's verbosity.

    The mean imitation and true returns of finished episodes go to SB3's
    logger as ``otil/imitation_return`` and ``otil/true_return``.
    """

    def __init__(self, *, rewarder: Callable[[np.ndarray], np.ndarray], verbose: int = 0) -> None:
        super().__init__(verbose)
        self.rewarder = rewarder
        self._rows: list[list[int]] = []
        self._true: list[float] = []
        self.episodes = 0
        self.last_rewards: np.ndarray | None = None

    def _on_training_start(self) -> None:
        buf = getattr(self.model, "replay_buffer", None)
        if not isinstance(buf, ReplayBuffer) or isinstance(buf.observations, dict):
            raise TypeError("OTRelabelCallback needs an off-policy SB3 model (SAC, TD3, DDPG, DQN) with a plain "
                            f"ReplayBuffer on array observations; got {type(buf).__name__}")
        if buf.optimize_memory_usage:
            raise ValueError("OTRelabelCallback reads next observations from the buffer: create the model with "
                             "optimize_memory_usage=False")
        if getattr(self.model, "_vec_normalize_env", None) is not None:
            raise ValueError("OTRelabelCallback does not support VecNormalize (it stores rewards of its own); "
                             "normalise inside the rewarder instead (otil's preprocessors do)")
        self._rows = [[] for _ in range(self.training_env.num_envs)]
        self._true = [0.0] * self.training_env.num_envs

    def _on_step(self) -> bool:
        buf: ReplayBuffer = self.model.replay_buffer
        rewards: np.ndarray = self.locals["rewards"]  # stored after this call: edits in place land in the buffer
        dones, infos, new_obs = self.locals["dones"], self.locals["infos"], self.locals["new_obs"]
        finished = []
        for i in range(len(rewards)):
            self._true[i] += float(rewards[i])
            self._rows[i].append(buf.pos)
            if len(self._rows[i]) > buf.buffer_size:
                raise ValueError(f"an episode is longer than the replay buffer ({buf.buffer_size}); raise buffer_size")
            if dones[i]:
                last = infos[i].get("terminal_observation", new_obs[i])
                rows = self._rows[i][:-1]
                seq = np.concatenate([buf.next_observations[rows, i], np.asarray(last, buf.next_observations.dtype)[None]])
                r = np.asarray(self.rewarder(seq), np.float32)
                if r.shape != (len(seq),):
                    raise ValueError(f"the rewarder returned shape {r.shape} for {len(seq)} observations")
                buf.rewards[rows, i] = r[:-1]
                rewards[i] = r[-1]
                finished.append((float(r.sum()), self._true[i]))
                self.last_rewards = r
                self._rows[i], self._true[i] = [], 0.0
            else:
                rewards[i] = 0.0
        if finished:
            self.episodes += len(finished)
            self.logger.record("otil/imitation_return", float(np.mean([f[0] for f in finished])))
            self.logger.record("otil/true_return", float(np.mean([f[1] for f in finished])))
        return True


class OTRolloutCallback(BaseCallback):
    """OT rewards for an SB3 on-policy run (PPO, A2C): the rollout buffer relabelled before each update.

    SB3 fills the rollout buffer step by step, computes returns and advantages, then calls
    ``on_rollout_end`` before it trains on the rollout. This callback:

    - at every step sets the reward about to be stored to 0 (the agent never sees the true reward),
      and records the step's next observation (SB3's ``terminal_observation`` at an episode's end)
      and its row in the buffer;
    - at the rollout's end scores every episode that ended in the rollout with the rewarder, on its
      whole observation sequence, also the part collected in earlier rollouts, and adds the rewards
      of the steps in this rollout to their rows (so SB3's value bootstrap of a time-limit
      truncation, already in the stored reward, stays); then it recomputes returns and advantages
      (GAE) from the relabelled rewards.

    **Episodes cut by the rollout boundary.** The steps of an episode still running when the rollout
    ends are scored on the observations so far (the OT reward of the prefix); its earlier steps were
    trained on with those rewards and are not revisited. For rewards on whole episodes only, make
    ``n_steps`` a multiple of the episode length (DMC: 1000 / action repeat; the time limit of a
    gym task) so that no episode is cut.

    Args:
        rewarder: a callable ``(T, d) next observations -> (T,) rewards``
            ([`otil.rewards.make_rewarder`][otil.rewards.make_rewarder]'s result).
        verbose: SB3's verbosity.

    Supported: PPO and A2C with a plain ``RolloutBuffer`` on array observations and any number of
    environments. Not supported (a clear error): dict observation spaces and VecNormalize (it
    normalises rewards of its own). ``otil/imitation_return`` and ``otil/true_return`` (the mean over
    the episodes that ended in the rollout) go to SB3's logger.
    """

    def __init__(self, *, rewarder: Callable[[np.ndarray], np.ndarray], verbose: int = 0) -> None:
        super().__init__(verbose)
        self.rewarder = rewarder
        self.episodes = 0
        self.last_rewards: np.ndarray | None = None

    def _on_training_start(self) -> None:
        buf = getattr(self.model, "rollout_buffer", None)
        if type(buf) is not RolloutBuffer:
            raise TypeError("OTRolloutCallback needs an on-policy SB3 model (PPO, A2C) with a plain RolloutBuffer "
                            f"on array observations; got {type(buf).__name__} (off-policy: OTRelabelCallback)")
        if getattr(self.model, "_vec_normalize_env", None) is not None:
            raise ValueError("OTRolloutCallback does not support VecNormalize (it normalises rewards of its own); "
                             "normalise inside the rewarder instead (otil's preprocessors do)")
        n = self.training_env.num_envs
        self._obs: list[list[np.ndarray]] = [[] for _ in range(n)]  # the running episode's next observations
        self._rows: list[list[int]] = [[] for _ in range(n)]  # its steps' rows in the current rollout
        self._ended: list[tuple[int, np.ndarray, list[int], float]] = []  # (env, observations, rows, true return)
        self._true = [0.0] * n

    def _on_rollout_start(self) -> None:
        self._rows = [[] for _ in self._rows]  # the previous rollout's rows are gone; its observations stay
        self._ended = []

    def _on_step(self) -> bool:
        buf: RolloutBuffer = self.model.rollout_buffer
        rewards: np.ndarray = self.locals["rewards"]  # stored after this call: edits in place land in the buffer
        dones, infos, new_obs = self.locals["dones"], self.locals["infos"], self.locals["new_obs"]
        for i in range(len(rewards)):
            self._true[i] += float(rewards[i])
            rewards[i] = 0.0
            done = bool(dones[i])
            self._obs[i].append(np.asarray(infos[i].get("terminal_observation", new_obs[i]) if done else new_obs[i]))
            self._rows[i].append(buf.pos)
            if done:
                self._ended.append((i, np.stack(self._obs[i]), self._rows[i], self._true[i]))
                self._obs[i], self._rows[i], self._true[i] = [], [], 0.0
        return True

    def _score(self, obs: np.ndarray) -> np.ndarray:
        r = np.asarray(self.rewarder(obs), np.float32)
        if r.shape != (len(obs),):
            raise ValueError(f"the rewarder returned shape {r.shape} for {len(obs)} observations")
        return r

    def _on_rollout_end(self) -> None:
        buf: RolloutBuffer = self.model.rollout_buffer
        finished = []
        for i, obs, rows, true in self._ended:
            r = self._score(obs)
            buf.rewards[rows, i] += r[len(r) - len(rows):]  # the steps of this rollout (the rest were earlier)
            finished.append((float(r.sum()), true))
            self.last_rewards = r
        for i, rows in enumerate(self._rows):  # episodes the boundary cut: their prefix so far
            if rows:
                r = self._score(np.stack(self._obs[i]))
                buf.rewards[rows, i] += r[len(r) - len(rows):]
        buf.compute_returns_and_advantage(last_values=self.locals["values"], dones=self.locals["dones"])
        if finished:
            self.episodes += len(finished)
            self.logger.record("otil/imitation_return", float(np.mean([f[0] for f in finished])))
            self.logger.record("otil/true_return", float(np.mean([f[1] for f in finished])))
