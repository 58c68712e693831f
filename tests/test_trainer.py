"""The training loop: determinism, resume, the clock, the logs, checkpoint timing, callbacks, NaN losses
and learn()'s step counting."""

import math
import shutil
from pathlib import Path

import pytest
import torch
from toy_envs import TargetReach, read_rows, toy_config

from rbf_tutorial import RBFDQN, ConfigError, TrainingDiverged
from rbf_tutorial.checkpoint import buffer_path, read_buffer, read_checkpoint, write_checkpoint
from rbf_tutorial.run_dir import EPISODE_FIELDS, EVAL_FIELDS, read_csv, read_json
from rbf_tutorial.schedules import epsilon_at
from rbf_tutorial.trainer import Clock, train

TIMING = {"wall_seconds", "train_seconds", "steps_per_second"}


def without_timing(rows):
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows]


def same_rows(a, b):
    """Rows of read_csv equal but for the clock columns (nan equals nan)."""
    a, b = without_timing(a), without_timing(b)
    assert [sorted(r) for r in a] == [sorted(r) for r in b]
    for x, y in zip(a, b):
        for key in x:
            assert x[key] == y[key] or (math.isnan(x[key]) and math.isnan(y[key])), (key, x, y)
    return len(a) == len(b)


class RecordingTargetReach(TargetReach):
    """TargetReach that keeps every reward it returns."""

    def __init__(self):
        super().__init__()
        self.rewards = []

    def step(self, action):
        result = super().step(action)
        self.rewards.append(result[1])
        return result


def kill_at(step):
    def callback(agent, row):
        if agent.num_timesteps >= step:
            raise KeyboardInterrupt  # as if the process were killed here
        return True

    return callback


# ---------------------------------------------------------------------- determinism and resume
def test_two_runs_with_one_seed_are_identical():
    def run(seed):
        curve = []
        agent = RBFDQN(toy_config(eval_every=40), TargetReach(), seed=seed)
        agent.learn(120, callback=lambda a, row: curve.append(row["mean_return"]), progress_bar=False)
        return curve, agent.online.state_dict()

    (curve_a, weights_a), (curve_b, weights_b), (curve_c, _) = run(3), run(3), run(4)
    assert len(curve_a) == 3 and curve_a == curve_b
    for key in weights_a:
        torch.testing.assert_close(weights_b[key], weights_a[key], rtol=0, atol=0, msg=key)
    assert curve_c != curve_a


@pytest.fixture(scope="module")
def full_and_resumed(tmp_path_factory):
    """One 200-step run uninterrupted ('full'), one killed at step 100 and resumed ('killed')."""
    root = tmp_path_factory.mktemp("resume")
    config = toy_config(total_steps=200)
    RBFDQN(config, TargetReach(), seed=5).learn(
        200, run_dir=root / "full", progress_bar=False, final_episodes=1
    )
    with pytest.raises(KeyboardInterrupt):
        RBFDQN(config, TargetReach(), seed=5).learn(
            200, callback=kill_at(100), run_dir=root / "killed", progress_bar=False
        )
    killed = read_checkpoint(root / "killed" / "checkpoints" / "last.pt")
    # checkpoint_every=40 with 20-step episodes: the last checkpoint was written at step 80
    assert killed["counters"]["timesteps"] == 80
    with pytest.raises(ValueError, match="--resume"):
        RBFDQN(config, TargetReach(), seed=5).learn(200, run_dir=root / "killed", progress_bar=False)
    resumed = RBFDQN(config, TargetReach(), seed=5).learn(
        200, run_dir=root / "killed", progress_bar=False, resume=True, final_episodes=1
    )
    return root / "full", root / "killed", resumed


