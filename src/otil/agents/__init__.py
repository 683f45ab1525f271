"""RL backbones with drqv2's small API: ``act(obs, step, eval_mode)``, ``update(replay, step)``, ``encoder``."""

from otil.agents.sac import SAC, SACConfig

__all__ = ["SAC", "SACConfig"]
