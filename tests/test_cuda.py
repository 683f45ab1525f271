"""The same code on CUDA: solvers, rewarders and imitation runs give CPU's results on the GPU.

Skipped on machines without CUDA (CI here). On a GPU machine ``benchmarks/gpu_check.sh``
runs this file first, then the pixel benchmark.
"""

import json

import numpy as np
import pytest
import torch

from otil import ot
from otil.data import load_demos
from otil.rewards import PRESETS, make_rewarder
from otil.train.imitate import METHODS, imitate
from otil.data.shipped import SHIPPED_DEMOS

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")

ENV = "dmc:cartpole_swingup"
TINY = {"hidden_dim": 32, "seed_frames": 1000, "batch_size": 32}


def _on_cuda(*tensors: torch.Tensor) -> bool:
    return all(t.device.type == "cuda" for t in tensors)


def _costs(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    X, Y = torch.randn(2, 30, 4, generator=g), torch.randn(2, 40, 4, generator=g)
    return torch.cdist(X, Y), torch.cdist(X, X), torch.cdist(Y, Y)


LINEAR = {"sinkhorn": lambda C: ot.sinkhorn(C, eps=0.05, return_info=True),
          "emd": lambda C: ot.emd(C, return_info=True), "greedy": lambda C: ot.greedy(C, return_info=True),
          "dtw": lambda C: ot.dtw(C, return_info=True), "soft_dtw": lambda C: ot.soft_dtw(C, gamma=0.1, return_info=True),
          "identity": lambda C: ot.identity(C, return_info=True)}
QUADRATIC = {"gw": lambda C1, C2: ot.gw(C1, C2, return_info=True), "gdtw": lambda C1, C2: ot.gdtw(C1, C2, return_info=True)}


@pytest.mark.parametrize("name", sorted(LINEAR) + sorted(QUADRATIC))
def test_every_solver_returns_cpu_plans_on_the_gpu(name):
    C, C1, C2 = _costs()
    if name in LINEAR:
        P_cpu, _ = LINEAR[name](C)
        P, info = LINEAR[name](C.cuda())
    else:
        P_cpu, _ = QUADRATIC[name](C1, C2)
        P, info = QUADRATIC[name](C1.cuda(), C2.cuda())
    assert _on_cuda(P, info.marginal_error, info.value)  # nothing comes back on the CPU
    np.testing.assert_allclose(P.cpu().numpy(), P_cpu.numpy(), atol=1e-5)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_rewards_the_same_on_the_gpu(preset):
    demos = load_demos(SHIPPED_DEMOS)
    agent = demos.observations[0][::2] + 0.1  # a perturbed, shorter trajectory
    cpu = make_rewarder(preset, demos.observations[1:], seed=0)(agent)
    gpu = make_rewarder(preset, demos.observations[1:], seed=0, device="cuda")(agent)
    assert gpu.dtype == np.float32 and np.isfinite(gpu).all()
    np.testing.assert_allclose(gpu, cpu, rtol=1e-3, atol=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_trains_on_the_gpu_from_states(tmp_path, method):
    s = imitate(out=str(tmp_path), method=method, env_id=ENV, demos=SHIPPED_DEMOS, frames=2000, eval_every=2000,
                eval_episodes=1, progress=False, device="cuda", agent_overrides=TINY)
    assert s["frames"] == 2000 and np.isfinite(s["final_eval_return"])
    assert json.loads((tmp_path / "config.json").read_text())["args"]["device"] == "cuda"


def test_otil_trains_on_the_gpu_from_pixels(tmp_path):
    s = imitate(out=str(tmp_path), method="otil", obs="pixels", env_id=ENV, demos=SHIPPED_DEMOS, frames=2000,
                eval_every=2000, eval_episodes=1, progress=False, action_repeat=8, device="cuda",
                agent_overrides=TINY, reward_overrides={"num_demos": 2})
    assert np.isfinite(s["final_eval_return"]) and s["episodes"] == 2


def test_otil_trains_on_the_gpu_on_atari(tmp_path):
    from otil.train.expert import make_demos
    from otil.train.run import rl

    expert = str(tmp_path / "expert")
    rl(env_id="atari:Breakout", out=expert, frames=1000, hidden_dim=16, seed_frames=500, eval_every=10_000,
       eval_episodes=1, progress=False, device="cuda", env_kwargs={"max_episode_frames": 2000})
    make_demos(expert=expert, out=str(tmp_path / "demos.npz"), num_demos=2, progress=False)
    s = imitate(env_id="atari:Breakout", demos=str(tmp_path / "demos.npz"), out=str(tmp_path / "run"), frames=2000,
                eval_every=10_000, eval_episodes=1, progress=False, device="cuda",
                agent_overrides={"hidden_dim": 16, "seed_frames": 1000}, env_kwargs={"max_episode_frames": 2000})
    assert s["frames"] == 2000
