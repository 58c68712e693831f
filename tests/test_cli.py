"""End to end at quick scale for each of the seven tasks: train, evaluate, checkpoint, render."""

import argparse
import json
import re
import subprocess
import sys

import mediapy
import pytest

import rbf_tutorial.cli as cli
from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.cli import main
from rbf_tutorial.envs import TASKS
from rbf_tutorial.run_dir import EVAL_FIELDS, RunDirectory, write_csv, write_json


@pytest.mark.parametrize("task", TASKS)
def test_train_evaluate_render_every_task_at_quick_scale(task, tmp_path, capsys):
    out = tmp_path / "runs"
    assert (
        main(["train", task, "--scale", "quick", "--out", str(out), "--final-episodes", "2", "--quiet"]) == 0
    )
    run = out / f"{task}_rainbow_quick_seed0"
    for name in (
        "config.json",
        "evaluations.csv",
        "episodes.csv",
        "learning_curve.png",
        "final_evaluation.json",
        "checkpoints/final.pt",
        "checkpoints/last.pt",
        "rollout.mp4",
    ):
        assert (run / name).is_file(), name
    summary = json.loads((run / "final_evaluation.json").read_text())
    assert summary["steps"] == 400 and summary["final_episodes"] == 2
    video = mediapy.read_video(str(run / "rollout.mp4"))
    assert video.ndim == 4 and video.shape[0] > 1 and video.std() > 1  # frames with content

    capsys.readouterr()
    assert main(["evaluate", str(run / "checkpoints" / "final.pt"), "--episodes", "2"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["task"] == task and result["episodes"] == 2
    assert (
        main(
            [
                "render",
                str(run / "checkpoints" / "final.pt"),
                "--out",
                str(tmp_path / "r.mp4"),
                "--max-steps",
                "30",
            ]
        )
        == 0
    )
    assert mediapy.read_video(str(tmp_path / "r.mp4")).shape[0] == 31 or task in (
        "Hopper-v5",
        "Ant-v5",
        "Humanoid-v5",
    )  # these may fall (terminate) before 30 steps


@pytest.mark.parametrize(
    "argv,match",
    [
        (["train", "Nope-v0"], "no preset for task"),
        (["train", "--variant", "magic"], "unknown variant"),
        (["evaluate", "/no/such/file.pt"], "no checkpoint"),
        (["train", "--set", "learning_rate=1e-3"], "Config has no field 'learning_rate'"),
        (["train", "--set", "lr=1e-3,1e-4"], "train takes one value per field"),
        (["train", "--set", "batch_size=many"], "expected a int"),
    ],
)
def test_errors_are_one_readable_line(argv, match):
    proc = subprocess.run([sys.executable, "-m", "rbf_tutorial", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_train_set_overrides_config_fields_and_names_the_run(tmp_path):
    out = tmp_path / "runs"
    argv = ["train", "Pendulum-v1", "--variant", "vanilla", "--scale", "quick", "--out", str(out)]
    argv += ["--set", "lr=0.001", "--set", "matmul_precision=float32", "--steps", "100"]
    assert main([*argv, "--final-episodes", "1", "--quiet", "--no-video"]) == 0
    (run,) = out.iterdir()
    assert run.name == "Pendulum-v1_vanilla_quick_lr=0.001_matmul_precision=float32_seed0"
    config = json.loads((run / "config.json").read_text())
    assert config["lr"] == 0.001 and config["matmul_precision"] == "float32" and config["total_steps"] == 100


UNSET = dict(task=None, variant=None, scale=None, set=[], seed=None, steps=None)  # train's flags, not given


def test_train_config_remakes_a_recorded_run(tmp_path):
    """`train --config RUN/config.json` trains exactly the recorded Config (not today's preset), under the
    recorded run's name and seed, and plays as the recorded run did."""
    first = tmp_path / "first"
    argv = ["train", "Pendulum-v1", "--variant", "rainbow", "--scale", "quick", "--seed", "3"]
    argv += ["--out", str(first)]
    options = ["--final-episodes", "2", "--quiet", "--no-video"]
    assert main([*argv, "--set", "lr=0.002", *options]) == 0
    (recorded,) = first.iterdir()
    again = tmp_path / "again"
    assert main(["train", "--config", str(recorded / "config.json"), "--out", str(again), *options]) == 0
    (remade,) = again.iterdir()
    assert remade.name == recorded.name == "Pendulum-v1_rainbow_quick_lr=0.002_seed3"
    for name in ("config.json", "run.json"):
        assert json.loads((remade / name).read_text()) == json.loads((recorded / name).read_text()), name
    other = tmp_path / "other"
    argv = [
        "train",
        "--config",
        str(recorded / "config.json"),
        "--seed",
        "4",
        "--steps",
        "50",
        "--out",
        str(other),
    ]
    assert main([*argv, *options]) == 0
    (remade_seed4,) = other.iterdir()
    assert remade_seed4.name == "Pendulum-v1_rainbow_quick_lr=0.002_seed4"
    assert json.loads((remade_seed4 / "run.json").read_text())["seed"] == 4
    assert json.loads((remade_seed4 / "config.json").read_text())["total_steps"] == 50
    # without a run.json beside it the seed comes from the folder's name
    bare = tmp_path / "Pendulum-v1_vanilla_quick_seed7"
    bare.mkdir()
    (bare / "config.json").write_text(json.dumps(preset("Pendulum-v1", "vanilla", "quick").to_dict()))
    args = argparse.Namespace(config=str(bare / "config.json"), **UNSET)
    assert cli._recorded_config(args)[1:] == ("Pendulum-v1_vanilla_quick_seed7", 7)
    for name in ("evaluations.csv", "episodes.csv"):
        rows = [line.split(",") for line in (recorded / name).read_text().splitlines()]
        remade_rows = [line.split(",") for line in (remade / name).read_text().splitlines()]
        returns = [row[3 if name == "evaluations.csv" else 2] for row in rows]
        assert returns == [row[3 if name == "evaluations.csv" else 2] for row in remade_rows], name


def test_train_config_of_a_shipped_run_keeps_its_exploration():
    # data/ant_humanoid_cpu_rates/: epsilon-greedy, made before Ant's preset took Gaussian noise
    run = cli.Path(__file__).parent.parent / "data" / "ant_humanoid_cpu_rates" / "runs"
    path = run / "Ant-v5_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0" / "config.json"
    args = argparse.Namespace(config=str(path), **UNSET)
    config, name, seed = cli._recorded_config(args)
    assert (config.exploration, config.lr, config.total_steps, seed) == ("epsilon", 3e-4, 200_000, 0)
    assert preset("Ant-v5", "rainbow", "cpu").exploration == "gaussian"  # today's preset differs
    assert name == path.parent.name


@pytest.mark.parametrize(
    "extra,match",
    [
        (["--variant", "vanilla"], r"takes the whole Config from .*; leave out --variant"),
        (["Hopper-v5", "--set", "lr=1e-3"], "leave out TASK, --set"),
        (["--scale", "cpu"], "leave out --scale"),
    ],
)
def test_train_config_refuses_preset_flags(tmp_path, extra, match, capsys):
    path = tmp_path / "config.json"
    path.write_text(json.dumps(preset("Pendulum-v1", "vanilla", "quick").to_dict()))
    assert main(["train", "--config", str(path), *extra, "--out", str(tmp_path / "runs")]) == 2
    assert re.search(match, capsys.readouterr().err)
    assert not (tmp_path / "runs").exists()


def test_train_config_names_a_bad_file(tmp_path, capsys):
    assert main(["train", "--config", str(tmp_path / "missing.json")]) == 2
    assert "not a readable JSON file" in capsys.readouterr().err
    (tmp_path / "list.json").write_text("[1, 2]")
    assert main(["train", "--config", str(tmp_path / "list.json")]) == 2
    assert "expected a JSON object of Config fields, got list" in capsys.readouterr().err
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(preset("Pendulum-v1", "vanilla", "quick").to_dict()))
    (run / "run.json").write_text("{not json")
    assert main(["train", "--config", str(run / "config.json")]) == 2
    assert "not a run.json object" in capsys.readouterr().err
    (run / "run.json").write_text(json.dumps({"seed": 3.7}))
    assert main(["train", "--config", str(run / "config.json")]) == 2
    assert "its seed must be an integer, got 3.7" in capsys.readouterr().err
    (tmp_path / "typo.json").write_text(json.dumps({"learning_rate": 1e-3}))
    assert main(["train", "--config", str(tmp_path / "typo.json")]) == 2
    err = capsys.readouterr().err
    assert "typo.json: unknown Config fields ['learning_rate']" in err


def test_help_on_each_command(capsys):
    proc = subprocess.run([sys.executable, "-m", "rbf_tutorial", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage:" in proc.stdout
    commands = ("train", "evaluate", "render", "diagnose", "summarize")
    for argv in ([c, "--help"] for c in commands):
        with pytest.raises(SystemExit) as info:
            main(argv)
        out = capsys.readouterr().out
        assert info.value.code == 0 and out.startswith(f"usage: python -m rbf_tutorial {argv[0]}"), out
        assert "--debug" in out


# ---------------------------------------------------------------------- errors: expected and not
def test_an_unexpected_error_keeps_its_traceback(monkeypatch, capsys):
    def broken(args):
        raise RuntimeError("shape mismatch")

    monkeypatch.setitem(cli.COMMANDS, "evaluate", broken)
    with pytest.raises(RuntimeError, match="shape mismatch"):
        main(["evaluate", "whatever.pt"])
    assert "error:" not in capsys.readouterr().err  # not dressed up as a user error


def test_an_unexpected_error_in_a_subprocess_prints_a_traceback_and_exits_1():
    code = (
        "import rbf_tutorial.cli as c; c.COMMANDS['summarize'] = lambda a: 1 / 0; "
        "raise SystemExit(c.main(['summarize', 'x']))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "ZeroDivisionError" in proc.stderr
    assert not any(line.startswith("error:") for line in proc.stderr.splitlines())


@pytest.mark.parametrize(
    "error,code,expected",
    [
        (
            PermissionError("[Errno 13] Permission denied: 'runs'"),
            2,
            "error: [Errno 13] Permission denied: 'runs'",
        ),
        (
            KeyboardInterrupt(),
            130,
            "interrupted: the last checkpoint and logs are kept; continue with --resume",
        ),
    ],
)
def test_permission_errors_and_interrupts_are_one_line(monkeypatch, capsys, error, code, expected):
    def raising(args):
        raise error

    monkeypatch.setitem(cli.COMMANDS, "summarize", raising)
    assert main(["summarize", "x"]) == code
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert lines == [expected]


def test_debug_prints_the_traceback_and_the_error_line(tmp_path, capsys):
    missing = tmp_path / "missing.pt"
    assert main(["evaluate", str(missing), "--debug"]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert lines[0] == "Traceback (most recent call last):"
    assert any("CheckpointError: no checkpoint at" in line for line in lines)
    assert lines[-1] == f"error: no checkpoint at {missing}"


def test_debug_before_the_command_prints_the_traceback(tmp_path, capsys):
    assert main(["--debug", "evaluate", str(tmp_path / "missing.pt")]) == 2
    assert "Traceback (most recent call last):" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv,names",
    [
        (["train", "--steps", "0"], "argument --steps: expected a positive integer, got '0'"),
        (["train", "--steps", "ten"], "argument --steps: expected a positive integer, got 'ten'"),
        (["train", "--final-episodes", "0"], "argument --final-episodes: expected a positive integer"),
        (["evaluate", "x.pt", "--episodes", "-3"], "argument --episodes: expected a positive integer"),
        (["render", "x.pt", "--max-steps", "0"], "argument --max-steps: expected a positive integer"),
        (["train", "--scale", "huge"], "argument --scale: invalid choice: 'huge'"),
    ],
)
def test_bad_numbers_are_argparse_errors(argv, names, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert names in err and err.startswith("usage:"), err


def test_evaluate_reports_variant_and_scale(tmp_path, capsys):
    from toy_envs import TargetReach, toy_config

    agent = RBFDQN(toy_config("dist_double"), TargetReach(), seed=3)
    path = agent.save(tmp_path / "agent.pt")
    capsys.readouterr()
    assert main(["evaluate", str(path), "--episodes", "2", "--seed", "5"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result == {
        "checkpoint": str(path),
        "task": "TargetReach-v0",
        "variant": "dist_double",
        "scale": "quick",
        "steps": 0,
        "episodes": 2,
        "mean_return": float(agent.evaluate(2, seed=5).mean()),
        "std_return": float(agent.evaluate(2, seed=5).std()),
    }


def test_summarize_prints_the_table_and_writes_it(tmp_path, capsys):
    run = RunDirectory(tmp_path / "runs" / "a")
    write_json(run.config_json, preset("Pendulum-v1", "vanilla", "cpu").to_dict())
    write_csv(
        run.evaluations_csv,
        EVAL_FIELDS,
        [dict.fromkeys(EVAL_FIELDS, 0) | {"step": 2000, "mean_return": -150}],
    )
    assert main(["summarize", str(tmp_path / "runs"), "--threshold", "-160"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("run | task | variant | scale") and "step_to_-160" in out[0]
    assert out[1].startswith("a | Pendulum-v1 | vanilla | cpu")
    assert out[-1] == f"wrote {tmp_path / 'runs' / 'summary.csv'}"
    assert (tmp_path / "runs" / "summary.csv").is_file()
    assert main(["summarize", str(tmp_path / "empty")]) == 2
    assert capsys.readouterr().err.startswith("error: no run directories")


def test_train_diagnostics_and_diagnose_measure_the_same_agent(tmp_path, capsys):
    from rbf_tutorial.diagnostics import DIAGNOSTIC_FIELDS, measure
    from rbf_tutorial.run_dir import read_csv

    out = tmp_path / "runs"
    argv = ["train", "Pendulum-v1", "--variant", "vanilla", "--scale", "quick", "--out", str(out)]
    assert main([*argv, "--diagnostics", "--final-episodes", "1", "--quiet", "--no-video"]) == 0
    (run,) = out.iterdir()
    rows = read_csv(run / "diagnostics.csv")
    assert [r["step"] for r in rows] == [200, 400] and list(rows[0]) == DIAGNOSTIC_FIELDS
    capsys.readouterr()
    csv_out = tmp_path / "d.csv"
    assert main(["diagnose", str(run), "--episodes", "2", "--max-missing", "0.2", "--out", str(csv_out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    agent = RBFDQN.load(run / "checkpoints" / "last.pt")
    agent.load_buffer(run / "checkpoints" / "last.buffer.npz")
    expected = measure(agent, 2, 0.2)
    assert printed["step"] == 400 and printed["q_start"] == pytest.approx(expected["q_start"], abs=1e-3)
    assert printed["terminal_share"] == expected["terminal_share"] == 0.0  # Pendulum never terminates
    assert csv_out.read_text().splitlines()[0] == ",".join(["checkpoint", *DIAGNOSTIC_FIELDS])
    # a second line with --before-termination: Pendulum never terminates, so no episode to read
    assert main(["diagnose", str(run), "--episodes", "2", "--before-termination"]) == 0
    first, second = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert first["step"] == 400 and second["terminations"] == 0
    assert second["steps_before"] == [100, 50, 20, 10, 1]


@pytest.mark.filterwarnings("ignore:TargetReach-v0")  # diagnose: the toy task has no TimeLimit wrapper
def test_evaluate_and_diagnose_use_one_torch_thread_at_quick_scale_unless_told(tmp_path, capsys, monkeypatch):
    import torch
    from toy_envs import TargetReach, toy_config

    path = RBFDQN(toy_config("vanilla"), TargetReach(), seed=0).save(tmp_path / "agent.pt")
    before = torch.get_num_threads()
    calls = []
    monkeypatch.setattr(torch, "set_num_threads", calls.append)  # the process keeps its threads
    assert main(["evaluate", str(path), "--episodes", "1"]) == 0
    assert main(["evaluate", str(path), "--episodes", "1", "--threads", "3"]) == 0
    assert main(["diagnose", str(path), "--episodes", "1", "--max-missing", "0.5"]) == 0
    assert main(["diagnose", str(path), "--episodes", "1", "--max-missing", "0.5", "--threads", "2"]) == 0
    assert calls == [1, 3, 1, 2] and torch.get_num_threads() == before
