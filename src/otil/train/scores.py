"""Normalised scores: where a return lies between a random policy's and the expert's.

    score(R) = (R - R_random) / (R_expert - R_random)

0 is random play, 1 the expert. The plain ratio R / R_expert that otil used
before misreads every task whose returns can be negative (on ``gym:Pendulum-v1``
a worse-than-expert agent scored 141%). ``R_random`` is the mean return of a
uniformly random policy: recorded in a demo set's meta by ``otil demos``, or
measured once when a run starts (:func:`random_return`) and kept in the run's
``config.json`` (``demos.random_return``). Where the expert is not clearly
better than random (``R_expert - R_random`` below 1e-6 of the returns' scale)
the score is undefined: None, and no percentage is printed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from otil.envs import make


def normalized_score(ret: float | np.ndarray, expert: float | None, random: float | None) -> Any:
    """``(ret - random) / (expert - random)``; None when there is no expert or it does not beat random play.

    ``random=None`` (runs from before random returns were recorded) counts as 0: the old ratio.
    """
    if expert is None:
        return None
    base = 0.0 if random is None else float(random)
    span = float(expert) - base
    if not span > 1e-6 * max(abs(float(expert)), abs(base), 1.0):
        return None
    return (np.asarray(ret, dtype=float) - base) / span if isinstance(ret, np.ndarray) else (float(ret) - base) / span


def random_return(env_id: str, *, episodes: int = 5, seed: int = 0, env_kwargs: dict[str, Any] | None = None,
                  obs: str = "states") -> float:
    """Mean true return of uniformly random actions over ``episodes`` episodes (a separate environment).

    DMC and gym environments are stepped from states (the return does not depend on what is observed, and
    rendering is slow); Atari from its frames.
    """
    kind = "pixels" if env_id.startswith("atari:") else obs if env_id.startswith("gym:") else "states"
    env = make(env_id, obs=kind, seed=seed, **(env_kwargs or {}))
    space = env.action_space
    space.seed(seed)
    returns = []
    for i in range(episodes):
        env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            _, r, term, trunc, _ = env.step(space.sample())
            total += float(r)
            done = term or trunc
        returns.append(total)
    close = getattr(env, "close", None)
    if close is not None:
        close()
    return float(np.mean(returns))


def percent(score: float | None) -> str:
    """``score`` as a percentage for a message, or a note that it is undefined."""
    return "no normalised score (the expert is not above random play)" if score is None else f"{100 * score:.0f}%"
