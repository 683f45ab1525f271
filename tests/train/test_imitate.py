"""End-to-end imitation runs (Algorithm 1) of every method, and the checks made before training."""

import csv
import json
import os

import numpy as np
import pytest
import torch

from otil.cli import main
from otil.data import load_demos, save_demos
from otil.data.demos import DemoError
from otil.rewards import RewarderInputError
from otil.rewards.adversarial import DACRewarder
from otil.train.imitate import METHODS, imitate, resume_imitate
from otil.data.shipped import SHIPPED_DEMOS
from otil.train.expert import make_demos
from otil.train.run import rl
from otil.train.saved import evaluate_run

ENV = "dmc:cartpole_swingup"
FAST = dict(env_id=ENV, demos=SHIPPED_DEMOS, frames=2000, eval_every=1000, eval_episodes=1, progress=False,
            agent_overrides={"hidden_dim": 32, "seed_frames": 1000, "batch_size": 64})


@pytest.mark.parametrize("method", METHODS)
def test_every_method_trains_end_to_end_on_states(tmp_path, method):
    s = imitate(out=str(tmp_path), method=method, **FAST)
    assert s["frames"] == 2000 and np.isfinite(s["final_eval_return"])
    rows = list(csv.DictReader(open(tmp_path / "train.csv")))
    assert [int(r["frame"]) for r in rows] == [1000, 2000]
    imit = [float(r["imitation_return"]) for r in rows]
    assert all(np.isfinite(imit)) and imit != [float(r["true_return"]) for r in rows]
    cfg = json.load(open(tmp_path / "config.json"))
    assert cfg["method"] == method and cfg["agent"] == "sac" and cfg["otil_version"]
    assert cfg["demos"]["sha256"] and cfg["demos"]["num_demos"] == 10 and cfg["demos"]["env_id"] == ENV
    assert cfg["rewarder"]  # the resolved rewarder config is recorded
    assert s["expert_return"] == pytest.approx(np.mean(load_demos(SHIPPED_DEMOS).returns))
    assert set(s["time_split"]) >= {"env_share", "update_share", "rewarder_share"}
    if method == "dac":
        assert "dac_loss" in s["last_metrics"]


def test_otil_records_the_table2_defaults_for_states(tmp_path):
    imitate(out=str(tmp_path), method="otil", **{**FAST, "frames": 1000, "eval_every": 1000})
    r = json.load(open(tmp_path / "config.json"))["rewarder"]
    assert (r["preprocessor"], r["cost"], r["solver"], r["aggregate"], r["top_k"], r["scale"]) == \
        ("agent_standardize", "cosine", "sinkhorn", "topk", 3, 10.0)


def test_a_reward_override_is_one_flag(tmp_path):
    rc = main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", str(tmp_path), "--frames", "1000",
               "--eval-every", "1000", "--eval-episodes", "1", "--hidden-dim", "32", "--seed-frames", "500",
               "--cost", "euclidean", "--top-k", "1", "--no-progress"])
    assert rc == 0
    r = json.load(open(tmp_path / "config.json"))["rewarder"]
    assert r["cost"] == "euclidean" and r["top_k"] == 1 and sorted(r["overrides"]) == ["cost", "top_k"]


def test_train_resumes_after_a_stop_with_the_same_results(tmp_path, monkeypatch):
    import signal

    from otil.train.imitate import LoopRewarder  # (otil.train.imitate is the function; the module by its path)

    kw = {**FAST, "frames": 3000, "checkpoint_every": 1000, "method": "sil"}  # SIL: a rewarder with its own state
    full = imitate(out=str(tmp_path / "full"), **kw)
    original = LoopRewarder.__call__

    def stop_after_first_episode(self, next_obs):
        if self.episodes == 1:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: the loop checkpoints at this episode's end and stops
        return original(self, next_obs)

    monkeypatch.setattr(LoopRewarder, "__call__", stop_after_first_episode)
    part = imitate(out=str(tmp_path / "part"), **kw)
    assert part["interrupted"] and part["frames"] == 2000
    monkeypatch.setattr(LoopRewarder, "__call__", original)
    resumed = resume_imitate(str(tmp_path / "part"), progress=False)
    assert resumed["final_eval_return"] == full["final_eval_return"]
    ref, got = (list(csv.DictReader(open(tmp_path / d / "train.csv"))) for d in ("full", "part"))
    assert [r["frame"] for r in got] == [r["frame"] for r in ref] == ["1000", "2000", "3000"]
    assert [r["imitation_return"] for r in got] == [r["imitation_return"] for r in ref]


