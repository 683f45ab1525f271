"""Preprocessors f_phi (Section 3, "Preprocessor"; Section 3.1).

A preprocessor maps a trajectory ``(T, ...)`` of observations to embeddings
``(T, k)``. The rewarder passes expert demonstrations and agent rollouts through
the *same instance*, so both sides always live in the same space.

Life cycle, driven by [`otil.rewards.Rewarder`][otil.rewards.Rewarder]:

1. ``fit_demos(demos)`` once, when the rewarder is built;
2. per agent episode, ``observe(agent_obs)`` (rolling statistics), then
   ``transform`` of the agent trajectory and, when ``version`` changed, of
   the demos (expert embeddings are cached between versions);
3. ``sync(encoder)`` from the training loop, every P episodes, for the
   encoder-based preprocessors; ``adversarial_update`` for the discriminator;
   ``fit_play(next_obs, actions, ...)`` once, after the agent's seed phase, for motion_encoder.

Names (``PREPROCESSORS``): identity, expert_standardize (Eq. 2, PWIL),
agent_standardize (Eq. 9, OTIL from states), target_encoder (Eq. 10, OTIL from
pixels), encoder, random_encoder, tcn_encoder (an encoder pretrained on the
demos' frames, `otil.rewards.pretrain`), motion_encoder (an inverse-dynamics
embedding of what the last action moved, trained on the agent's own random play,
`otil.rewards.motion`), discriminator (SIL).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from otil.nn import MLP, ConvEncoder
from otil.ot import sinkhorn
from otil.rewards.costs import cosine
from otil.rewards.errors import RewarderInputError

_MIN_STD = 1e-6
_CHUNK = 512  # frames per encoder forward pass


def _as_float(x: np.ndarray | Tensor, device: torch.device) -> Tensor:
    """float32 on ``device``: integers, and float64 arrays from plain numpy code, are converted."""
    t = torch.as_tensor(x, device=device)
    return t if t.dtype == torch.float32 else t.float()


def _std_floor(std: Tensor) -> Tensor:
    """Constant dimensions get scale 1 (as scikit-learn's StandardScaler), never 0."""
    return torch.where(std < _MIN_STD, torch.ones_like(std), std)


class Preprocessor:
    """Base class: the identity map on state vectors."""

    name = "identity"
    pixels_ok = False
    #: the map never changes between agent episodes unless ``version`` moves
    always_recompute = False

    def __init__(self, *, device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.version = 0

    def check_obs(self, obs_shape: tuple[int, ...], what: str) -> None:
        if len(obs_shape) != 1 and not self.pixels_ok:
            raise RewarderInputError(
                f"preprocessor {self.name!r} works on state vectors, but {what} has per-step shape "
                f"{obs_shape} (pixels?); for pixels use target_encoder, encoder, random_encoder or discriminator"
            )

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        """Called once with the demonstrations."""

    def observe(self, agent_obs: np.ndarray) -> None:
        """Called with each agent trajectory, before it is transformed."""

    def transform(self, x: np.ndarray | Tensor) -> Tensor:
        """Embed a trajectory ``(T, ...)`` -> ``(T, k)`` float tensor."""
        return _as_float(x, self.device).reshape(len(x), -1)

    def sync(self, encoder: nn.Module) -> None:
        """Receive the agent's encoder (encoder-based preprocessors only)."""

    def adversarial_update(self, agent_obs: np.ndarray, demos: list[np.ndarray]) -> dict[str, float]:
        """One training step of the preprocessor's own networks (discriminator only)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {"version": self.version}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version = int(state["version"])


class ExpertStandardize(Preprocessor):
    """Eq. (2) with fixed statistics of the expert demonstrations (PWIL).

    m and sigma are the per-dimension mean and standard deviation over the
    concatenation of all demonstrations, computed once.
    """

    name = "expert_standardize"

    def __init__(self, *, device: str | torch.device = "cpu") -> None:
        super().__init__(device=device)
        self.mean: Tensor | None = None
        self.std: Tensor | None = None

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        X = torch.cat([_as_float(d, self.device) for d in demos])
        self.mean, self.std = X.mean(0), _std_floor(X.std(0, unbiased=False))
        self.version += 1

    def transform(self, x: np.ndarray | Tensor) -> Tensor:
        assert self.mean is not None and self.std is not None, "fit_demos first"
        t = _as_float(x, self.device)
        if t.shape[-1] != self.mean.shape[0]:
            raise RewarderInputError(
                f"{self.name}: trajectory has dimension {t.shape[-1]} but the demos have "
                f"{self.mean.shape[0]}; standardisation needs one space (use preprocessor='identity' "
                "for cross-domain Gromov solvers)"
            )
        return (t - self.mean) / self.std

    def state_dict(self) -> dict[str, Any]:
        return {"version": self.version, "mean": self.mean, "std": self.std}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version, self.mean, self.std = int(state["version"]), state["mean"], state["std"]


class AgentStandardize(ExpertStandardize):
    """Eq. (9): rolling statistics of the current agent trajectory (OTIL, states).

    Every ``update_every`` (P) agent episodes, m and sigma are recomputed from
    that episode's observations; expert and agent are both scaled by them. The
    min and max of sigma at each refresh are kept in ``std_history`` (Figure 2).
    """

    name = "agent_standardize"

    def __init__(self, *, update_every: int = 1, device: str | torch.device = "cpu") -> None:
        super().__init__(device=device)
        if update_every < 1:
            raise RewarderInputError(f"update_every must be >= 1, got {update_every}")
        self.update_every = update_every
        self.episodes = 0
        self.std_history: list[tuple[int, float, float]] = []

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        self.dim = int(np.asarray(demos[0]).shape[-1])

    def observe(self, agent_obs: np.ndarray) -> None:
        if self.episodes % self.update_every == 0 or self.mean is None:
            X = _as_float(agent_obs, self.device)
            if X.shape[-1] != self.dim:
                raise RewarderInputError(
                    f"{self.name}: agent observations have dimension {X.shape[-1]} but the demos have {self.dim}"
                )
            std = X.std(0, unbiased=False)
            self.std_history.append((self.episodes, float(std.min()), float(std.max())))
            self.mean, self.std = X.mean(0), _std_floor(std)
            self.version += 1
        self.episodes += 1

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "episodes": self.episodes, "std_history": list(self.std_history)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.episodes = int(state["episodes"])
        self.std_history = list(state["std_history"])


class EncoderPreprocessor(Preprocessor):
    """Embeddings by a torch module h: f(o) = h(o), for pixels (or states).

    Modes:
      - ``target_encoder``: Eq. (10), a slow copy h_theta_bar of the agent's
        encoder, refreshed by ``sync(agent.encoder)`` (the loop calls it every
        P episodes). Expert embeddings are cached until the next sync.
      - ``encoder``: the agent's live encoder itself (no target network), so
        expert embeddings are recomputed for every episode.
      - ``random_encoder``: a randomly initialised copy, frozen forever.
    """

    pixels_ok = True
    chunk = _CHUNK  # frames per forward pass

    def __init__(self, *, mode: str, encoder: nn.Module | None = None, seed: int = 0, device: str | torch.device = "cpu") -> None:
        super().__init__(device=device)
        self.name = mode
        self.seed = seed
        self.always_recompute = mode == "encoder"
        self.net: nn.Module | None = None
        if encoder is not None:
            self.sync(encoder)

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        if self.net is None and self.name == "random_encoder":
            shape = tuple(np.asarray(demos[0]).shape[1:])
            with torch.random.fork_rng():
                torch.manual_seed(self.seed)
                if len(shape) == 3:
                    net: nn.Module = ConvEncoder(obs_shape=shape)  # type: ignore[arg-type]
                else:
                    net = MLP(in_dim=int(np.prod(shape)), out_dim=50)
            self.net = net.to(self.device)
            self.version += 1

    def sync(self, encoder: nn.Module) -> None:
        if self.name == "encoder":
            self.net = encoder
        elif self.name == "target_encoder":
            if self.net is None:
                self.net = copy.deepcopy(encoder).to(self.device)
            else:
                self.net.load_state_dict(encoder.state_dict())
        elif self.net is None:  # random_encoder: the architecture, re-initialised once
            net = copy.deepcopy(encoder).to(self.device)
            with torch.random.fork_rng():
                torch.manual_seed(self.seed)
                for m in net.modules():
                    if hasattr(m, "reset_parameters"):
                        m.reset_parameters()
            self.net = net
        else:
            return
        self.version += 1

    @torch.no_grad()
    def transform(self, x: np.ndarray | Tensor) -> Tensor:
        if self.net is None:
            raise RewarderInputError(
                f"preprocessor {self.name!r} has no encoder yet: pass encoder=... to make_rewarder "
                "or call rewarder.sync(agent.encoder) before the first episode"
            )
        param = next(iter(self.net.parameters()), None)  # a fixed transform (pooling) may have none
        dev = self.device if param is None else param.device
        t = torch.as_tensor(x)
        out = [self.net(t[i : i + self.chunk].to(dev)).flatten(1).float() for i in range(0, len(t), self.chunk)]
        return torch.cat(out).to(self.device)

    def state_dict(self) -> dict[str, Any]:
        net = None if (self.net is None or self.name == "encoder") else self.net.state_dict()
        return {"version": self.version, "net": net}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version = int(state["version"])
        if state["net"] is not None and self.net is not None:
            self.net.load_state_dict(state["net"])


class TCNPreprocessor(EncoderPreprocessor):
    """``tcn_encoder``: an encoder trained on the demos' frames when the rewarder is built, by single-view
    time-contrastive learning (`otil.rewards.pretrain`), then frozen: the embedding means something from
    the first agent episode, before the agent's own encoder has learned anything."""

    def __init__(self, *, seed: int = 0, device: str | torch.device = "cpu", steps: int = 400,
                 arch: str = "drqv2") -> None:
        super().__init__(mode="random_encoder", seed=seed, device=device)
        self.name, self.steps, self.arch = "tcn_encoder", steps, arch
        self.pretrain_info: dict[str, Any] = {}

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        if self.net is None:
            from otil.rewards.pretrain import describe, train_tcn

            net, losses = train_tcn([np.asarray(d) for d in demos], steps=self.steps, seed=self.seed, arch=self.arch)
            self.net, self.pretrain_info = net.to(self.device), describe(losses)
            self.version += 1

    def sync(self, encoder: nn.Module) -> None:
        return  # its own encoder, fixed: the agent's is not used

    def state_dict(self) -> dict[str, Any]:
        return {"version": self.version, "net": None if self.net is None else self.net.state_dict(),
                "pretrain": dict(self.pretrain_info)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.pretrain_info = dict(state.get("pretrain") or {})


#: the motion_encoder's network in a state dict: convolutions max-pooled over the image (`otil.rewards.motion`)
MOTION_ARCH = "conv_maxpool"


class MotionPreprocessor(EncoderPreprocessor):
    """``motion_encoder``: an inverse-dynamics embedding of what the last action moved (`otil.rewards.motion`),
    trained on the agent's own seed-phase play by `fit_play` (the training loop calls it once, before the
    agent's first update, and relabels the episodes already stored), then frozen."""

    #: its activations at 128 frames (16 x 42 x 42 floats each) stay in cache: measured, one Freeway episode
    #: in 0.33 s at 128 frames a pass against 1.1 s at 512 (channels-last, one thread, 2-core AMD EPYC)
    chunk = 128

    def __init__(self, *, seed: int = 0, device: str | torch.device = "cpu", steps: int = 2000) -> None:
        super().__init__(mode="random_encoder", seed=seed, device=device)
        self.name, self.steps = "motion_encoder", steps
        self.fit_info: dict[str, Any] = {}

    @property
    def fitted(self) -> bool:
        return self.net is not None

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        if any(np.asarray(d).ndim != 4 for d in demos):
            raise RewarderInputError("motion_encoder embeds pixel observations: every demo must be frames shaped "
                                     "(T, C, H, W)")

    def fit_play(self, next_obs: np.ndarray, actions: np.ndarray, *, frame_channels: int, discrete: bool,
                 num_actions: int | None = None) -> dict[str, Any]:
        """Train the embedding on the agent's transitions: o_t (``next_obs``) and the action a_{t-1} before it."""
        from otil.rewards.motion import train_motion

        net, info = train_motion(next_obs, actions, frame_channels=frame_channels, discrete=discrete,
                                 num_actions=num_actions, steps=self.steps, seed=self.seed)
        self.net, self.fit_info = net.to(self.device), {**info, "frame_channels": frame_channels}
        self.version += 1
        return dict(self.fit_info)

    def transform(self, x: np.ndarray | Tensor) -> Tensor:
        if self.net is None:
            raise RewarderInputError("motion_encoder has not been trained yet: it learns from the agent's own play, "
                                     "so call rewarder.fit_play(next_obs, actions, frame_channels=..., discrete=...) "
                                     "first (otil train does, at the end of the seed phase)")
        return super().transform(x)

    def sync(self, encoder: nn.Module) -> None:
        return  # its own encoder, fixed: the agent's is not used

    def state_dict(self) -> dict[str, Any]:
        net = None if self.net is None else self.net.state_dict()
        shape = None if self.net is None else list(self.net.frame_shape)  # type: ignore[union-attr]
        return {"version": self.version, "net": net, "frame_shape": shape, "fit": dict(self.fit_info),
                "arch": MOTION_ARCH}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        from otil.rewards.motion import MotionEncoder

        if state.get("net") is not None and state.get("arch") != MOTION_ARCH:
            raise RewarderInputError("this checkpoint's motion_encoder is the MLP of otil before 2026-12-24, which "
                                     "this version no longer builds (it rewarded Atari's actions the wrong way, "
                                     "docs/benchmarks/atari.md); train that run again")
        if state.get("net") is not None:
            net = MotionEncoder(frame_shape=tuple(state["frame_shape"]))  # type: ignore[arg-type]
            net.load_state_dict(state["net"])
            self.net = net.eval().requires_grad_(False).to(self.device)
        else:
            self.net = None
        self.version = int(state["version"])
        self.fit_info = dict(state.get("fit") or {})


class Discriminator(Preprocessor):
    """SIL's adversarially trained features (Papagiannis & Li 2020).

    A critic f_phi is trained to *maximise* the entropic OT cost between agent
    and expert embeddings, W_eps(f_phi(o^a), f_phi(o^e)) with the cosine cost,
    so that the reward's features separate agent from expert. By the envelope
    theorem the gradient is that of <C_phi, P*> with the plan P* held fixed.
    States use an MLP, pixels DrQ-v2's conv encoder plus a linear head.
    """

    name = "discriminator"
    pixels_ok = True

    def __init__(
        self,
        *,
        feature_dim: int = 50,
        hidden: int = 256,
        lr: float = 1e-4,
        eps: float = 0.01,
        net: nn.Module | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device)
        self.feature_dim, self.hidden, self.lr, self.eps, self.seed = feature_dim, hidden, lr, eps, seed
        self.net = net.to(self.device) if net is not None else None
        self.opt: torch.optim.Optimizer | None = None

    def fit_demos(self, demos: list[np.ndarray]) -> None:
        if self.net is None:
            shape = tuple(np.asarray(demos[0]).shape[1:])
            with torch.random.fork_rng():
                torch.manual_seed(self.seed)
                if len(shape) == 3:
                    enc = ConvEncoder(obs_shape=shape)  # type: ignore[arg-type]
                    net: nn.Module = nn.Sequential(enc, nn.Linear(enc.repr_dim, self.feature_dim))
                else:
                    net = MLP(in_dim=int(np.prod(shape)), out_dim=self.feature_dim, hidden=self.hidden)
            self.net = net.to(self.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        self.version += 1

    def _embed(self, x: np.ndarray | Tensor) -> Tensor:
        assert self.net is not None
        t = torch.as_tensor(x, device=self.device)
        t = t.float() if len(t.shape) == 2 else t
        return self.net(t).flatten(1)

    @torch.no_grad()
    def transform(self, x: np.ndarray | Tensor) -> Tensor:
        return torch.cat([self._embed(torch.as_tensor(x)[i : i + _CHUNK]) for i in range(0, len(x), _CHUNK)])

    def adversarial_update(self, agent_obs: np.ndarray, demos: list[np.ndarray]) -> dict[str, float]:
        assert self.net is not None and self.opt is not None
        fa = self._embed(agent_obs)
        losses = []
        for demo in demos:
            C = cosine(fa, self._embed(demo))
            P = sinkhorn(C.detach(), eps=self.eps)
            losses.append((C * P).sum())
        ot_cost = torch.stack(losses).mean()
        self.opt.zero_grad(set_to_none=True)
        (-ot_cost).backward()
        self.opt.step()
        self.version += 1
        return {"discriminator_ot_cost": float(ot_cost.detach())}

    def state_dict(self) -> dict[str, Any]:
        assert self.net is not None and self.opt is not None
        return {"version": self.version, "net": self.net.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        assert self.net is not None and self.opt is not None
        self.version = int(state["version"])
        self.net.load_state_dict(state["net"])
        self.opt.load_state_dict(state["opt"])


PREPROCESSORS = (
    "identity",
    "expert_standardize",
    "agent_standardize",
    "discriminator",
    "target_encoder",
    "encoder",
    "random_encoder",
    "tcn_encoder",
    "motion_encoder",
)


def make_preprocessor(
    name: str,
    *,
    encoder: nn.Module | None = None,
    update_every: int = 1,
    seed: int = 0,
    device: str | torch.device = "cpu",
    tcn_arch: str = "drqv2",
) -> Preprocessor:
    """Build a preprocessor by its name in ``PREPROCESSORS`` (``tcn_arch``: `TCNPreprocessor`'s network)."""
    if name == "identity":
        return Preprocessor(device=device)
    if name == "expert_standardize":
        return ExpertStandardize(device=device)
    if name == "agent_standardize":
        return AgentStandardize(update_every=update_every, device=device)
    if name in ("target_encoder", "encoder", "random_encoder"):
        return EncoderPreprocessor(mode=name, encoder=encoder, seed=seed, device=device)
    if name == "tcn_encoder":
        return TCNPreprocessor(seed=seed, device=device, arch=tcn_arch)
    if name == "motion_encoder":
        return MotionPreprocessor(seed=seed, device=device)
    if name == "discriminator":
        return Discriminator(net=encoder, seed=seed, device=device)
    raise RewarderInputError(f"unknown preprocessor {name!r}; valid: {', '.join(PREPROCESSORS)}")
