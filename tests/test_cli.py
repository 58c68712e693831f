"""End to end at quick scale for each of the seven tasks: train, evaluate, checkpoint, render."""

import json
import subprocess
import sys

import mediapy
import pytest

from rbf_tutorial.cli import main
from rbf_tutorial.envs import TASKS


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
    ],
)
def test_errors_are_one_readable_line(argv, match):
    proc = subprocess.run([sys.executable, "-m", "rbf_tutorial", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_help_on_each_command():
    for argv in (["--help"], ["train", "--help"], ["evaluate", "--help"], ["render", "--help"]):
        proc = subprocess.run([sys.executable, "-m", "rbf_tutorial", *argv], capture_output=True, text=True)
        assert proc.returncode == 0 and "usage:" in proc.stdout