def test_resume_after_a_kill_matches_an_uninterrupted_run(full_and_resumed):
    full, killed, resumed = full_and_resumed
    assert resumed.num_timesteps == 200 and resumed.num_episodes == 10
    for name in ("evaluations.csv", "episodes.csv"):
        assert same_rows(read_csv(killed / name), read_csv(full / name)), name
    assert [r["episode"] for r in read_csv(killed / "episodes.csv")] == list(range(1, 11))
    weights = read_checkpoint(full / "checkpoints" / "final.pt")["online"]
    again = read_checkpoint(killed / "checkpoints" / "final.pt")["online"]
    for key in weights:
        torch.testing.assert_close(again[key], weights[key], rtol=0, atol=0, msg=key)
    final, final_again = (
        read_json(full / "final_evaluation.json"),
        read_json(killed / "final_evaluation.json"),
    )
    assert final_again["final_mean_return"] == final["final_mean_return"]


def test_a_resumed_run_writes_its_csv_files_as_an_uninterrupted_run(full_and_resumed):
    full, killed, _ = full_and_resumed
    for name in ("evaluations.csv", "episodes.csv"):
        assert without_timing(read_rows(killed / name)) == without_timing(read_rows(full / name)), name


@pytest.fixture
def killed_at_120(tmp_path):
    """A run evaluated every 40 steps, killed at step 120: last.pt at step 80, rows at 40 and 80 kept."""
    config = toy_config(total_steps=200, eval_every=40, checkpoint_every=40)
    root = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        RBFDQN(config, TargetReach(), seed=6).learn(
            200, callback=kill_at(120), run_dir=root, progress_bar=False
        )
    assert read_checkpoint(root / "checkpoints" / "last.pt")["counters"]["timesteps"] == 80
    return config, root


def test_resume_restores_the_clock(killed_at_120):
    config, root = killed_at_120
    saved = read_checkpoint(root / "checkpoints" / "last.pt")["extra"]["clock"]
    assert (
        set(saved) == {"elapsed_seconds", "eval_seconds"}
        and 0 < saved["eval_seconds"] < saved["elapsed_seconds"]
    )
    agent = RBFDQN(config, TargetReach(), seed=6).learn(
        200, run_dir=root, progress_bar=False, resume=True, final_episodes=1
    )
    rows = read_csv(root / "evaluations.csv")
    assert [r["step"] for r in rows] == [40, 80, 120, 160, 200]
    walls = [r["wall_seconds"] for r in rows]
    assert (
        walls == sorted(walls) and walls[2] >= saved["elapsed_seconds"]
    )  # never decreasing across the resume
    assert all(r["train_seconds"] <= r["wall_seconds"] for r in rows)
    assert (
        agent.last_clock.elapsed_seconds >= walls[-1]
        and agent.last_clock.eval_seconds >= saved["eval_seconds"]
    )


@pytest.mark.parametrize("where", ["extra", "counters"])  # counters: checkpoints of before the clock moved
def test_resume_continues_the_saved_clock(killed_at_120, where):
    config, root = killed_at_120
    last = root / "checkpoints" / "last.pt"
    state = read_checkpoint(last)
    clock = {"elapsed_seconds": 1000.0, "eval_seconds": 100.0}
    if where == "extra":
        state["extra"] = {"clock": clock}
    else:
        del state["extra"]
        state["counters"].update(clock)
    write_checkpoint(last, state)
    agent = RBFDQN(config, TargetReach(), seed=6).learn(
        200, run_dir=root, progress_bar=False, resume=True, final_episodes=1
    )
    resumed = [r for r in read_csv(root / "evaluations.csv") if r["step"] > 80]
    assert [r["step"] for r in resumed] == [120, 160, 200]
    assert all(r["wall_seconds"] >= 1000 and 900 <= r["train_seconds"] < 1000 for r in resumed), resumed
    assert agent.last_clock.elapsed_seconds >= 1000 and agent.last_clock.eval_seconds >= 100
    final = read_json(root / "final_evaluation.json")
    assert (
        final["wall_seconds"] >= 1000
        and final["eval_seconds"] >= 100
        and 900 <= final["train_seconds"] < 1000
    )


