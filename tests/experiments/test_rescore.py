"""otil rescore: episodes out of a saved replay, the run's own rewarder reproducing its logs, rank correlations."""

import json
import os
import shutil

import numpy as np
import pytest

from otil.cli import main
from otil.data.replay import ReplayBuffer
from otil.experiments import sweep as sw
from otil.experiments.rescore import RescoreError, Variant, parse_variant, replay_episodes, rescore
from otil.train.imitate import imitate
from otil.data.shipped import SHIPPED_DEMOS


def test_replay_episodes_are_the_intact_last_episodes_in_order():
    buf = ReplayBuffer(capacity=25, obs_shape=(2,), action_shape=(1,))
    lengths, record = [7, 5, 9, 6, 4], []
    for e, T in enumerate(lengths):
        nxt = np.stack([np.full(T, e), np.arange(T)], 1).astype(np.float32)
        record.append(nxt)
        buf.add_episode(obs=nxt - 1, action=np.zeros((T, 1)), reward=np.zeros(T), next_obs=nxt, terminated=False)
        got = replay_episodes(buf.state_dict(), lengths[: e + 1])
        # what fits: the newest episodes whose every transition is still stored
        keep, total = [], 0
        for i in range(e, -1, -1):
            total += lengths[i]
            if total > 25:
                break
            keep.insert(0, i)
        assert [int(g[0, 0]) for g in got] == keep
        for g, i in zip(got, keep):
            np.testing.assert_array_equal(g, record[i])
    assert buf.pos != 0 and len(buf) == 25  # the ring wrapped: episode 1 lost its start and is left out


def test_parse_variant():
    v = parse_variant("euclid=otil,cost=euclidean,top_k=2,eps=0.1")
    assert v == Variant(label="euclid", preset="otil", overrides={"cost": "euclidean", "top_k": 2, "eps": 0.1})
    assert parse_variant("pwil") == Variant(label="pwil", preset="pwil")
    with pytest.raises(RescoreError, match="unknown preset 'ot'.*valid: otil"):
        parse_variant("ot,cost=cosine")
    with pytest.raises(RescoreError, match="'colour=red' is not key=value with key one of preprocessor"):
        parse_variant("otil,colour=red")
    with pytest.raises(RescoreError, match=r"'auto scale=otil' is not key=value .*\(a LABEL may not contain ','\)"):
        parse_variant("otil, auto scale=otil,reward_norm=auto")
    with pytest.raises(RescoreError, match="top_k must be a int, got 'three'"):
        parse_variant("otil,top_k=three")


@pytest.fixture(scope="module")
def otil_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rescore") / "otil")
    imitate(env_id="dmc:cartpole_swingup", demos=SHIPPED_DEMOS, out=out, method="otil", frames=4000, eval_every=4000,
            eval_episodes=1, progress=False, agent_overrides={"hidden_dim": 32, "seed_frames": 1000, "batch_size": 64})
    return out


def _ranks(x):
    return np.argsort(np.argsort(x)).astype(float)


def test_the_runs_own_rewarder_reproduces_the_logged_imitation_returns(otil_run):
    res = rescore(otil_run, frames="0:4000", progress=False,
                  variants=[parse_variant("own=otil"), parse_variant("euclid=otil,cost=euclidean,preprocessor=expert_standardize,eps=0.1")])
    logged, own, euclid = res["rows"]
    assert res["episodes"] == 4 and res["frames"] == (1000, 4000)
    np.testing.assert_allclose(own["returns"], logged["returns"], rtol=1e-4)  # agent statistics at P = 1: per episode
    assert not np.allclose(euclid["returns"], logged["returns"], rtol=1e-2)
    for row in res["rows"]:  # Spearman = Pearson correlation of the ranks (no ties here)
        assert row["spearman"] == pytest.approx(np.corrcoef(_ranks(row["returns"]), _ranks(res["true"]))[0, 1])
    # default: the run's own rewarder; and the default window (the last third: 1 episode) is too short
    assert rescore(otil_run, frames=(1000, None), progress=False)["rows"][1]["label"] == "otil (the run's)"
    with pytest.raises(RescoreError, match="holds 1 stored episode.*need at least 3.*frames 1000-4000"):
        rescore(otil_run, progress=False)
    with pytest.raises(RescoreError, match="frames window must be START:END"):
        rescore(otil_run, frames="3000", progress=False)


