"""Every choice of Table 1 as one frozen record, and the names of each choice's options.

`RewarderConfig` is what [`otil.rewards.make_rewarder`][otil.rewards.make_rewarder] resolves a
preset and its overrides into, what a checkpoint stores, and what
[`otil.rewards.Rewarder`][otil.rewards.Rewarder] runs.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

SOLVERS = ("sinkhorn", "sinkhorn_log", "emd", "greedy", "gw", "gdtw", "soft_dtw", "dtw", "identity", "nearest", "orca")
LINEAR_SOLVERS = ("sinkhorn", "sinkhorn_log", "emd", "greedy", "soft_dtw", "dtw", "identity", "nearest")
#: solvers that take a plan mask (mask="band")
MASK_SOLVERS = ("sinkhorn", "sinkhorn_log", "nearest")
#: which pairs of steps a plan may use: all, or a band around the (proportional) diagonal
MASKS = ("none", "band")
GROMOV_SOLVERS = ("gw", "gdtw")
#: alignments that are not unit-mass couplings (their pseudo-rewards are divided by T for the same scale)
PATH_SOLVERS = ("soft_dtw", "dtw", "gdtw")
#: what pixels are embedded with by the encoder-based preprocessors (see RewarderConfig.embedding)
EMBEDDINGS = ("conv", "trunk", "contrast")
#: the conv network ``tcn_encoder`` trains (see RewarderConfig.tcn_arch)
TCN_ARCHS = ("drqv2", "nature")
#: what Sinkhorn's eps is relative to: absolute (as POT's reg), or relative (times the largest cost of the batch)
EPS_MODES = ("absolute", "relative")


@dataclass(frozen=True)
class RewarderConfig:
    """Every choice of Table 1, resolved. Build one with [`otil.rewards.make_rewarder`][otil.rewards.make_rewarder]."""

    preset: str
    """the preset the config started from (otil, pwil, sil, gwil, gdtw)"""
    preprocessor: str
    """f_phi: identity, expert_standardize, agent_standardize, discriminator, target_encoder, encoder, random_encoder,
    tcn_encoder, motion_encoder"""
    cost: str
    """ground cost: cosine (Eq. 8), euclidean, sqeuclidean"""
    solver: str
    """alignment: sinkhorn, sinkhorn_log (TemporalOT's fixed-count log-domain Sinkhorn), emd, greedy, gw, gdtw,
    soft_dtw, dtw, identity, nearest (Min-Distance), orca"""
    squash: str
    """s(x): linear (alpha x) or exp (alpha exp(sigma x), sigma = beta T / sqrt(d))"""
    aggregate: str
    """over demos: mean (Eq. 7), argmax, topk (Eq. 12), concat (PWIL)"""
    top_k: int
    """K of the top-K aggregate"""
    scale: float
    """alpha, the reward scale (Table 2: 10 DMC states, 200 DMC pixels, 1000 Atari)"""
    beta: float
    """beta of the exp squashing (PWIL: 5)"""
    eps: float | None
    """entropic regularisation (sinkhorn; gw when set), soft-DTW temperature, or ORCA's tau; None: solver default"""
    num_demos: int | None = None
    """use only the first num_demos demonstrations (GWIL, GDTW-IL: 1); None: all"""
    update_every: int = 1
    """P: agent_standardize refresh period, and target-encoder sync period for the loop, in episodes"""
    subsample: int | None = None
    """keep every subsample-th demo step: concat aggregate (None: N, about one trajectory's length); other
    aggregates subsample each demo when set (None: every step), after the preprocessor's statistics"""
    max_iter: int | None = None
    """solver iteration cap; None: solver default"""
    tol: float | None = None
    """solver tolerance (sinkhorn: marginal error; sinkhorn_log: the column marginal's L2 error, checked every
    10th iteration); None: solver default"""
    embedding: str = "conv"
    """what the encoder-based preprocessors embed pixels with: conv (the RL encoder's conv features, 39,200-d
    at 84 x 84) or trunk (encoder then the actor's trunk, Linear-LayerNorm-Tanh to Table 2's feature dim 50, as
    ROT embeds); agents without an actor trunk (DQN) use conv; or contrast (encoder then the compressor of the
    agent's temporal-contrast head, ATC's 128-d latent: a DrQ-v2 trained with ``temporal_contrast_weight`` > 0)"""
    sync_steps: int = 0
    """target-encoder sync period in agent steps (checked at episode ends; ROT: 10,000); 0: every
    update_every (P) episodes, Eq. (10)"""
    eps_mode: str = "absolute"
    """sinkhorn's eps: absolute (POT's reg; the paper's 0.01 on the cosine cost, which lies in [0, 2]) or
    relative (eps times the largest cost of the episode's batch, for unbounded costs such as euclidean)"""
    mask: str = "none"
    """which (agent step, demo step) pairs the plan may use: none (all) or band (|i/n - j/m| within mask_width
    steps, TemporalOT's Eq. (6) mask, Fu et al. 2024; Segment-Matching's segment); sinkhorn, sinkhorn_log and
    nearest"""
    mask_width: int = 10
    """k, the band's half-width in steps (TemporalOT's main.py runs mask_k 10; 2 is only its class default)"""
    context: int = 1
    """the context cost (TemporalOT, Eq. (5)): the cost averaged over this many forward-shifted copies,
    C_ij = (1/K) sum_{l<K} c(x_{i+l}, e_{j+l}) (indices clipped at each trajectory's end); 1: the plain cost"""
    tau_a: float | None = None
    """unbalanced sinkhorn: KL penalty on the agent's marginal (None: a hard constraint)"""
    tau_b: float | None = None
    """unbalanced sinkhorn: KL penalty on the demos' marginal (None: a hard constraint)"""
    reward_norm: str = "none"
    """reward magnitude: none (the paper), per_step (times T), auto (ROT's scale from the first episode), running
    (divided by the running std); see otil.rewards.normalize"""
    omega: float | None = None
    """sinkhorn's over-relaxation factor in [1, 2) (1: plain Sinkhorn); None: the solver's default, 1.7"""
    subsample_offset: str = "first"
    """concat aggregate: each demo's subsampling starts at its first step (the paper) or at a random offset
    (the official PWIL code)"""
    tcn_arch: str = "drqv2"
    """the conv network ``tcn_encoder`` trains on the demos: drqv2 (DrQ-v2's four 3x3 convolutions, 32
    channels: DMC pixels) or nature (the Nature DQN's three convolutions, the Atari default: about 5x fewer
    multiply-adds per 84 x 84 frame, so that the rewarder stays cheap on episodes of thousands of steps)"""
    warm_start: bool = False
    """sinkhorn: start each demo's solve from its column potentials of the rewarder's previous solve (the plan
    is the same to within ``tol``, in about 3x fewer iterations on Freeway's 2,000-step episodes; the Atari
    default); False (DMC: on states it measured 0.56-1.38x; pixels not measured): every call starts from two
    c-transforms, so that its rewards depend on its episode only"""
    overrides: tuple[str, ...] = field(default=())
    """names set explicitly by the caller (for error messages and logs)"""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: each field's default: a checkpoint saved before a field existed loads with it
CONFIG_DEFAULTS = {f.name: f.default for f in fields(RewarderConfig) if f.default is not MISSING}