# ---------------------------------------------------------------------- logs and checkpoints
def test_logs_rows_at_each_evaluation_and_each_episode(tmp_path):
    env = RecordingTargetReach()
    config = toy_config(total_steps=150, eval_every=40)
    agent = RBFDQN(config, env, seed=0).learn(150, run_dir=tmp_path, progress_bar=False, final_episodes=1)
    with open(tmp_path / "evaluations.csv") as f:
        assert f.readline().strip().split(",") == EVAL_FIELDS
    with open(tmp_path / "episodes.csv") as f:
        assert f.readline().strip().split(",") == EPISODE_FIELDS

    evaluations = read_csv(tmp_path / "evaluations.csv")
    assert [r["step"] for r in evaluations] == [40, 80, 120, 150]  # every eval_every, and at the end
    for row in evaluations:
        assert row["episodes"] == 3 and row["min_return"] <= row["mean_return"] <= row["max_return"]
        assert row["std_return"] >= 0 and 0 <= row["train_seconds"] <= row["wall_seconds"]
    assert agent.evaluate(3).mean() == pytest.approx(evaluations[-1]["mean_return"], abs=1e-12)

    episodes = read_csv(tmp_path / "episodes.csv")
    assert [r["episode"] for r in episodes] == [1, 2, 3, 4, 5, 6, 7]  # the 8th was cut off at step 150
    lengths = [r["length"] for r in episodes]
    assert lengths == [20] * 7 and [r["step"] for r in episodes] == [20 * k for k in range(1, 8)]
    for k, row in enumerate(episodes):
        assert row["return"] == pytest.approx(sum(env.rewards[20 * k : 20 * (k + 1)]), abs=1e-9)
        assert row["epsilon"] == round(epsilon_at(row["step"], 20, config.epsilon_exponent), 5)
    assert math.isnan(episodes[0]["loss"])  # updates start at step 32
    assert all(math.isfinite(r["loss"]) and r["loss"] > 0 for r in episodes[1:])
    walls = [r["wall_seconds"] for r in episodes]
    assert walls == sorted(walls)


def test_checkpoints_are_written_at_the_first_episode_end_after_each_multiple(tmp_path):
    agent = RBFDQN(toy_config(total_steps=200, checkpoint_every=30), TargetReach(), seed=0)
    saves, save = [], agent.save

    def spy(path, include_buffer=False, extra=None):
        saves.append((Path(path).name, agent.num_timesteps, include_buffer, extra is not None))
        return save(path, include_buffer=include_buffer, extra=extra)

    agent.save = spy
    agent.learn(200, run_dir=tmp_path, progress_bar=False, final_episodes=1)
    # multiples of 30 -> the episode end at or after them: 30->40, 60, 90->100, 120, 150->160, 180
    expected = [("last.pt", step, True, True) for step in (40, 60, 100, 120, 160, 180)]
    assert saves == [*expected, ("final.pt", 200, False, False), ("last.pt", 200, True, True)]
    assert read_checkpoint(tmp_path / "checkpoints" / "final.pt")["counters"]["timesteps"] == 200
    last = tmp_path / "checkpoints" / "last.pt"
    assert read_checkpoint(last)["counters"]["timesteps"] == 200
    assert read_buffer(buffer_path(last), set(agent.buffer.STATE_KEYS))[1] == 200
    assert not list(tmp_path.rglob("*.tmp*"))


def test_train_without_a_run_dir_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    agent = RBFDQN(toy_config(eval_every=20), TargetReach(), seed=0)
    clock = train(agent, 60, run_dir=None, progress_bar=False)
    assert list(tmp_path.iterdir()) == []
    assert isinstance(clock, Clock) and agent.num_timesteps == 60
    assert 0 < clock.eval_seconds <= clock.elapsed_seconds
    assert clock.train_seconds == pytest.approx(clock.elapsed_seconds - clock.eval_seconds)


