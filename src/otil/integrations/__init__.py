"""otil rewarders in other RL code: a gymnasium wrapper and a Stable-Baselines3 callback.

An OT reward is known only when the episode ends (the whole trajectory is
matched against the demos), so neither is a per-step reward wrapper:

- [`otil.integrations.gymnasium.OTRewardWrapper`][otil.integrations.gymnasium.OTRewardWrapper] records an episode's
  observations and, at its last step, hands the episode's rewards to the
  caller (``info["otil_rewards"]`` and an optional callback).
- `otil.integrations.sb3.OTRelabelCallback` rewrites the rewards of the
  just-finished episode inside an SB3 off-policy replay buffer, so
  ``SAC("MlpPolicy", env).learn(..., callback=OTRelabelCallback(rewarder))``
  imitates from observations only.
"""
