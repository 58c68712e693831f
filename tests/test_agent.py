import csv
import dataclasses

import numpy as np
import pytest
import torch
from toy_envs import (
    DictObservations,
    DiscreteActions,
    ImageObservations,
    MultiDiscreteActions,
    TargetReach,
    UnboundedActions,
)

from rbf_tutorial import RBFDQN, CheckpointError, Config, TrainingDiverged, preset
from rbf_tutorial.checkpoint import read_checkpoint
from rbf_tutorial.schedules import epsilon_at


def toy_config(**changes):
    base = preset("Pendulum-v1", "rainbow", "quick")
    fields = dict(
        task="TargetReach-v0",
        total_steps=200,
        eval_every=100,
        checkpoint_every=40,
        steps_per_episode=20,
        eval_episodes=3,
    )
    fields.update(changes)
    return dataclasses.replace(base, **fields)


def read_rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    "variant", ["vanilla", "rainbow", "dist_double_dueling_per", "noisy", "nstep", "dueling"]
)
def test_learn_predict_save_load_round_trip(tmp_path, variant):
    config = dataclasses.replace(
        toy_config(),
        **{
            k: v
            for k, v in preset("Pendulum-v1", variant, "quick").__dict__.items()
            if k in ("variant", "double", "dueling", "per", "distributional", "noisy", "n_step")
        },
    )
    agent = RBFDQN(config, TargetReach(), seed=1).learn(120, progress_bar=False)
    assert agent.num_timesteps == 120 and agent.num_updates == 120 - 31 - (config.n_step - 1)
    obs = np.random.default_rng(0).uniform(-1, 1, size=(50, 2)).astype(np.float32)
    actions, state = agent.predict(obs)
    assert state is None  # stable-baselines3's (action, state) tuple
    low, high = np.array([-3.0, 0.0]), np.array([-1.0, 5.0])
    assert actions.shape == (50, 2) and (actions >= low).all() and (actions <= high).all()
    assert agent.predict(obs[0])[0].shape == (2,)
    for bad in (np.zeros(3), np.zeros((4, 5)), np.float32(1.0)):
        with pytest.raises(ValueError, match=r"obs must have shape \[2\]"):
            agent.predict(bad)
    explored, _ = agent.predict(obs, deterministic=False)
    assert (explored >= low).all() and (explored <= high).all()
    path = agent.save(tmp_path / "agent.pt")
    loaded = RBFDQN.load(path, env=TargetReach())
    np.testing.assert_array_equal(loaded.predict(obs)[0], actions)
    assert loaded.num_timesteps == 120 and loaded.config == config


def test_two_runs_with_one_seed_are_identical(tmp_path):
    curves = []
    for name in ("a", "b"):
        RBFDQN(toy_config(), TargetReach(), seed=3).learn(200, run_dir=tmp_path / name, progress_bar=False)
        curves.append(read_rows(tmp_path / name / "evaluations.csv"))
    assert [r["mean_return"] for r in curves[0]] == [r["mean_return"] for r in curves[1]]
    other = RBFDQN(toy_config(), TargetReach(), seed=4).learn(200, run_dir=tmp_path / "c", progress_bar=False)
    assert other is not None
    assert [r["mean_return"] for r in read_rows(tmp_path / "c" / "evaluations.csv")] != [
        r["mean_return"] for r in curves[0]
    ]


def test_resume_after_a_kill_matches_an_uninterrupted_run(tmp_path):
    config = toy_config(total_steps=200)
    RBFDQN(config, TargetReach(), seed=5).learn(200, run_dir=tmp_path / "full", progress_bar=False)

    def kill(agent, row):
        if agent.num_timesteps >= 100:
            raise KeyboardInterrupt  # as if the process were killed at step 100
        return True

    with pytest.raises(KeyboardInterrupt):
        RBFDQN(config, TargetReach(), seed=5).learn(
            200, callback=kill, run_dir=tmp_path / "killed", progress_bar=False
        )
    killed = read_checkpoint(tmp_path / "killed" / "checkpoints" / "last.pt")
    # checkpoint_every=40 with 20-step episodes: the last checkpoint was written at step 80
    assert killed["counters"]["timesteps"] == 80
    with pytest.raises(ValueError, match="--resume"):
        RBFDQN(config, TargetReach(), seed=5).learn(200, run_dir=tmp_path / "killed", progress_bar=False)
    resumed = RBFDQN(config, TargetReach(), seed=5).learn(
        200, run_dir=tmp_path / "killed", progress_bar=False, resume=True
    )
    assert resumed.num_timesteps == 200
    full = read_rows(tmp_path / "full" / "evaluations.csv")
    again = read_rows(tmp_path / "killed" / "evaluations.csv")
    assert [(r["step"], r["mean_return"]) for r in again] == [(r["step"], r["mean_return"]) for r in full]
    episodes = read_rows(tmp_path / "killed" / "episodes.csv")
    assert [r["return"] for r in episodes] == [
        r["return"] for r in read_rows(tmp_path / "full" / "episodes.csv")
    ]