def test_train_resume_with_more_frames_goes_on_as_one_longer_run(tmp_path, capsys):
    """``otil train --resume RUN --frames N`` on a finished OTIL run: same rewards and returns as an N-frame run."""
    kw = {**FAST, "method": "otil", "checkpoint_every": 1000}
    imitate(out=str(tmp_path / "ref"), **{**kw, "frames": 3000})
    imitate(out=str(tmp_path / "run"), **kw)
    assert main(["train", "--resume", str(tmp_path / "run"), "--frames", "3000", "--no-progress"]) == 0
    assert "(3000 frames" in capsys.readouterr().out
    ref, got = (list(csv.DictReader(open(tmp_path / d / "train.csv"))) for d in ("ref", "run"))
    assert [(r["frame"], r["imitation_return"], r["true_return"]) for r in got] == \
        [(r["frame"], r["imitation_return"], r["true_return"]) for r in ref]
    assert json.load(open(tmp_path / "run" / "config.json"))["loop"]["frames"] == 3000


def test_eval_scores_a_saved_agent_and_writes_a_video(tmp_path):
    imitate(out=str(tmp_path / "run"), method="otil", **{**FAST, "frames": 1000, "eval_every": 1000})
    video = str(tmp_path / "ep.mp4")
    res = evaluate_run(str(tmp_path / "run"), episodes=2, video=video)
    cfg = json.load(open(tmp_path / "run" / "config.json"))
    random, expert = cfg["demos"]["random_return"], cfg["demos"]["mean_return"]  # measured once, at the start
    assert len(res["returns"]) == 2 and 0 <= random < 200 < expert
    assert res["normalized_return"] == pytest.approx((res["mean_return"] - random) / (expert - random))
    assert os.path.getsize(video) > 1000
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(video)
    meta = next(reader)
    n = sum(1 for _ in reader)
    # H.264 in yuv420p (what browsers and notebooks play), rendered at 256 px, reset frame + 500 steps
    assert meta["codec"].startswith("h264") and "yuv420p" in meta["pix_fmt"] and meta["size"] == (256, 256)
    assert n == 501


def test_report_draws_curves_and_a_table(tmp_path, capsys):
    for seed in (0, 1):
        imitate(out=str(tmp_path / "runs" / f"otil_{seed}"), method="otil", seed=seed, **{**FAST, "frames": 1000})
    rc = main(["report", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "rep")])
    assert rc == 0
    for f in ("curves.png", "normalized.png", "summary.md"):
        assert (tmp_path / "rep" / f).stat().st_size > 0
    rows = json.load(open(tmp_path / "rep" / "summary.json"))
    assert len(rows) == 1 and rows[0]["seeds"] == 2 and rows[0]["reached_90"] == "0/2"
    assert "otil" in capsys.readouterr().out


def test_otil_from_pixels_uses_the_target_encoder(tmp_path):
    # action repeat 8 (125-step episodes) keeps the rendering short; the demos (repeat 2) are subsampled to match;
    # 8-channel convolutions keep the encoder's updates short (the width does not change what is checked)
    s = imitate(out=str(tmp_path), method="otil", obs="pixels", env_id=ENV, demos=SHIPPED_DEMOS, frames=2000,
                eval_every=2000, eval_episodes=1, progress=False, action_repeat=8,
                agent_overrides={"hidden_dim": 32, "seed_frames": 1000, "batch_size": 32, "encoder_channels": 8},
                reward_overrides={"num_demos": 2})
    cfg = json.load(open(tmp_path / "config.json"))
    assert cfg["agent"] == "drqv2" and cfg["rewarder"]["preprocessor"] == "target_encoder"
    assert cfg["rewarder"]["top_k"] == 1 and cfg["rewarder"]["scale"] == 200.0
    assert np.isfinite(s["final_eval_return"]) and s["episodes"] == 2
    rows = list(csv.DictReader(open(tmp_path / "train.csv")))
    assert [int(r["length"]) for r in rows] == [125, 125]