@pytest.mark.parametrize("bad", [0, -1, True, 2.5, "100"])
def test_train_needs_a_positive_integer_step_count(bad):
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    with pytest.raises(ConfigError, match="total_timesteps must be a positive integer"):
        train(agent, bad, progress_bar=False)
    with pytest.raises(ConfigError, match="total_timesteps must be a positive integer"):
        agent.learn(bad, progress_bar=False)


# ---------------------------------------------------------------------- learn()
def test_learn_reset_num_timesteps(tmp_path):
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    agent.learn(60, progress_bar=False)
    assert (agent.num_timesteps, agent.num_episodes, agent.num_updates) == (60, 3, 60 - 31)
    agent.learn(40, progress_bar=False)  # reset_num_timesteps=True: counts from zero again
    assert (agent.num_timesteps, agent.num_episodes, agent.num_updates) == (40, 2, 29 + 40)
    assert agent.epsilon == epsilon_at(40, 20, agent.config.epsilon_exponent)
    assert isinstance(agent.last_clock, Clock)
    agent.learn(40, progress_bar=False, reset_num_timesteps=False)  # continues to 40 + 40
    assert (agent.num_timesteps, agent.num_episodes, agent.num_updates) == (80, 4, 69 + 40)
    with pytest.raises(ConfigError, match="use one or the other"):
        agent.learn(40, run_dir=tmp_path, resume=True, reset_num_timesteps=False, progress_bar=False)
    with pytest.raises(ConfigError, match="needs the run_dir"):
        agent.learn(40, resume=True, progress_bar=False)
    assert agent.num_timesteps == 80 and list(tmp_path.iterdir()) == []


def test_callback_returning_false_stops_at_the_first_evaluation():
    calls = []
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    agent.learn(200, callback=lambda a, row: calls.append((a, row["step"])) or False, progress_bar=False)
    assert agent.num_timesteps == 100 and calls == [(agent, 100)]  # the first evaluation
    agent = RBFDQN(toy_config(eval_every=40), TargetReach(), seed=0)
    agent.learn(120, callback=lambda a, row: None, progress_bar=False)  # only False stops
    assert agent.num_timesteps == 120


def test_callback_stop_mid_episode_keeps_the_last_episode_end_checkpoint(tmp_path):
    agent = RBFDQN(toy_config(eval_every=50), TargetReach(), seed=0)
    agent.learn(200, callback=lambda a, row: False, run_dir=tmp_path, progress_bar=False, final_episodes=1)
    assert agent.num_timesteps == 50
    assert read_checkpoint(tmp_path / "checkpoints" / "last.pt")["counters"]["timesteps"] == 40
    assert read_checkpoint(tmp_path / "checkpoints" / "final.pt")["counters"]["timesteps"] == 50


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    config = toy_config()
    with pytest.raises(TrainingDiverged, match="last good checkpoint is .*last.pt"):
        RBFDQN(config, TargetReach(nan_after=130), seed=0).learn(200, run_dir=tmp_path, progress_bar=False)
    state = read_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert state["counters"]["timesteps"] == 120
    assert all(torch.isfinite(v).all() for v in state["online"].values())
    assert len(read_rows(tmp_path / "episodes.csv")) >= 6
    assert not (tmp_path / "checkpoints" / "final.pt").exists()


def test_resume_of_a_copied_run_reads_its_own_directory(tmp_path):
    """A run directory moved elsewhere resumes from where it now is."""
    config = toy_config(total_steps=120)
    with pytest.raises(KeyboardInterrupt):
        RBFDQN(config, TargetReach(), seed=1).learn(
            120, callback=kill_at(100), run_dir=tmp_path / "a", progress_bar=False
        )
    shutil.move(tmp_path / "a", tmp_path / "b")
    agent = RBFDQN(config, TargetReach(), seed=1).learn(
        120, run_dir=tmp_path / "b", progress_bar=False, resume=True, final_episodes=1
    )
    assert agent.num_timesteps == 120 and (tmp_path / "b" / "final_evaluation.json").is_file()