def test_callback_returning_false_stops_training():
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    agent.learn(200, callback=lambda a, row: False, progress_bar=False)
    assert agent.num_timesteps == 100  # the first evaluation


def test_noisy_and_dropout_differ_between_train_and_eval():
    agent = RBFDQN(toy_config(variant="dist_double_per_noisy", noisy=True, location_dropout=0.4), TargetReach(), seed=0)
    obs = torch.randn(8, 2)
    agent.online.eval()
    a1, a2 = agent.online.greedy(obs)[0], agent.online.greedy(obs)[0]
    torch.testing.assert_close(a1, a2)
    agent.online.train()
    c1, c2 = agent.online.locations(obs), agent.online.locations(obs)
    assert not torch.allclose(c1, c2)  # dropout
    v1 = agent.online.values(obs)
    agent.online.reset_noise()
    assert not torch.allclose(v1, agent.online.values(obs))  # fresh noise
    agent.online.eval()
    v_eval = agent.online.values(obs)
    agent.online.reset_noise()
    torch.testing.assert_close(v_eval, agent.online.values(obs))  # mean weights only


def test_epsilon_schedule():
    assert epsilon_at(0, 200, 2.75) == 1.0
    assert epsilon_at(200, 200, 2.75) == 1.0
    assert epsilon_at(200 * 2.75**2.75, 200, 2.75) == pytest.approx(1 / 2.75)


@pytest.mark.parametrize(
    "env_cls,match",
    [
        (DiscreteActions, "Discrete"),
        (MultiDiscreteActions, "Box action"),
        (UnboundedActions, "finite"),
        (ImageObservations, "flat"),
        (DictObservations, "flat"),
    ],
)
def test_unsupported_spaces_are_named(env_cls, match):
    with pytest.raises(ValueError, match=match):
        RBFDQN(toy_config(), env_cls())


def test_discrete_gymnasium_task_is_refused():
    with pytest.raises(ValueError, match="Box action"):
        RBFDQN(toy_config(task="CartPole-v1"))


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: preset("Nope-v0"), "no preset for task"),
        (lambda: preset("Pendulum-v1", variant="magic"), "unknown variant"),
        (lambda: preset("Pendulum-v1", scale="huge"), "unknown scale"),
        (lambda: Config(lr=-1e-3), "lr"),
        (lambda: Config(n_centroids=0), "n_centroids"),
        (lambda: Config(batch_size=1000, buffer_size=100), "batch_size"),
        (lambda: Config(gamma=1.5), "gamma"),
        (lambda: Config(dueling_operator="min"), "dueling_operator"),
        (lambda: RBFDQN(Config(task="NoSuchEnv-v9")), "cannot make environment"),
        (lambda: RBFDQN(toy_config(), TargetReach(), device="tpu"), "device"),
    ],
)
def test_bad_input_raises_a_named_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_corrupt_truncated_and_incompatible_checkpoints(tmp_path):
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    good = agent.save(tmp_path / "good.pt")
    data = good.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    torch.save({"format": 1, "evil": object.__new__(Config)}, tmp_path / "pickled.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    for name in ("truncated", "garbage", "pickled", "foreign", "missing"):
        with pytest.raises(CheckpointError):
            RBFDQN.load(tmp_path / f"{name}.pt", env=TargetReach())
    with pytest.raises(CheckpointError, match="observations of size 2"):
        RBFDQN.load(good, env="Pendulum-v1")


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    config = toy_config()
    with pytest.raises(TrainingDiverged, match="last good checkpoint"):
        RBFDQN(config, TargetReach(nan_after=130), seed=0).learn(200, run_dir=tmp_path, progress_bar=False)
    state = read_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert state["counters"]["timesteps"] == 120
    assert all(torch.isfinite(v).all() for v in state["online"].values())
    assert len(read_rows(tmp_path / "episodes.csv")) >= 6


@pytest.mark.slow
def test_vanilla_learns_pendulum():
    """Learning check: the cpu preset on Pendulum-v1 clears -400 (random play scores about -1200)."""
    agent = RBFDQN(preset("Pendulum-v1", "vanilla", "cpu"), seed=0).learn(6000, progress_bar=False)
    returns = agent.evaluate(20)
    assert returns.mean() > -400, returns.mean()
