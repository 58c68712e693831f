"""The run directory: atomic CSV/JSON files, starting and resuming, the files of a finished run (the
same from the Python API and the command line), reading runs back and summarising them."""

import dataclasses
import json
import math
import shutil

import mediapy
import numpy as np
import pytest
import torch
from toy_envs import TargetReach, files_under, read_rows, toy_config

import rbf_tutorial.run_dir as run_dir_module
from rbf_tutorial import RBFDQN, Config, RunDirectoryError, preset
from rbf_tutorial.cli import main
from rbf_tutorial.networks import cpu_bf16_units
from rbf_tutorial.run_dir import (
    EPISODE_FIELDS,
    EVAL_FIELDS,
    RunDirectory,
    load_curves,
    load_evaluations,
    read_csv,
    read_json,
    read_run,
    steps_to_threshold,
    summarize,
    write_csv,
    write_json,
)


def _has_tensorboard():
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


RUN_FILES = {
    "config.json",
    "run.json",
    "evaluations.csv",
    "episodes.csv",
    "learning_curve.png",
    "final_evaluation.json",
    "checkpoints/last.pt",
    "checkpoints/last.buffer.npz",
    "checkpoints/final.pt",
} | ({"tensorboard/"} if _has_tensorboard() else set())


# ---------------------------------------------------------------------- files
def test_write_csv_read_csv_round_trip_floats(tmp_path):
    values = [0.1 + 0.2, -1234.5678901234567, 1e-12, 3.0, math.inf, -0.0]
    rows = [{"step": i, "value": v, "other": -v} for i, v in enumerate(values)]
    rows.append({"step": 99, "value": math.nan, "other": 1})
    path = write_csv(tmp_path / "deep" / "a.csv", ["step", "value", "other"], rows)
    assert path.read_text().splitlines()[0] == "step,value,other"
    back = read_csv(path)
    assert [r["step"] for r in back] == [0, 1, 2, 3, 4, 5, 99] and all(
        isinstance(r["step"], float) for r in back
    )
    assert [r["value"] for r in back[:-1]] == values  # exactly, not approximately
    assert [r["other"] for r in back[:-1]] == [-v for v in values]
    assert math.isnan(back[-1]["value"])
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.csv"]  # no temporary file left
    assert read_csv(tmp_path / "missing.csv") == []