def test_update_schedule_per_episode_updates_only_after_episodes():
    """update_schedule='episode': no update during an episode, updates_per_episode after each one
    (TargetReach: 20-step episodes), once the buffer is ready."""
    config = toy_config("vanilla", update_schedule="episode", updates_per_episode=7, learning_starts=32)
    seen = []
    for steps in (30, 39, 40, 100):
        agent = RBFDQN(config, TargetReach(), seed=0).learn(steps, progress_bar=False)
        seen.append((agent.num_timesteps, agent.num_episodes, agent.num_updates))
    # the buffer holds 32 transitions after step 32: the first episode end after that is step 40
    assert seen == [(30, 1, 0), (39, 1, 0), (40, 2, 7), (100, 5, 28)]
    assert agent.updates_due(False) == 0 and agent.updates_due(True) == 7
    step_schedule = RBFDQN(toy_config("vanilla", updates_per_step=3), TargetReach(), seed=0)
    assert step_schedule.updates_due(True) == 0  # not ready yet
    step_schedule.learn(40, progress_bar=False)
    assert step_schedule.updates_due(False) == step_schedule.updates_due(True) == 3


def test_epsilon_counts_steps_or_episodes():
    # steps_per_episode 5 against TargetReach's 20-step episodes: the two counts part ways
    agent = RBFDQN(
        toy_config("vanilla", epsilon_count="episodes", steps_per_episode=5), TargetReach(), seed=0
    )
    assert agent.epsilon == 1.0
    agent.learn(60, progress_bar=False)  # three 20-step episodes
    assert agent.num_episodes == 3 and agent.epsilon == pytest.approx(3 ** (-1 / 2.75))
    by_steps = RBFDQN(toy_config("vanilla", steps_per_episode=5), TargetReach(), seed=0)
    by_steps.learn(60, progress_bar=False)
    assert by_steps.epsilon == pytest.approx((60 / 5) ** (-1 / 2.75))
    assert by_steps.epsilon < agent.epsilon
    with pytest.raises(ConfigError, match="epsilon_count"):
        toy_config(epsilon_count="minutes")
    with pytest.raises(ConfigError, match="update_schedule"):
        toy_config(update_schedule="hourly")


def test_a_run_paused_at_a_step_resumes_as_if_never_paused(tmp_path, full_and_resumed):
    """pause_at (successive halving's rungs): stop at the first episode start at or after the step,
    checkpoint there; the resumed run is the uninterrupted one, row for row and weight for weight."""
    full, _, _ = full_and_resumed
    config = toy_config(total_steps=200)
    root = tmp_path / "paused"
    agent = RBFDQN(config, TargetReach(), seed=5)
    train(agent, 200, run_dir=root, progress_bar=False, pause_at=90)
    assert agent.num_timesteps == 100  # the episode running at step 90 ends at 100
    assert read_checkpoint(root / "checkpoints" / "last.pt")["counters"]["timesteps"] == 100
    assert not (root / "final_evaluation.json").exists() and not (root / "checkpoints" / "final.pt").exists()
    # schedules run over the whole run: PER's beta and the clock are those of a 200-step run
    resumed = RBFDQN(config, TargetReach(), seed=5).learn(
        200, run_dir=root, progress_bar=False, resume=True, final_episodes=1
    )
    assert resumed.num_timesteps == 200
    for name in ("evaluations.csv", "episodes.csv"):
        assert same_rows(read_csv(root / name), read_csv(full / name)), name
    weights = read_checkpoint(full / "checkpoints" / "final.pt")["online"]
    again = read_checkpoint(root / "checkpoints" / "final.pt")["online"]
    for key in weights:
        torch.testing.assert_close(again[key], weights[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("bad", [0, -5, 2.5, True])
def test_pause_at_must_be_a_positive_step(bad):
    with pytest.raises(ConfigError, match="pause_at must be a positive integer"):
        train(RBFDQN(toy_config(), TargetReach(), seed=0), 100, pause_at=bad)
