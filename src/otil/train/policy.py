"""Policy-only experts: a finished run reduced to what acting needs, for shipping and sharing.

An ``agent.pt`` holds everything training needs: for SAC the actor, both
critics, their targets, the temperature and three Adam states; for DQN the
Q-network, its target and Adam's two moments (4 copies of the weights: 27 MB
for the Nature network on Atari). Rolling demos out (``otil demos``) and
scoring (``otil eval``) use only the modules an agent names in its ``POLICY``
(SAC: the actor; DDPG / DrQ-v2: encoder and actor; DQN: the Q-network) and its
RNG (DQN's evaluation epsilon). `otil.train.saved.export_policy` writes a run directory
holding exactly those, in float32 as trained, so the exported expert acts
identically (same actions, same demos) at a fraction of the size.

A policy-only ``agent.pt`` is marked ``policy_only`` and cannot continue
training: the critic, targets and optimisers are not in it, and it has no
checkpoint (replay) either. `otil.train.saved.load_run` reads both kinds.
"""

from __future__ import annotations

from typing import Any

from otil.train import checkpoint as ckpt

AGENT = "agent.pt"
#: what an exported expert directory holds besides its agent.pt: settings, curve, summary
COPIED = ("config.json", "eval.csv", "summary.json")


def _missing(agent: Any, state: dict[str, Any]) -> list[str]:
    """What acting needs (``agent.POLICY`` and the RNG) that ``state`` lacks."""
    return [k for k in (*agent.POLICY, "rng") if k not in state]


def policy_state(agent: Any, state: dict[str, Any]) -> dict[str, Any]:
    """The policy-only part of ``state`` (an ``agent.state_dict()``) for ``agent``'s kind."""
    if missing := _missing(agent, state):
        raise ckpt.CheckpointError(f"this agent file has no {', '.join(missing)}: not a {type(agent).__name__} "
                                   "agent.pt")
    return {"policy_only": True, "config": state.get("config"), "rng": state["rng"],
            **{k: state[k] for k in agent.POLICY}}


def load_agent_state(agent: Any, state: dict[str, Any]) -> None:
    """Load an ``agent.pt``: a full state (``agent.load_state_dict``) or a policy-only one (its ``POLICY``)."""
    if not state.get("policy_only"):
        agent.load_state_dict(state)
        return
    if missing := _missing(agent, state):
        raise ckpt.CheckpointError(f"policy-only agent.pt without {', '.join(missing)}: not a "
                                   f"{type(agent).__name__} policy")
    for k in agent.POLICY:
        getattr(agent, k).load_state_dict(state[k])
    agent.rng.bit_generator.state = state["rng"]