def test_write_json_is_atomic(tmp_path):
    path = write_json(tmp_path / "a.json", {"b": 1, "a": [1.5, None]})
    assert read_json(path) == {"a": [1.5, None], "b": 1}
    assert path.read_text().startswith('{\n  "a"')  # sorted, indented
    with pytest.raises(TypeError):
        write_json(path, {"a": object()})  # fails before anything is written
    assert read_json(path) == {"a": [1.5, None], "b": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    assert read_json(tmp_path / "missing.json") is None


def test_run_directory_paths(tmp_path):
    run = RunDirectory(tmp_path / "r")
    assert run.last == tmp_path / "r" / "checkpoints" / "last.pt"
    assert run.final == tmp_path / "r" / "checkpoints" / "final.pt"
    names = {
        run.config_json: "config.json",
        run.run_json: "run.json",
        run.evaluations_csv: "evaluations.csv",
        run.episodes_csv: "episodes.csv",
        run.learning_curve_png: "learning_curve.png",
        run.final_evaluation_json: "final_evaluation.json",
        run.rollout_mp4: "rollout.mp4",
        run.tensorboard: "tensorboard",
        run.checkpoints: "checkpoints",
    }
    assert all(path == tmp_path / "r" / name for path, name in names.items())
    assert repr(run) == f"RunDirectory({str(tmp_path / 'r')!r})"


def test_start_refuses_an_existing_run_unless_resuming(tmp_path):
    config = toy_config()
    run = RunDirectory(tmp_path)
    run.start(config, {"seed": 1}, resume=False)
    assert run.checkpoints.is_dir() and Config.from_dict(read_json(run.config_json)) == config
    assert read_json(run.run_json) == {"seed": 1}
    with pytest.raises(RunDirectoryError, match=r"already holds a run \(config.json, no checkpoint yet\)"):
        run.start(config, {"seed": 2}, resume=False)  # logs of a run killed before its first checkpoint
    run.last.write_bytes(b"a checkpoint")
    with pytest.raises(RunDirectoryError, match=r"already holds a run .*--resume .*another --out") as info:
        RunDirectory(tmp_path).start(config, {"seed": 3}, resume=False)
    assert isinstance(info.value, ValueError)
    assert read_json(run.run_json) == {"seed": 1}
    RunDirectory(tmp_path).start(toy_config(lr=1e-3), {"seed": 4}, resume=True)
    assert read_json(run.run_json) == {"seed": 1}  # a resumed run keeps its run.json
    assert read_json(run.config_json)["lr"] == 1e-3


def test_load_logs_keeps_the_rows_up_to_the_step(tmp_path):
    run = RunDirectory(tmp_path)
    evaluations = [dict.fromkeys(EVAL_FIELDS, 0.5) | {"step": s} for s in (100, 200, 300)]
    episodes = [dict.fromkeys(EPISODE_FIELDS, 1.0) | {"step": 20 * k, "episode": k} for k in range(1, 16)]
    write_csv(run.evaluations_csv, EVAL_FIELDS, evaluations)
    write_csv(run.episodes_csv, EPISODE_FIELDS, episodes)
    run.load_logs(200)
    assert [r["step"] for r in run.evaluations] == [100, 200]
    assert [r["episode"] for r in run.episodes] == list(range(1, 11))
    run.flush()
    assert [r["step"] for r in read_csv(run.evaluations_csv)] == [100, 200]
    assert len(read_csv(run.episodes_csv)) == 10
    RunDirectory(tmp_path / "empty").load_logs(500)  # no logs yet: nothing kept, no error


# ---------------------------------------------------------------------- a finished run
@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """A finished 120-step TargetReach run from the Python API."""
    root = tmp_path_factory.mktemp("toy") / "run"
    agent = RBFDQN(toy_config(total_steps=120), TargetReach(), seed=2)
    agent.learn(120, run_dir=root, progress_bar=False, final_episodes=2)
    return agent, root


def test_learn_writes_exactly_the_files_of_a_run(toy_run):
    agent, root = toy_run
    assert files_under(root) == RUN_FILES  # TargetReach cannot render: no rollout.mp4
    final = read_json(root / "final_evaluation.json")
    assert set(final) == {
        "task",
        "variant",
        "scale",
        "seed",
        "steps",
        "wall_seconds",
        "train_seconds",
        "eval_seconds",
        "final_episodes",
        "final_mean_return",
        "final_std_return",
        "video",
    }
    assert (final["task"], final["variant"], final["scale"], final["seed"]) == (
        "TargetReach-v0",
        "rainbow",
        "quick",
        2,
    )
    assert (final["steps"], final["final_episodes"], final["video"]) == (120, 2, False)
    returns = agent.evaluate(2)  # the same greedy evaluation again
    assert final["final_mean_return"] == returns.mean() and final["final_std_return"] == returns.std()
    assert 0 <= final["eval_seconds"] <= final["wall_seconds"]
    assert final["wall_seconds"] == round(agent.last_clock.elapsed_seconds, 1)
    assert final["train_seconds"] == pytest.approx(final["wall_seconds"] - final["eval_seconds"], abs=0.11)
    assert final["wall_seconds"] >= read_csv(root / "evaluations.csv")[-1]["wall_seconds"] - 0.05
    assert read_json(root / "run.json") == {
        "env_id": "TargetReach-v0",
        "seed": 2,
        "device": "cpu",
        "matmul_precision": agent.online.precision,  # 'auto' as resolved on this CPU
        "cpu": run_dir_module.cpu_model(),
        "cpu_bf16_units": cpu_bf16_units(),
        "torch": torch.__version__,
        "total_steps": 120,
    }
    assert agent.online.precision in ("bf16", "float32") and run_dir_module.cpu_model()


def test_cpu_model_names_the_first_processor_with_its_family_and_model(tmp_path, monkeypatch):
    cpuinfo = tmp_path / "cpuinfo"
    block = "processor\t: {n}\ncpu family\t: 26\nmodel\t\t: {model}\nmodel name\t: AMD EPYC\n\n"
    cpuinfo.write_text(block.format(n=0, model=2) + block.format(n=1, model=9))  # the first block counts
    real_open = open
    fake_open = lambda path, *args, **kwargs: real_open(cpuinfo, *args, **kwargs)  # noqa: E731
    monkeypatch.setattr(run_dir_module, "open", fake_open, raising=False)
    assert run_dir_module.cpu_model() == "AMD EPYC (cpu family 26, model 2)"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Some CPU\n")  # no family or model lines
    assert run_dir_module.cpu_model() == "Some CPU"
    # a first block without a model name: the platform's answer, not the second block's name
    cpuinfo.write_text("processor\t: 0\n\nprocessor\t: 1\nmodel name\t: Second CPU\n")
    monkeypatch.setattr(run_dir_module.platform, "processor", lambda: "from platform")
    assert run_dir_module.cpu_model() == "from platform"


@pytest.mark.parametrize(
    "amx, avx512_bf16, expected",
    [
        (True, True, "AMX and AVX-512 BF16"),
        (False, True, "AVX-512 BF16"),
        (True, False, "AMX"),
        (False, False, "none"),
    ],
)
def test_cpu_bf16_units_names_each_kind_the_cpu_has(monkeypatch, amx, avx512_bf16, expected):
    from rbf_tutorial import networks

    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16)
    networks.cpu_bf16_units.cache_clear()
    try:
        assert networks.cpu_bf16_units() == expected
        assert networks.cpu_has_bf16_units() == (expected != "none")
    finally:
        networks.cpu_bf16_units.cache_clear()  # the next caller sees this CPU again


