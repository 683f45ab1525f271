"""Policy-only experts (``otil export policy``): the same actions, demos and scores from a fraction of the file."""

import json
import os

import numpy as np
import pytest

from otil.agents import DQN, SAC, DQNConfig, DrQv2, DrQv2Config, SACConfig
from otil.cli import main
from otil.data import load_demos
from otil.train import checkpoint as ckpt
from otil.train.policy import load_agent_state, policy_state

AGENTS = {
    "sac": (lambda seed: SAC(obs_dim=5, action_dim=2, config=SACConfig(hidden_dim=32), seed=seed), (5,)),
    "ddpg": (lambda seed: DrQv2(obs_shape=(5,), action_dim=2, config=DrQv2Config(hidden_dim=32, feature_dim=8),
                                seed=seed), (5,)),
    "drqv2": (lambda seed: DrQv2(obs_shape=(9, 84, 84), action_dim=2, config=DrQv2Config(
        hidden_dim=32, feature_dim=8, encoder_channels=8), seed=seed), (9, 84, 84)),
    "dqn": (lambda seed: DQN(obs_shape=(4, 84, 84), num_actions=6, config=DQNConfig(hidden_dim=32, eval_eps=0.3),
                             action_repeat=4, seed=seed), (4, 84, 84)),
}


def _actions(agent, obs):
    return np.stack([np.asarray(agent.act(o, 10**9, eval_mode=True)) for o in obs])


@pytest.mark.parametrize("kind", AGENTS)
def test_a_policy_only_state_acts_as_the_full_agent(kind, tmp_path):
    make, shape = AGENTS[kind]
    rng = np.random.default_rng(0)
    obs = (rng.integers(0, 256, (16, *shape), dtype=np.uint8) if len(shape) == 3
           else rng.standard_normal((16, *shape)).astype(np.float32))
    trained, fresh = make(0), make(1)
    state = trained.state_dict()
    policy = policy_state(trained, state)
    assert policy["policy_only"] and set(policy) == {"policy_only", "config", "rng", *trained.POLICY}
    assert not any(k in policy for k in ("critic", "critic_target", "q_target", "opt", "actor_opt"))
    ckpt.save_atomic(policy, str(tmp_path / "agent.pt"))  # read back as files are: weights_only
    expected = _actions(trained, obs)  # DQN's evaluation epsilon draws from the rng: draw after saving it
    assert not np.array_equal(_actions(make(1), obs), expected)  # another seed acts otherwise
    load_agent_state(fresh, ckpt.load(str(tmp_path / "agent.pt")))
    np.testing.assert_array_equal(_actions(fresh, obs), expected)


def test_a_policy_only_state_names_what_it_lacks():
    sac = AGENTS["sac"][0](0)
    with pytest.raises(ckpt.CheckpointError, match="policy-only agent.pt without actor"):
        load_agent_state(sac, {"policy_only": True, "rng": sac.rng.bit_generator.state, "q": {}})
    with pytest.raises(ckpt.CheckpointError, match="has no q: not a DQN agent.pt"):
        policy_state(AGENTS["dqn"][0](0), sac.state_dict())


FLAGS = ["--env", "dmc:cartpole_swingup", "--hidden-dim", "16", "--seed-frames", "500", "--batch-size", "32",
         "--backbone", "ddpg", "--eval-every", "1000", "--eval-episodes", "1", "--frames", "1000", "--no-progress"]


def test_export_policy_makes_an_expert_with_the_same_demos_and_score(tmp_path, capsys):
    run, expert = tmp_path / "run", tmp_path / "expert"
    assert main(["rl", *FLAGS, "--out", str(run)]) == 0
    assert main(["export", "policy", "--run", str(run), "--out", str(expert)]) == 0
    assert "acts the same" in capsys.readouterr().out
    assert sorted(os.listdir(expert)) == ["agent.pt", "config.json", "eval.csv", "summary.json"]
    assert os.path.getsize(expert / "agent.pt") < 0.5 * os.path.getsize(run / "agent.pt")
    assert json.loads((expert / "config.json").read_text()) == json.loads((run / "config.json").read_text())

    for src in (run, expert):
        assert main(["demos", "--expert", str(src), "--num", "2", "--out", str(tmp_path / f"{src.name}.npz"),
                     "--no-progress"]) == 0
    full, slim = load_demos(str(tmp_path / "run.npz")), load_demos(str(tmp_path / "expert.npz"))
    for i in range(2):
        np.testing.assert_array_equal(full.actions[i], slim.actions[i])
        np.testing.assert_array_equal(full.observations[i], slim.observations[i])
    capsys.readouterr()
    for src in (run, expert):
        assert main(["eval", "--run", str(src), "--episodes", "2"]) == 0
    scores = [line for line in capsys.readouterr().out.splitlines() if "true return" in line]
    assert len(scores) == 2 and scores[0] == scores[1]

    # an exported expert exports again (unchanged); nothing is replaced unless asked, never the run itself
    assert main(["export", "policy", "--run", str(expert), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "agent.pt").read_bytes() == (expert / "agent.pt").read_bytes()
    before = (expert / "agent.pt").read_bytes()
    assert main(["export", "policy", "--run", str(run), "--out", str(expert)]) == 2
    assert "already holds a run" in capsys.readouterr().err and (expert / "agent.pt").read_bytes() == before
    assert main(["export", "policy", "--run", str(run), "--out", str(run)]) == 2
    assert "is the run itself" in capsys.readouterr().err
    assert main(["export", "policy", "--run", str(run), "--out", str(expert), "--overwrite"]) == 0
    assert main(["rl", "--resume", str(expert), "--frames", "2000"]) == 2  # no critic, no replay: says so
    assert "cannot train further: train a new run with --out" in capsys.readouterr().err
    assert main(["export", "policy", "--run", str(run)]) == 2
    assert "otil export: error: --run RUN and --out DIR are required" in capsys.readouterr().err