def test_demo_stride_matches_a_larger_action_repeat():
    full = load_demos(SHIPPED_DEMOS, obs="pixels")
    sub = load_demos(SHIPPED_DEMOS, obs="pixels", stride=4)
    assert len(sub.observations[0]) == 126 and len(sub.rewards[0]) == 125
    assert sub.returns[0] == pytest.approx(full.returns[0], rel=1e-5)  # rewards summed over each stride
    # the stack at kept step k holds the frames of kept steps k-2, k-1, k (not consecutive recorded frames)
    np.testing.assert_array_equal(sub.observations[0][10][-3:], full.observations[0][40][-3:])
    np.testing.assert_array_equal(sub.observations[0][10][:3], full.observations[0][32][-3:])
    with pytest.raises(DemoError, match="stride"):
        load_demos(SHIPPED_DEMOS, stride=0)
    assert len(load_demos(SHIPPED_DEMOS, action_repeat=8).observations[0]) == 126  # recorded at 2: stride 4
    with pytest.raises(DemoError, match=r"recorded at action repeat 2; the run's action repeat \(3\) must be a multiple"):
        load_demos(SHIPPED_DEMOS, action_repeat=3)


def test_otil_on_atari_with_pixel_only_demos(tmp_path):
    expert = str(tmp_path / "expert")
    # games cut at 2000 emulator frames (500 steps): an untrained Breakout player may never serve the ball
    rl(env_id="atari:Breakout", out=expert, frames=1000, hidden_dim=16, seed_frames=500, eval_every=10_000,
       eval_episodes=1, progress=False, env_kwargs={"max_episode_frames": 2000})
    demos = str(tmp_path / "demos.npz")
    made = make_demos(expert=expert, out=demos, num_demos=2, progress=False)
    d = load_demos(demos, obs="pixels")
    assert "states" not in d.meta["kinds"] and d.observations[0].shape[1:] == (4, 84, 84)
    with pytest.raises(DemoError, match="no states"):
        load_demos(demos, obs="states")
    s = imitate(env_id="atari:Breakout", demos=demos, out=str(tmp_path / "run"), frames=2000, eval_every=10_000,
                eval_episodes=1, progress=False, agent_overrides={"hidden_dim": 16, "seed_frames": 1000},
                env_kwargs={"max_episode_frames": 2000})
    cfg = json.load(open(tmp_path / "run" / "config.json"))
    assert cfg["agent"] == "dqn" and cfg["setting"] == "atari" and cfg["rewarder"]["scale"] == 1000.0
    assert s["frames"] == 2000 and made["num_demos"] == 2


# -- bad input: a clear error before training starts ---------------------------------


def _demos_of(tmp_path, env_id, d=5):
    path = str(tmp_path / "other.npz")
    save_demos(path, env_id=env_id, states=[np.zeros((4, d), np.float32)], actions=[np.zeros((3, 1), np.float32)],
               rewards=[np.zeros(3, np.float32)])
    return path


def test_bad_inputs_fail_before_training(tmp_path):
    out = str(tmp_path / "run")
    base = {**FAST, "out": out}
    with pytest.raises(RewarderInputError, match="unknown method 'gail'.*otil, pwil, sil, gwil, gdtw, temporal_ot, .*, dac"):
        imitate(**{**base, "method": "gail"})
    with pytest.raises(DemoError, match="demos of dmc:walker_walk, but the run is on dmc:cartpole_swingup"):
        imitate(**{**base, "demos": _demos_of(tmp_path, "dmc:walker_walk")})
    with pytest.raises(DemoError, match="no pixels.*--pixels"):
        imitate(**{**base, "obs": "pixels", "demos": _demos_of(tmp_path, ENV)})
    with pytest.raises(DemoError, match=r"per-step shape \(3,\).*\(5,\)"):
        imitate(**{**base, "demos": _demos_of(tmp_path, ENV, d=3)})
    with pytest.raises(RewarderInputError, match="do not apply to dac"):
        imitate(**{**base, "method": "dac", "reward_overrides": {"cost": "euclidean"}})
    with pytest.raises(RewarderInputError, match="top_k only applies to aggregate='topk'"):
        imitate(**{**base, "method": "pwil", "reward_overrides": {"top_k": 2}})
    with pytest.raises(RewarderInputError, match="unknown reward override.*valid"):
        imitate(**{**base, "reward_overrides": {"temperature": 2}})
    with pytest.raises(RewarderInputError, match="unknown solver 'sinkhorn2'"):
        imitate(**{**base, "reward_overrides": {"solver": "sinkhorn2"}})
    with pytest.raises(ValueError, match="unknown SACConfig setting.*valid"):
        imitate(**{**base, "agent_overrides": {"hiddendim": 3}})
    with pytest.raises(DemoError, match="not found"):
        imitate(**{**base, "demos": str(tmp_path / "missing.npz")})
    assert not os.path.exists(os.path.join(out, "train.csv"))  # nothing started