def test_cli_and_python_api_write_the_same_run(tmp_path, monkeypatch):
    real = run_dir_module.render_rollout

    def short_rollout(agent, path, seed=0, max_steps=1000):  # a 20-step video: the same file, sooner
        return real(agent, path, seed=seed, max_steps=20)

    monkeypatch.setattr(run_dir_module, "render_rollout", short_rollout)
    out = tmp_path / "cli"
    argv = [
        "train",
        "Pendulum-v1",
        "--scale",
        "quick",
        "--steps",
        "200",
        "--out",
        str(out),
        "--final-episodes",
        "2",
    ]
    assert main([*argv, "--quiet"]) == 0
    cli = out / "Pendulum-v1_rainbow_quick_seed0"
    api = tmp_path / "api"
    # --steps sets the config's total_steps (PER's beta anneals over it): the same in Python
    config = dataclasses.replace(preset("Pendulum-v1", "rainbow", "quick"), total_steps=200)
    RBFDQN(config, seed=0).learn(200, run_dir=api, progress_bar=False, final_episodes=2)
    assert files_under(cli) == files_under(api) == RUN_FILES | {"rollout.mp4"}
    assert [r["mean_return"] for r in read_rows(cli / "evaluations.csv")] == [
        r["mean_return"] for r in read_rows(api / "evaluations.csv")
    ]
    assert [r["step"] for r in read_rows(api / "evaluations.csv")] == ["200"]
    timing = {"wall_seconds", "train_seconds", "eval_seconds"}
    cli_final, api_final = read_json(cli / "final_evaluation.json"), read_json(api / "final_evaluation.json")
    assert {k: v for k, v in cli_final.items() if k not in timing} == {
        k: v for k, v in api_final.items() if k not in timing
    }
    assert api_final["video"] is True and api_final["steps"] == 200
    assert read_json(cli / "config.json") == read_json(api / "config.json")
    assert mediapy.read_video(str(cli / "rollout.mp4")).shape[0] == 21  # the reset frame and 20 steps


def test_read_run(toy_run):
    agent, root = toy_run
    run = read_run(root)
    assert run.root == root and run.config == agent.config
    assert run.info["env_id"] == "TargetReach-v0" and run.info["total_steps"] == 120
    assert [r["step"] for r in run.evaluations] == [100, 120]
    assert [r["episode"] for r in run.episodes] == [1, 2, 3, 4, 5, 6]
    assert run.final == read_json(root / "final_evaluation.json")
    np.testing.assert_array_equal(run.curve, [[r["step"], r["mean_return"]] for r in run.evaluations])
    np.testing.assert_array_equal(load_evaluations(root), run.curve)
    curves = load_curves([root, root])
    assert len(curves) == 2 and all(c.shape == (2, 2) for c in curves)
    assert load_evaluations(root / "nothing").shape == (0, 2)


def test_read_run_of_a_folder_that_is_no_run(tmp_path):
    with pytest.raises(RunDirectoryError, match="is not a run directory"):
        read_run(tmp_path)


