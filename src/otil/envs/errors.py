"""Errors of [`otil.envs`][otil.envs]."""


class EnvError(ValueError):
    """An environment id, observation kind or option that cannot be built; the message lists valid choices."""
