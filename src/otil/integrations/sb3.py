"""Stable-Baselines3: relabel each finished episode in an off-policy replay buffer with OT rewards.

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
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback


class OTRelabelCallback(BaseCallback):
    """Replace the rewards of an SB3 off-policy run by OT rewards, one finished episode at a time.

    Args:
        rewarder: a callable ``(T, d) next observations -> (T,) rewards``
            (:func:`otil.rewards.make_rewarder`'s result).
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
