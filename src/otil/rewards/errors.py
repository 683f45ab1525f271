"""Errors raised by the rewarders."""


class RewarderInputError(ValueError):
    """A rewarder was given demonstrations, observations or options it cannot use.

    The message names the problem and, where there is a list of valid choices,
    lists them.
    """