def test_cli_reports_bad_input_without_a_traceback(tmp_path, capsys):
    rc = main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", str(tmp_path), "--method", "gail"])
    err = capsys.readouterr().err
    assert rc == 2 and "otil train: error: unknown method 'gail'" in err


# -- the DAC discriminator -------------------------------------------------------------


def test_dac_discriminator_learns_to_separate_and_rewards_expert_states():
    rng = np.random.default_rng(0)
    expert = [rng.normal(1.0, 0.3, size=(50, 3)).astype(np.float32) for _ in range(4)]
    dac = DACRewarder(demos=expert, lr=1e-3, batch_size=64, seed=0)
    agent_obs = torch.as_tensor(rng.normal(-1.0, 0.3, size=(64, 3)).astype(np.float32))
    for _ in range(200):
        idx = torch.as_tensor(rng.integers(0, len(dac.expert), 64))
        m = dac.train_on(expert=dac.expert[idx], agent=agent_obs)
    assert m["dac_expert_acc"] > 0.95 and m["dac_agent_acc"] > 0.95
    r_exp = dac(expert[0]).mean()
    r_agent = dac(agent_obs.numpy()).mean()
    assert r_exp > 0 > r_agent  # logit of D: positive where the expert is
    state = dac.state_dict()
    other = DACRewarder(demos=expert, lr=1e-3, batch_size=64, seed=1)
    other.load_state_dict(state)
    np.testing.assert_allclose(other(expert[0]), dac(expert[0]))


def test_dac_gradient_penalty_is_the_wgan_gp_term():
    # with a linear discriminator f(x) = w.x + b the gradient is w everywhere: GP = (|w| - 1)^2 exactly
    expert = [np.random.default_rng(1).normal(size=(40, 2)).astype(np.float32)]
    dac = DACRewarder(demos=expert, grad_penalty=10.0, seed=0)
    dac.net = torch.nn.Linear(2, 1)
    with torch.no_grad():
        dac.net.weight.copy_(torch.tensor([[3.0, 4.0]]))
    dac.opt = torch.optim.SGD(dac.net.parameters(), lr=0.0)
    x = dac.expert[:8]
    m = dac.train_on(expert=x, agent=-x)
    assert m["dac_grad_penalty"] == pytest.approx((5.0 - 1.0) ** 2, rel=1e-5)


def test_loop_rewarder_syncs_the_target_encoder_every_p_episodes():
    from types import SimpleNamespace

    from otil.rewards import make_rewarder
    from otil.train.imitate import LoopRewarder

    demos = load_demos(SHIPPED_DEMOS).observations[:3]
    agent = SimpleNamespace(encoder=torch.nn.Linear(5, 4))
    rewarder = make_rewarder("otil", demos, encoder=agent.encoder, preprocessor="target_encoder", update_every=3)
    loop = LoopRewarder(rewarder=rewarder, agent=agent)
    target = rewarder.preprocessor.net
    assert target is not agent.encoder  # a copy, not the live encoder
    with torch.no_grad():
        agent.encoder.weight.add_(1.0)  # the agent learns
    versions = []
    for _ in range(6):
        loop(demos[0][1:])
        versions.append(rewarder.preprocessor.version)
    assert versions == [1, 1, 2, 2, 2, 3]  # synced after episodes 3 and 6
    torch.testing.assert_close(target.weight, agent.encoder.weight)