def _hand_made_run(root, evaluations, final, seed):
    run = RunDirectory(root)
    write_json(run.config_json, preset("Pendulum-v1", "dist_double", "cpu").to_dict())
    write_json(run.run_json, {"env_id": "Pendulum-v1", "seed": seed})
    write_csv(run.evaluations_csv, EVAL_FIELDS, [dict.fromkeys(EVAL_FIELDS, 0) | row for row in evaluations])
    if final is not None:
        write_json(run.final_evaluation_json, final)


def test_summarize_two_runs(tmp_path, toy_run):
    _, toy_root = toy_run
    folder = tmp_path / "runs"
    shutil.copytree(toy_root, folder / "a")
    evaluations = [
        {"step": 2000, "wall_seconds": 10.0, "mean_return": -900.0},
        {"step": 4000, "wall_seconds": 21.5, "mean_return": -149.0},
        {"step": 6000, "wall_seconds": 33.0, "mean_return": -180.0},
    ]
    final = {
        "final_mean_return": -166.66,
        "final_std_return": 12.34,
        "final_episodes": 100,
        "train_seconds": 40.2,
    }
    _hand_made_run(folder / "b", evaluations, final, seed=7)
    _hand_made_run(folder / "c", evaluations[:1], None, seed=8)  # unfinished, never reached
    (folder / "notes").mkdir()  # no evaluations.csv: not a run
    rows = summarize(folder, threshold=-150)
    assert [r["run"] for r in rows] == ["a", "b", "c"]
    for row in rows:
        root = folder / row["run"]
        step, seconds = steps_to_threshold(read_csv(root / "evaluations.csv"), -150)
        assert row["step_to_-150"] == step or (math.isnan(step) and math.isnan(row["step_to_-150"]))
        assert row["seconds_to_-150"] == seconds or (
            math.isnan(seconds) and math.isnan(row["seconds_to_-150"])
        )
        done = read_json(root / "final_evaluation.json")
        assert row["final_mean_return"] == (round(done["final_mean_return"], 1) if done else "")
        assert row["final_std_return"] == (round(done["final_std_return"], 1) if done else "")
    a, b, c = rows
    assert (a["task"], a["variant"], a["scale"], a["seed"], a["steps"]) == (
        "TargetReach-v0",
        "rainbow",
        "quick",
        2,
        120,
    )
    assert (b["task"], b["variant"], b["scale"], b["seed"], b["steps"]) == (
        "Pendulum-v1",
        "dist_double",
        "cpu",
        7,
        6000,
    )
    assert (b["step_to_-150"], b["seconds_to_-150"], b["final_mean_return"]) == (4000, 21.5, -166.7)
    assert math.isnan(c["step_to_-150"]) and c["final_mean_return"] == "" and c["train_seconds"] == ""
    written = read_rows(folder / "summary.csv")
    assert [r["run"] for r in written] == ["a", "b", "c"] and list(written[0]) == list(rows[0])
    assert written[1]["final_mean_return"] == "-166.7" and written[1]["step_to_-150"] == "4000.0"


def test_summarize_an_empty_folder(tmp_path):
    with pytest.raises(RunDirectoryError, match="no run directories"):
        summarize(tmp_path)


def test_steps_to_threshold():
    rows = [
        {"step": 100.0, "wall_seconds": 1.0, "mean_return": -500.0},
        {"step": 200.0, "wall_seconds": 2.5, "mean_return": -200.0},
        {"step": 300.0, "wall_seconds": 4.0, "mean_return": -100.0},
        {"step": 400.0, "wall_seconds": 5.0, "mean_return": -300.0},
    ]
    assert steps_to_threshold(rows, -200.0) == (200.0, 2.5)  # reaching counts (>=)
    assert steps_to_threshold(rows, -150.0) == (300.0, 4.0)
    assert steps_to_threshold(rows, -1000.0) == (100.0, 1.0)
    for never in (steps_to_threshold(rows, 0.0), steps_to_threshold([], -200.0)):
        assert len(never) == 2 and all(math.isnan(x) for x in never)


def test_summary_json_is_plain(tmp_path, toy_run):
    """final_evaluation.json holds plain JSON types (no numpy scalars leak into it)."""
    _, root = toy_run
    final = json.loads((root / "final_evaluation.json").read_text())
    assert all(isinstance(v, (str, int, float, bool)) for v in final.values())
    assert isinstance(final["final_episodes"], int) and isinstance(final["video"], bool)