def test_rescore_cli_prints_the_table_and_draws_the_scatter(otil_run, tmp_path, capsys):
    png = str(tmp_path / "r.png")
    assert main(["rescore", "--run", otil_run, "--frames", "0:4000", "--variant", "pwil", "--plot", png, "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "| logged | as trained |" in out and "| pwil | pwil |" in out and "4 episodes ending at frames 1000-4000" in out
    assert os.path.getsize(png) > 10_000


@pytest.mark.parametrize("variant, message", [
    ("sil", "needs a trained discriminator; only the run.s own sil"),
    ("dac", "needs a trained DAC discriminator"),
    ("otil,preprocessor=target_encoder", "'target_encoder' does not fit a states run; pixel runs take"),
    ("otil,cost=manhattan", "unknown cost 'manhattan'; valid: cosine"),
])
def test_variants_that_cannot_be_rescored(otil_run, variant, message):
    with pytest.raises(RescoreError, match=message):
        rescore(otil_run, variants=[parse_variant(variant)], progress=False)


def test_runs_that_cannot_be_rescored(otil_run, tmp_path, capsys):
    def copy(name, edit=None, drop=None):
        d = str(tmp_path / name)
        shutil.copytree(otil_run, d)
        if edit:
            cfg = json.load(open(os.path.join(d, "config.json")))
            edit(cfg)
            json.dump(cfg, open(os.path.join(d, "config.json"), "w"))
        if drop:
            os.remove(os.path.join(d, drop))
        return d

    cases = [
        (copy("rl", edit=lambda c: c.update(command="rl")), "made by 'otil rl'.*give the demos.*--demos"),
        (copy("demos", edit=lambda c: c.update(command="demos")), "made by 'otil demos', not 'otil train' or 'otil rl'"),
        (copy("pix", edit=lambda c: c.update(obs="proprio")), "works on DMC state and pixel runs"),
        (copy("norew", edit=lambda c: c.update(rewarder={})), "records no rewarder.*e.g. --variant otil"),
        (copy("nockpt", drop="checkpoint.pt"), "has no checkpoint.pt"),
        (str(tmp_path), "no config.json"),
    ]
    for run_dir, message in cases:
        with pytest.raises(RescoreError, match=message):
            rescore(run_dir, frames="0:4000", progress=False)
    assert main(["rescore", "--run", cases[0][0]]) == 2
    assert "otil rescore: error:" in capsys.readouterr().err


def test_a_dac_run_is_rescored_with_its_final_discriminator(tmp_path):
    out = str(tmp_path / "dac")
    imitate(env_id="dmc:cartpole_swingup", demos=SHIPPED_DEMOS, out=out, method="dac", frames=3000, eval_every=3000,
            eval_episodes=1, progress=False, agent_overrides={"hidden_dim": 32, "seed_frames": 1000, "batch_size": 64})
    res = rescore(out, frames="0:3000", progress=False)
    logged, own = res["rows"]
    assert own["label"] == "dac (the run's)" and res["episodes"] == 3
    # the last episode was scored by the discriminator the checkpoint holds; earlier ones by older ones
    assert own["returns"][-1] == pytest.approx(logged["returns"][-1], rel=1e-4)
    assert not np.allclose(own["returns"][0], logged["returns"][0], rtol=1e-3)
    assert rescore(out, frames="0:3000", variants=[parse_variant("otil")], progress=False)["rows"][1]["label"] == "otil"


def test_an_rl_run_is_rescored_against_the_demos_given(tmp_path, capsys):
    """A true-reward run has no reward of its own: it is scored against --demos, and its episodes line up with its log."""

    from otil.train.run import rl

    out = str(tmp_path / "rl")
    rl(env_id="dmc:cartpole_swingup", out=out, frames=4000, eval_every=4000, eval_episodes=1, progress=False,
       hidden_dim=32, seed_frames=1000, agent_overrides={"batch_size": 64})
    with pytest.raises(RescoreError, match="made by 'otil rl'.*--demos"):
        rescore(out, frames="0:4000", variants=[parse_variant("otil")], progress=False)
    with pytest.raises(RescoreError, match="holds demos of dmc:walker_walk, but the run is on dmc:cartpole_swingup"):
        rescore(out, frames="0:4000", variants=[parse_variant("otil")], progress=False,
                demos=os.path.join(sw.DEMO_DIR, "walker_walk.npz"))  # the clone's data/demos
    res = rescore(out, frames="0:4000", variants=[parse_variant("otil"), parse_variant("pwil")], demos=SHIPPED_DEMOS,
                  progress=False)
    assert [r["label"] for r in res["rows"]] == ["otil", "pwil"] and res["episodes"] == 4  # no logged row
    # the episodes rescored are the logged ones: the replay's rewards, summed per episode, are the log's true returns
    from otil.train import checkpoint as ckpt

    replay = ckpt.load(os.path.join(out, "checkpoint.pt"))["replay"]
    sums = np.add.reduceat(np.asarray(replay["reward"])[: int(replay["size"])], [0, 500, 1000, 1500])
    np.testing.assert_allclose(res["true"], sums, rtol=1e-5)
    for row in res["rows"]:
        assert np.isfinite(row["returns"]).all() and np.ptp(row["returns"]) > 0
        assert row["spearman"] == pytest.approx(np.corrcoef(_ranks(row["returns"]), _ranks(res["true"]))[0, 1])
    assert main(["rescore", "--run", out, "--frames", "0:4000", "--demos", SHIPPED_DEMOS, "--variant", "otil",
                 "--no-progress"]) == 0
    assert "| otil | otil |" in capsys.readouterr().out


def test_pixel_replay_episodes_are_the_served_stacks_of_the_last_episodes():
    # frames stored once (and padded, as DrQ-v2's replay stores them): each episode's next_obs stacks come back
    from otil.data import PixelReplayBuffer
    from otil.experiments.rescore import pixel_replay_episodes

    rng, k = np.random.default_rng(0), 3
    rb = PixelReplayBuffer(capacity=28, frame_shape=(3, 8, 8), action_shape=(1,), frame_stack=k, shift=4)
    lengths, served = [6, 9, 7, 8, 5, 9], []
    for T in lengths:
        frames = rng.integers(0, 255, size=(T + 1, 3, 8, 8), dtype=np.uint8)
        pad = np.concatenate([frames[:1]] * (k - 1) + [frames])
        stacks = np.stack([np.concatenate(pad[t:t + k]) for t in range(T + 1)])
        served.append(stacks[1:])
        rb.add_episode(obs=stacks[:-1], action=np.zeros((T, 1), np.float32), reward=np.zeros(T, np.float32),
                       next_obs=stacks[1:], terminated=False)
    got = pixel_replay_episodes(rb.state_dict(), lengths, frame_stack=k, frame_size=8)
    # 28 transitions hold the last 3 episodes whole (22; with the one before, 29); the 50 frames wrapped the
    # 44-frame ring, so its indices are taken modulo
    assert len(got) == 3 and rb.frames_written > rb.frame_cap
    for g, want in zip(got, served[3:]):
        np.testing.assert_array_equal(g, want)
    with pytest.raises(RescoreError, match="16 pixels wide, not 20"):
        pixel_replay_episodes(rb.state_dict(), lengths, frame_stack=k, frame_size=20)


def test_a_pixel_rl_run_is_rescored_with_random_and_final_encoders(tmp_path):
    from otil.data.demos import save_demos
    from otil.train.run import rl

    out = str(tmp_path / "pix")
    rl(env_id="dmc:cartpole_swingup", obs="pixels", out=out, frames=4000, eval_every=4000, eval_episodes=1,
       progress=False, hidden_dim=16, seed_frames=4000, env_kwargs={"action_repeat": 8, "size": 24})
    rng = np.random.default_rng(0)
    demos = str(tmp_path / "demos.npz")
    save_demos(demos, env_id="dmc:cartpole_swingup", states=[np.zeros((31, 5), np.float32)] * 2,
               actions=[np.zeros((30, 1), np.float32)] * 2, rewards=[np.ones(30)] * 2, action_repeat=8,
               pixels=[rng.integers(0, 255, size=(31, 3, 24, 24), dtype=np.uint8)] * 2)
    res = rescore(out, frames="0:4000", demos=demos, progress=False,
                  variants=[parse_variant("random=otil,preprocessor=random_encoder"), parse_variant("final=otil")])
    assert res["episodes"] == 4 and [r["label"] for r in res["rows"]] == ["random", "final"]
    assert all(np.isfinite(r["returns"]).all() and r["returns"].std() > 0 for r in res["rows"])
    with pytest.raises(RescoreError, match="preprocessor 'agent_standardize' does not fit a pixels run"):
        rescore(out, frames="0:4000", demos=demos, progress=False,
                variants=[parse_variant("otil,preprocessor=agent_standardize")])