def test_ddpg_backbone_on_states_trains_evaluates_and_resumes(tmp_path):
    """``--backbone ddpg``: Table 2's DDPG schedule on states, recorded, rebuilt by eval and resume."""
    out = tmp_path / "ddpg"
    rc = main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", str(out), "--frames", "2000",
               "--eval-every", "1000", "--eval-episodes", "1", "--hidden-dim", "32", "--seed-frames", "1000",
               "--batch-size", "64", "--backbone", "ddpg", "--checkpoint-every", "1000", "--no-progress"])
    assert rc == 0
    cfg = json.load(open(out / "config.json"))
    assert cfg["agent"] == "ddpg" and cfg["args"]["backbone"] == "ddpg"
    assert cfg["agent_config"]["std_schedule_steps"] == 1_000_000 and cfg["agent_config"]["hidden_dim"] == 32
    ev = evaluate_run(str(out), episodes=1)
    assert np.isfinite(ev["mean_return"])
    more = resume_imitate(str(out), frames=3000, progress=False)
    assert more["frames"] == 3000 and json.load(open(out / "config.json"))["agent"] == "ddpg"
    from otil.experiments.report import find_runs

    imitate(out=str(tmp_path / "sac"), method="otil", **{**FAST, "frames": 1000})
    assert sorted(r.method for r in find_runs([str(tmp_path)])) == ["otil", "otil [ddpg]"]  # not one curve


def test_a_backbone_that_does_not_fit_the_observations_fails_before_training(tmp_path):
    base = {**FAST, "out": str(tmp_path / "run")}
    with pytest.raises(ValueError, match="backbone 'drqv2' does not train from states.*valid there: sac, ddpg"):
        imitate(**{**base, "backbone": "drqv2"})
    with pytest.raises(ValueError, match="unknown backbone 'td3'; valid: ddpg, dqn, drqv2, sac"):
        imitate(**{**base, "backbone": "td3"})
    assert not os.path.exists(tmp_path / "run" / "train.csv")


def test_cli_backbone_choices_are_the_backbones():
    from otil.cli import BACKBONE_CHOICES
    from otil.train.run import BACKBONES

    assert sorted(BACKBONE_CHOICES) == sorted(b for bs in BACKBONES.values() for b in bs)


def test_dac_settings_are_overrides_and_table2_quadruped_exceptions_apply(tmp_path, capsys):
    from otil.data import load_demos
    from otil.train import table2
    from otil.train.imitate import make_method_rewarder

    demos = load_demos(SHIPPED_DEMOS)
    dac = make_method_rewarder("dac", demos, agent=None, setting="states", device="cpu", seed=0,
                               overrides={"lr": 3e-4, "grad_penalty": 5.0})
    assert dac.config["lr"] == 3e-4 and dac.config["grad_penalty"] == 5.0 and dac.config["batch_size"] == 256
    quad = make_method_rewarder("dac", demos, agent=None, setting="states", device="cpu", seed=0,
                                env_id="dmc:quadruped_run")
    assert quad.config["lr"] == 5e-5 and quad.config["batch_size"] == 512  # Table 2, state-based quadruped
    assert make_method_rewarder("dac", demos, agent=None, setting="states", device="cpu", seed=0,
                                env_id="dmc:quadruped_run", overrides={"lr": 1e-3}).config["lr"] == 1e-3
    assert table2.agent_defaults("dmc:quadruped_run", "pixels") == {"std_schedule_steps": 1_000_000}
    assert table2.replay_capacity("dmc:quadruped_run", "pixels", 150_000) == 1_000_000
    assert table2.replay_capacity("dmc:walker_walk", "pixels", 150_000) == 150_000
    with pytest.raises(RewarderInputError, match="dac takes grad_penalty, lr"):
        make_method_rewarder("dac", demos, agent=None, setting="states", device="cpu", seed=0,
                             overrides={"momentum": 0.9})
    out = str(tmp_path / "dac")
    assert main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", out, "--method", "dac", "--frames", "1000",
                 "--hidden-dim", "32", "--seed-frames", "500", "--eval-every", "1000", "--eval-episodes", "1",
                 "--dac", "lr=3e-4", "--dac", "grad_penalty=5", "--no-progress"]) == 0
    cfg = json.load(open(os.path.join(out, "config.json")))
    assert cfg["rewarder"]["lr"] == 3e-4 and cfg["rewarder"]["grad_penalty"] == 5.0
    assert main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", str(tmp_path / "x"), "--dac", "lr=1"]) == 2
    assert "add --method dac" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["otil", "pwil"])
