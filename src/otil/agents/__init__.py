"""RL backbones with drqv2's small API: ``act(obs, step, eval_mode)``, ``update(replay, step)``, ``encoder``.

SAC for DMC states (or DrQ-v2's DDPG on states, Table 2's state noise schedule), DrQ-v2 for DMC
pixels, DQN for Atari (Section 4, App. A).
"""

from otil.agents.dqn import DQN, DQNConfig
from otil.agents.drqv2 import DrQv2, DrQv2Config
from otil.agents.sac import SAC, SACConfig

__all__ = ["DQN", "DQNConfig", "DrQv2", "DrQv2Config", "SAC", "SACConfig"]
