"""The slow tier: imitation raises the true return (``make test-all``; about 40 minutes on 2 cores).

Each test trains from the shipped demos with a fixed seed, at one thread, and asserts a true return far
above a random policy's (cartpole_swingup about 110 at action repeat 8 over 1000 frames, walker_walk about
45) and far below what the run measured, so that it does not flake. Budgets and margins come from the
runs in docs/benchmarks.md:

- OTIL, the quickstart's configuration (SAC hidden 256, lr 1e-3, repeat 8, 100k frames): 851 +- 11 over
  3 seeds, 98% of the expert in the quickstart of 2026-12-15. Asserted: >= 600.
- PWIL and DAC on walker_walk, DDPG (hidden 256, lr 3e-4, 4000 seed frames; noise in agent steps): PWIL
  reached 357-595 at 100k frames over 3 seeds (noise in frames), DAC 406 at 200k (seed 0, 2026-12-17;
  32 at 100k, so DAC gets 200k). Asserted: >= 300, above a walker that only stands (about 167 under the
  walk reward) and below every learner measured (357-595).
- SIL, the quickstart's configuration: 484 +- 530 over 3 seeds (1 of 3 at the goal); seed 0 of the
  screen of 2026-12-17 (lr 3e-4) ended at 390. Asserted: >= 220, twice random.
GWIL and GDTW are not here: no benchmark shows them learning these tasks (both stay at 0-1 on
cartpole_swingup in the screen of 2026-12-17, as the paper's single-demo Gromov baselines are weak), so
a test could only assert what they do not do.
"""

import os

import pytest
import torch

from otil.train.imitate import imitate
from otil.quickstart import QUICKSTART_ACTION_REPEAT, QUICKSTART_AGENT, SHIPPED_DEMOS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3600)]

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
WALKER = os.path.join(ROOT, "data", "demos", "walker_walk_sac765.npz")  # the set the margins were measured on
DDPG = {"hidden_dim": 256, "lr": 3e-4, "seed_frames": 4000}


@pytest.fixture(autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _train(tmp_path, **kw):
    s = imitate(out=str(tmp_path), progress=False, eval_episodes=5, seed=0, **kw)
    return s["final_eval_return"]


@pytest.mark.parametrize("method, floor", [("otil", 600.0), ("sil", 220.0)])
def test_cartpole_from_states_learns_far_above_random(tmp_path, method, floor):
    ret = _train(tmp_path, env_id="dmc:cartpole_swingup", demos=SHIPPED_DEMOS, method=method, frames=100_000,
                 eval_every=50_000, action_repeat=QUICKSTART_ACTION_REPEAT, agent_overrides=dict(QUICKSTART_AGENT))
    assert ret >= floor, ret


@pytest.mark.parametrize("method, frames", [("pwil", 100_000), ("dac", 200_000)])
def test_walker_on_ddpg_moves_off_random_play(tmp_path, method, frames):
    ret = _train(tmp_path, env_id="dmc:walker_walk", demos=WALKER, method=method, frames=frames,
                 eval_every=frames // 2, backbone="ddpg", agent_overrides=dict(DDPG))
    assert ret >= 300.0, ret  # standing still earns about 167