def test_the_runs_own_rewarder_ranks_the_expert_above_its_first_random_episode(tmp_path, method):
    from otil.experiments.rescore import replay_episodes
    from otil.train import checkpoint as ckpt
    from otil.train.imitate import make_method_rewarder

    imitate(out=str(tmp_path), method=method, **FAST)
    rows = list(csv.DictReader(open(tmp_path / "train.csv")))
    state = ckpt.load(str(tmp_path / ckpt.CHECKPOINT))
    first = replay_episodes(state["replay"], [int(r["length"]) for r in rows])[0]  # seed frames: random play
    demos = load_demos(SHIPPED_DEMOS, obs="states", env_id=ENV)
    rewarder = make_method_rewarder(method, demos, agent=None, setting="states", device="cpu", seed=0,
                                    overrides={}, env_id=ENV)
    random_return = float(rewarder(first).sum())
    assert random_return == pytest.approx(float(rows[0]["imitation_return"]), rel=1e-4, abs=1e-4)  # the run's own
    expert_return = float(rewarder(demos.observations[0][1:]).sum())
    assert expert_return > random_return + 0.25 * abs(random_return), (expert_return, random_return)


def test_a_run_that_syncs_its_target_encoder_late_is_warned():
    """ROT's period (10,000 agent steps) is long for a CPU-sized pixel run (12,500 steps at 100k frames and
    repeat 8: one sync, at 80%): a run whose first sync comes after a fifth of it is told, with a period that fits."""
    import warnings

    from otil.train.imitate import warn_if_rarely_synced

    enc = {"preprocessor": "target_encoder", "sync_steps": 10_000}
    with pytest.warns(UserWarning, match=r"syncs every 10000 agent steps, and this run has 250.*the whole run.*--sync-steps 25"):
        warn_if_rarely_synced(enc, 250)
    with pytest.warns(UserWarning, match=r"for the first 80% of the run; .*--sync-steps 1250"):
        warn_if_rarely_synced(enc, 12_500)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_rarely_synced(enc, 50_000)  # first sync at a fifth of the run
        warn_if_rarely_synced({"preprocessor": "target_encoder", "sync_steps": 0}, 250)  # every P episodes
        warn_if_rarely_synced({"preprocessor": "agent_standardize", "sync_steps": 10_000}, 250)


def test_a_demo_set_in_memory_is_written_into_the_run_and_resumes_from_there(tmp_path):
    from otil.data.demos import DemoSet

    full = load_demos(SHIPPED_DEMOS)
    demos = DemoSet(observations=full.observations[:3], actions=full.actions[:3], rewards=full.rewards[:3],
                    meta={"env_id": ENV})
    out = tmp_path / "r"
    kw = {**FAST, "demos": demos, "frames": 1000}
    s = imitate(out=str(out), **kw)
    saved = load_demos(str(out / "demos.npz"))
    assert len(saved) == 3 and all(np.array_equal(a, b) for a, b in zip(saved.observations, demos.observations))
    cfg = json.load(open(out / "config.json"))
    assert cfg["args"]["demos"] == str(out / "demos.npz") and cfg["demos"]["num_demos"] == 3
    assert s["expert_return"] == pytest.approx(np.mean(demos.returns))
    assert resume_imitate(str(out), frames=2000, progress=False)["frames"] == 2000  # from the run's own file
    with pytest.raises(DemoError, match="demos.npz already exists"):  # a new run over it: asked, not assumed
        imitate(out=str(out), **kw)
    with pytest.raises(DemoError, match="a demo file's path or an otil.data.DemoSet, got list"):
        imitate(out=str(tmp_path / "r3"), **{**kw, "demos": [np.zeros((5, 5))]})
