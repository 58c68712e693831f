"""Checkpoint and replay-buffer files: round trips, and every unusable file refused with a message that
names it and says what to do, from the Python API and from the command line."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch
from toy_envs import TargetReach, toy_config

from rbf_tutorial import RBFDQN, CheckpointError, Config, ReplayBufferError
from rbf_tutorial.checkpoint import (
    CHECKPOINT_FORMAT,
    buffer_path,
    read_buffer,
    read_checkpoint,
    write_buffer,
    write_checkpoint,
)
from rbf_tutorial.cli import main
from rbf_tutorial.run_dir import read_csv

RESUME_HINT = "resume without it"


def fill(agent, steps, seed=0):
    """Observe `steps` random TargetReach-like transitions of the agent's sizes."""
    rng = np.random.default_rng(seed)
    for t in range(steps):
        obs = rng.uniform(-1, 1, agent.obs_dim).astype(np.float32)
        action = rng.uniform(agent.action_low, agent.action_high).astype(np.float32)
        next_obs = rng.uniform(-1, 1, agent.obs_dim).astype(np.float32)
        agent.observe(obs, action, float(rng.normal()), next_obs, False, (t + 1) % 20 == 0)
    return agent


def toy_agent(variant="vanilla", steps=10, env=None):
    return fill(RBFDQN(toy_config(variant), TargetReach() if env is None else env, seed=0), steps)


# ---------------------------------------------------------------------- round trips
def test_buffer_path_sits_beside_the_checkpoint(tmp_path):
    assert buffer_path(tmp_path / "checkpoints" / "last.pt") == tmp_path / "checkpoints" / "last.buffer.npz"
    assert buffer_path("final.pt").name == "final.buffer.npz"


def test_write_read_checkpoint_round_trip(tmp_path):
    state = {
        "format": CHECKPOINT_FORMAT,
        "weights": torch.arange(6.0).reshape(2, 3),
        "counters": {"timesteps": 7},
    }
    path = write_checkpoint(tmp_path / "sub" / "a.pt", state)
    assert path == tmp_path / "sub" / "a.pt" and sorted(p.name for p in path.parent.iterdir()) == ["a.pt"]
    back = read_checkpoint(path)
    torch.testing.assert_close(back["weights"], state["weights"])
    assert back["counters"] == {"timesteps": 7}
    write_checkpoint(path, dict(state, format=CHECKPOINT_FORMAT + 1))
    with pytest.raises(CheckpointError, match=f"not an RBF-DQN checkpoint of format {CHECKPOINT_FORMAT}"):
        read_checkpoint(path)


def test_write_read_buffer_round_trip(tmp_path):
    arrays = {"obs": np.arange(6, dtype=np.float32).reshape(3, 2), "size": 3, "position": 1}
    path = write_buffer(tmp_path / "last.buffer.npz", arrays, timesteps=42)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.buffer.npz"]  # no temporary file left
    back, timesteps = read_buffer(path, {"obs", "size", "position"})
    assert timesteps == 42 and set(back) == {"obs", "size", "position"}
    np.testing.assert_array_equal(back["obs"], arrays["obs"])
    assert int(back["size"]) == 3 and int(back["position"]) == 1
    np.savez(tmp_path / "old.npz", obs=arrays["obs"], size=3, position=1)  # a file without the step
    assert read_buffer(tmp_path / "old.npz", {"obs", "size", "position"})[1] is None


@pytest.mark.parametrize("variant", ["vanilla", "rainbow"])
def test_agent_save_and_load_with_its_buffer(tmp_path, variant):
    agent = toy_agent(variant, steps=45)
    path = agent.save(tmp_path / "last.pt", include_buffer=True, extra={"clock": {"elapsed_seconds": 1.5}})
    assert buffer_path(path).is_file()
    assert read_checkpoint(path)["extra"] == {"clock": {"elapsed_seconds": 1.5}}
    loaded = RBFDQN.load(path, env=TargetReach(), load_buffer=True)
    assert len(loaded.buffer) == 45 and loaded.num_timesteps == 45 and loaded.num_episodes == 2
    saved, again = agent.buffer.state_dict(), loaded.buffer.state_dict()
    assert set(saved) == set(again)
    for key in saved:
        np.testing.assert_array_equal(again[key], saved[key], err_msg=key)
    assert len(RBFDQN.load(path, env=TargetReach()).buffer) == 0  # the buffer only when asked


def test_corrupt_truncated_and_incompatible_checkpoints(tmp_path):
    agent = RBFDQN(toy_config(), TargetReach(), seed=0)
    good = agent.save(tmp_path / "good.pt")
    data = good.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    torch.save({"format": 1, "evil": object.__new__(Config)}, tmp_path / "pickled.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    for name in ("truncated", "garbage", "pickled", "foreign", "missing"):
        with pytest.raises(CheckpointError, match=str(tmp_path / name)):
            RBFDQN.load(tmp_path / f"{name}.pt", env=TargetReach())
    with pytest.raises(CheckpointError, match="observations of size 2"):
        RBFDQN.load(good, env="Pendulum-v1")


# ---------------------------------------------------------------------- unusable buffer files
def _good_buffer_bytes(tmp_path):
    return toy_agent("vanilla", steps=10).save_buffer(tmp_path / "good.buffer.npz").read_bytes()


def _missing(path, tmp_path):
    pass


def _truncated(path, tmp_path):
    data = _good_buffer_bytes(tmp_path)
    path.write_bytes(data[: len(data) // 2])


def _empty(path, tmp_path):
    path.write_bytes(b"")


def _garbage(path, tmp_path):
    path.write_bytes(b"this is not a replay buffer" * 10)


def _foreign(path, tmp_path):
    with open(path, "wb") as f:
        np.savez(f, x=np.zeros(3))


def _npy(path, tmp_path):
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))  # an .npy array under the buffer's name


def _per(path, tmp_path):
    toy_agent("rainbow", steps=10).save_buffer(path)  # prioritized replay: two more keys


BROKEN = {
    "missing": (_missing, "is missing"),
    "truncated": (_truncated, "is truncated or corrupt"),
    "empty": (_empty, "is truncated or corrupt"),
    "garbage": (_garbage, "is truncated or corrupt"),
    "foreign": (_foreign, r"is not a replay buffer of this agent \(it holds \['x'\]"),
    "per-into-uniform": (_per, "is not a replay buffer of this agent .*'max_priority'"),
}


@pytest.mark.parametrize("kind", list(BROKEN))
def test_unusable_buffer_files_are_a_replay_buffer_error(tmp_path, kind):
    make, match = BROKEN[kind]
    path = tmp_path / "last.buffer.npz"
    make(path, tmp_path)
    agent = toy_agent("vanilla", steps=10)
    with pytest.raises(ReplayBufferError, match=match) as info:
        agent.load_buffer(path)
    assert str(path) in str(info.value) and RESUME_HINT in str(info.value)
    assert isinstance(info.value, CheckpointError) and len(agent.buffer) == 10  # the buffer is untouched


def test_an_npy_file_in_place_of_the_buffer_is_a_replay_buffer_error(tmp_path):
    path = tmp_path / "last.buffer.npz"
    _npy(path, tmp_path)
    with pytest.raises(ReplayBufferError, match=RESUME_HINT):
        toy_agent("vanilla", steps=10).load_buffer(path)


def test_a_uniform_buffer_into_a_prioritized_agent_is_foreign(tmp_path):
    path = toy_agent("vanilla", steps=10).save_buffer(tmp_path / "last.buffer.npz")
    with pytest.raises(ReplayBufferError, match="not a replay buffer of this agent") as info:
        toy_agent("rainbow", steps=10).load_buffer(path)
    assert str(path) in str(info.value) and RESUME_HINT in str(info.value)


def test_a_buffer_from_another_step_names_both_steps(tmp_path):
    agent = toy_agent("vanilla", steps=10)
    path = agent.save_buffer(tmp_path / "last.buffer.npz")
    fill(agent, 1, seed=1)  # the agent moves on to step 11
    with pytest.raises(ReplayBufferError) as info:
        agent.load_buffer(path)
    message = str(info.value)
    assert "saved at step 10" in message and "at step 11" in message
    assert str(path) in message and RESUME_HINT in message
    assert len(agent.buffer) == 11


def test_a_buffer_of_other_shapes_is_refused(tmp_path):
    pendulum = fill(RBFDQN(toy_config("vanilla"), "Pendulum-v1", seed=0), 10)  # obs 3, action 1
    path = pendulum.save_buffer(tmp_path / "last.buffer.npz")
    agent = toy_agent("vanilla", steps=10)  # obs 2, action 2; same keys, same step
    with pytest.raises(ReplayBufferError, match="does not fit this agent's replay buffer") as info:
        agent.load_buffer(path)
    assert "obs has shape (10, 3), expected (10, 2)" in str(info.value)
    assert str(path) in str(info.value) and RESUME_HINT in str(info.value)


@pytest.mark.parametrize("variant", ["vanilla", "rainbow", "noisy"])
def test_a_policy_only_checkpoint_plays_exactly_as_the_full_one(tmp_path, variant):
    agent = toy_agent(variant, steps=120)
    for _ in range(5):  # the online net moves off the target, the optimiser has moments
        agent.update()
    assert agent.num_updates == 5
    full, small = agent.save(tmp_path / "full.pt"), agent.save(tmp_path / "small.pt", policy_only=True)
    state = read_checkpoint(small)
    assert state["policy_only"] is True and "target" not in state and "optimizer" not in state
    assert small.stat().st_size < 0.5 * full.stat().st_size
    a, b = RBFDQN.load(full, env=TargetReach()), RBFDQN.load(small, env=TargetReach())
    counters = ("num_timesteps", "num_updates", "num_episodes")
    assert [getattr(b, c) for c in counters] == [getattr(a, c) for c in counters]
    obs = np.random.default_rng(3).uniform(-1, 1, (50, agent.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(b.predict(obs)[0], a.predict(obs)[0])
    for name, value in a.online.state_dict().items():
        torch.testing.assert_close(b.online.state_dict()[name], value, rtol=0, atol=0, msg=name)
        torch.testing.assert_close(b.target.state_dict()[name], value, rtol=0, atol=0, msg=name)
    np.testing.assert_array_equal(b.evaluate(3, seed=5), a.evaluate(3, seed=5))
    assert a.optimizer.state and not b.optimizer.state  # no moments came with the policy
    a.load_state_dict(state)  # into an agent that has trained: its moments go too, the target is the policy
    assert not a.optimizer.state
    for name, value in b.online.state_dict().items():
        torch.testing.assert_close(a.target.state_dict()[name], value, rtol=0, atol=0, msg=name)


def test_a_policy_only_checkpoint_has_no_buffer_and_does_not_resume(tmp_path, toy_run):
    with pytest.raises(ValueError, match="policy_only=True writes a checkpoint to play"):
        toy_agent().save(tmp_path / "x.pt", include_buffer=True, policy_only=True)
    assert not (tmp_path / "x.pt").exists()
    root = tmp_path / "run"
    shutil.copytree(toy_run, root)
    last = root / "checkpoints" / "last.pt"
    RBFDQN.load(last, env=TargetReach()).save(last, policy_only=True)
    before = {name: (root / name).read_bytes() for name in ("evaluations.csv", "checkpoints/last.pt")}
    agent = RBFDQN(toy_config(total_steps=120), TargetReach(), seed=2)
    with pytest.raises(CheckpointError, match=f"{last} is a policy-only checkpoint"):
        agent.learn(160, run_dir=root, progress_bar=False, resume=True, final_episodes=1)
    for name, data in before.items():
        assert (root / name).read_bytes() == data, name


# ---------------------------------------------------------------------- resuming a run
@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """A finished 120-step TargetReach run (checkpoints every 40 steps)."""
    root = tmp_path_factory.mktemp("toy") / "run"
    RBFDQN(toy_config(total_steps=120), TargetReach(), seed=2).learn(
        120, run_dir=root, progress_bar=False, final_episodes=1
    )
    return root


@pytest.mark.parametrize("kind", ["missing", "truncated", "foreign"])
def test_learn_resume_with_an_unusable_buffer_raises(tmp_path, toy_run, kind):
    root = tmp_path / "run"
    shutil.copytree(toy_run, root)
    buffer = root / "checkpoints" / "last.buffer.npz"
    if kind == "missing":
        buffer.unlink()
    else:
        BROKEN[kind][0](buffer, tmp_path)
    before = {
        name: (root / name).read_bytes()
        for name in ("evaluations.csv", "episodes.csv", "checkpoints/last.pt")
    }
    agent = RBFDQN(toy_config(total_steps=120), TargetReach(), seed=2)
    with pytest.raises(ReplayBufferError, match=RESUME_HINT) as info:
        agent.learn(160, run_dir=root, progress_bar=False, resume=True, final_episodes=1)
    assert str(buffer) in str(info.value)
    for name, data in before.items():  # the run is left as it was
        assert (root / name).read_bytes() == data, name
    resumed = RBFDQN(toy_config(total_steps=120), TargetReach(), seed=2).learn(
        160, run_dir=root, progress_bar=False, resume=True, resume_buffer=False, final_episodes=1
    )
    assert resumed.num_timesteps == 160 and resumed.num_updates > 0
    assert [r["step"] for r in read_csv(root / "evaluations.csv")] == [100, 120, 160]


PENDULUM = ["train", "Pendulum-v1", "--scale", "quick", "--final-episodes", "1", "--no-video", "--quiet"]
RUN_NAME = "Pendulum-v1_rainbow_quick_seed0"


@pytest.fixture(scope="module")
def pendulum_runs(tmp_path_factory):
    """`train Pendulum-v1 --scale quick --steps 400`: last.pt (and its buffer) at step 400."""
    out = tmp_path_factory.mktemp("cli") / "runs"
    assert main([*PENDULUM, "--steps", "400", "--out", str(out)]) == 0
    return out


def _broken_copy(pendulum_runs, tmp_path, kind):
    out = tmp_path / "runs"
    shutil.copytree(pendulum_runs, out)
    buffer = out / RUN_NAME / "checkpoints" / "last.buffer.npz"
    if kind == "missing":
        buffer.unlink()
    else:
        BROKEN[kind][0](buffer, tmp_path)
    return out, buffer


@pytest.mark.parametrize("kind", ["missing", "foreign"])
def test_cli_resume_with_an_unusable_buffer_is_one_error_line(pendulum_runs, tmp_path, capsys, kind):
    out, buffer = _broken_copy(pendulum_runs, tmp_path, kind)
    capsys.readouterr()
    assert main([*PENDULUM, "--steps", "600", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(buffer) in lines[0], err
    assert RESUME_HINT in lines[0] and "--without-buffer" in lines[0]

    assert main([*PENDULUM, "--steps", "600", "--out", str(out), "--resume", "--without-buffer"]) == 0
    run = out / RUN_NAME
    assert [r["step"] for r in read_csv(run / "evaluations.csv")] == [200, 400, 600]
    assert read_checkpoint(run / "checkpoints" / "final.pt")["counters"]["timesteps"] == 600
    assert (run / "checkpoints" / "last.buffer.npz").is_file()  # a fresh buffer is written again


def test_cli_resume_with_a_truncated_buffer_in_a_subprocess(pendulum_runs, tmp_path):
    out, buffer = _broken_copy(pendulum_runs, tmp_path, "truncated")
    proc = subprocess.run(
        [sys.executable, "-m", "rbf_tutorial", *PENDULUM, "--steps", "600", "--out", str(out), "--resume"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert str(buffer) in lines[0] and "truncated or corrupt" in lines[0] and RESUME_HINT in lines[0]
    assert "Traceback" not in proc.stderr


def test_cli_export_writes_the_policy_and_refuses_to_overwrite_its_source(pendulum_runs, tmp_path, capsys):
    source = pendulum_runs / RUN_NAME / "checkpoints" / "last.pt"
    out = tmp_path / "shipped" / "pendulum.pt"
    assert main(["export", str(source), str(out)]) == 0
    assert f"wrote {out}: the policy of Pendulum-v1 at step 400" in capsys.readouterr().out
    assert read_checkpoint(out)["policy_only"] is True
    a, b = RBFDQN.load(source), RBFDQN.load(out)
    np.testing.assert_array_equal(b.evaluate(2, seed=9), a.evaluate(2, seed=9))
    (tmp_path / "beside" / "p.buffer.npz").parent.mkdir()
    (tmp_path / "beside" / "p.buffer.npz").write_bytes(b"a buffer")
    assert main(["export", str(source), str(tmp_path / "beside" / "p.pt")]) == 2
    assert "a replay buffer lies beside" in capsys.readouterr().err
    assert not (tmp_path / "beside" / "p.pt").exists()
    data = source.read_bytes()
    assert main(["export", str(source), str(source)]) == 2  # the exit code of every input error
    assert "export would overwrite" in capsys.readouterr().err and source.read_bytes() == data
