"""Sweeps on Ray Tune at quick scale: a 2 x 2 grid, a killed and resumed driver, a cluster address,
and every bad grid refused before anything runs."""

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rbf_tutorial import RBFDQN, ConfigError, RunDirectoryError, preset
from rbf_tutorial.report import build_report
from rbf_tutorial.run_dir import read_csv, read_json
from rbf_tutorial.sweep import Sweep, parse_overrides, run_sweep

GRID = dict(tasks=["Pendulum-v1"], variants=["vanilla", "rainbow"], seeds=[0, 1], scale="quick")
CLI_GRID = [
    "--tasks",
    "Pendulum-v1",
    "--variants",
    "vanilla",
    "rainbow",
    "--seeds",
    "0",
    "1",
    "--scale",
    "quick",
]


def sweep_cli(*args, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "rbf_tutorial", "sweep", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,
        **kwargs,
    )


@pytest.fixture(scope="module")
def full_sweep(tmp_path_factory):
    """The uninterrupted 2 x 2 grid, run once for the tests below."""
    folder = tmp_path_factory.mktemp("sweeps") / "full"
    rows = run_sweep(
        Sweep(**GRID, final_episodes=5, threshold=-1500.0, compare=["rainbow", "vanilla"]), folder
    )
    return folder, rows


def test_a_two_by_two_grid_writes_complete_run_directories_and_a_report(full_sweep):
    folder, rows = full_sweep
    assert [r["status"] for r in rows] == ["finished"] * 4, rows
    names = sorted(p.name for p in (folder / "runs").iterdir())
    assert names == sorted(f"Pendulum-v1_{v}_quick_seed{s}" for v in ("vanilla", "rainbow") for s in (0, 1))
    for name in names:
        run = folder / "runs" / name
        for file in ("config.json", "run.json", "evaluations.csv", "episodes.csv", "learning_curve.png"):
            assert (run / file).is_file(), (name, file)
        assert (run / "checkpoints" / "final.pt").is_file()
        final = read_json(run / "final_evaluation.json")
        assert final["steps"] == 400 and final["final_episodes"] == 5
    record = read_json(folder / "sweep.json")
    assert (
        record["grid"]["variants"] == ["vanilla", "rainbow"]
        and record["invocations"][-1]["versions"]["torch"]
    )
    report = build_report(folder)
    assert {(r["variant"], r["seeds"]) for r in report["rows"]} == {("vanilla", 2), ("rainbow", 2)}
    for name in ("summary.csv", "summary.md", "comparison.csv", "curves_Pendulum-v1.png"):
        assert (folder / "report" / name).is_file(), name
    vanilla = next(r for r in report["rows"] if r["variant"] == "vanilla")
    finals = [
        read_json(folder / "runs" / f"Pendulum-v1_vanilla_quick_seed{s}" / "final_evaluation.json")
        for s in (0, 1)
    ]
    assert vanilla["final_mean"] == pytest.approx(sum(f["final_mean_return"] for f in finals) / 2)


def test_a_trial_is_exactly_a_normal_training_run(full_sweep, tmp_path):
    folder, _ = full_sweep
    agent = RBFDQN(preset("Pendulum-v1", "rainbow", "quick"), seed=1).learn(
        400, run_dir=tmp_path / "run", progress_bar=False, final_episodes=5, video=False
    )
    assert agent.num_timesteps == 400
    ours = read_csv(tmp_path / "run" / "evaluations.csv")
    swept = read_csv(folder / "runs" / "Pendulum-v1_rainbow_quick_seed1" / "evaluations.csv")
    assert [r["mean_return"] for r in ours] == [r["mean_return"] for r in swept]


def test_a_killed_driver_resumes_to_the_same_grid(full_sweep, tmp_path):
    folder, rows = full_sweep
    out = tmp_path / "killed"
    # one trial at a time, so that the kill falls between trials or inside one
    driver = sweep_cli(*CLI_GRID, "--final-episodes", "5", "--out", str(out), "--cpus-per-trial", "2")
    deadline = time.time() + 240
    while time.time() < deadline and not list(out.glob("runs/*/final_evaluation.json")):
        time.sleep(0.2)
    assert list(out.glob("runs/*/final_evaluation.json")), "no trial finished in time"
    os.kill(driver.pid, signal.SIGKILL)  # the driver only, as a crash would
    driver.wait()
    unfinished = 4 - len(list(out.glob("runs/*/final_evaluation.json")))
    assert unfinished > 0, "the grid finished before the kill"
    resumed = sweep_cli(
        *CLI_GRID, "--final-episodes", "5", "--out", str(out), "--cpus-per-trial", "2", "--resume"
    )
    output, _ = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, output
    table = {r["name"]: r["final_mean_return"] for r in rows}
    with open(out / "trials.csv") as f:
        resumed_rows = list(csv.DictReader(f))
    assert len(resumed_rows) == 4 and all(r["status"] == "finished" for r in resumed_rows)
    assert {r["name"]: float(r["final_mean_return"]) for r in resumed_rows} == table
    for name in table:
        for log in ("evaluations.csv", "episodes.csv"):
            a, b = read_csv(folder / "runs" / name / log), read_csv(out / "runs" / name / log)
            keep = ("step", "mean_return") if log == "evaluations.csv" else ("step", "episode", "return")
            assert [[r[k] for k in keep] for r in a] == [[r[k] for k in keep] for r in b], (name, log)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_same_grid_runs_on_a_cluster_address(tmp_path):
    port = _free_port()
    ray = Path(sys.executable).with_name("ray")
    head = subprocess.Popen(
        [
            str(ray),
            "start",
            "--head",
            "--block",
            f"--port={port}",
            "--num-cpus=2",
            "--include-dashboard=false",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        # `ray start` turns token authentication on: `ray status` (like the sweep) must send the token
        status = [str(ray), "status", f"--address=127.0.0.1:{port}"]
        env = dict(os.environ, RAY_AUTH_MODE="token")
        deadline = time.time() + 180
        while subprocess.run(status, env=env, capture_output=True).returncode != 0:
            assert time.time() < deadline and head.poll() is None, "the Ray head did not come up"
            time.sleep(2)
        out = tmp_path / "cluster"
        proc = sweep_cli(
            "--tasks",
            "Pendulum-v1",
            "--variants",
            "vanilla",
            "--seeds",
            "0",
            "1",
            "--scale",
            "quick",
            "--final-episodes",
            "2",
            "--out",
            str(out),
            "--address",
            f"127.0.0.1:{port}",
        )
        output, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, output
        assert "2 finished, 0 errored" in output
        assert all(
            (out / "runs" / f"Pendulum-v1_vanilla_quick_seed{s}" / "final_evaluation.json").is_file()
            for s in (0, 1)
        )
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # the head this test started, not a machine-wide `ray stop`
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)


def test_a_crashing_trial_is_reported_and_the_others_finish(tmp_path):
    # lr = 1e12 makes the loss overflow within the first updates: TrainingDiverged in that trial only
    rows = run_sweep(
        Sweep(
            tasks=["Pendulum-v1"],
            variants=["vanilla"],
            seeds=[0],
            scale="quick",
            final_episodes=2,
            overrides={"lr": [2.5e-4, 1e30]},  # only the second trial is set to diverge
        ),
        tmp_path / "crash",
    )
    by_lr = {json.loads(r["overrides"])["lr"]: r for r in rows}
    assert by_lr[1e30]["status"] == "errored" and "TrainingDiverged" in by_lr[1e30]["error"], by_lr
    assert by_lr[2.5e-4]["status"] == "finished", by_lr[2.5e-4]


@pytest.mark.parametrize(
    "grid,match",
    [
        (dict(GRID, variants=["vanilla", "magic"]), "unknown variant"),
        (dict(GRID, tasks=["Nope-v0"]), "no preset for task"),
        (dict(GRID, overrides={"lrr": [1e-3]}), "no field 'lrr'"),
        (dict(GRID, overrides={"lr": ["fast"]}), r"--set lr='fast': expected a float"),
        (dict(GRID, overrides={"n_centroids": [2.5]}), "expected a int"),
        (dict(GRID, overrides={"lr": [-1.0]}), "Config.lr=-1.0 is invalid"),
        (dict(GRID, overrides={"double": [True]}), "chosen by the variants"),
        (dict(GRID, seeds=[]), "seeds list is empty"),
        (dict(GRID, variants=[]), "variants list is empty"),
        (dict(GRID, compare=["rainbow", "dueling"]), "compare must name two"),
    ],
)
def test_bad_grids_are_refused_before_anything_runs(grid, match):
    with pytest.raises(ConfigError, match=match):
        Sweep(**grid)


def test_a_sweep_folder_of_another_grid_or_without_resume_is_refused(tmp_path):
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "sweep.json").write_text(json.dumps({"grid": Sweep(**GRID).to_dict()}))
    with pytest.raises(RunDirectoryError, match="--resume"):
        run_sweep(Sweep(**GRID), folder)
    with pytest.raises(RunDirectoryError, match="another grid"):
        run_sweep(Sweep(**dict(GRID, seeds=[0, 1, 2])), folder, resume=True)


def test_a_resumed_sweep_may_change_what_it_writes_but_not_what_it_runs():
    from rbf_tutorial.sweep import _same_grid

    saved = Sweep(**GRID).to_dict()
    for outputs in (
        dict(diagnostics=True),
        dict(video=True),
        dict(threshold=-200.0, compare=["rainbow", "vanilla"]),
    ):
        assert _same_grid(saved, Sweep(**GRID, **outputs).to_dict())
    for runs in (dict(final_episodes=7), dict(steps=300), dict(overrides={"lr": [1e-3]})):
        assert not _same_grid(saved, Sweep(**GRID, **runs).to_dict())


def test_cli_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('tasks = ["Pendulum-v1"]\nvariants = ["vanilla"\n')
    for argv in (
        [
            "sweep",
            "--out",
            str(tmp_path / "a"),
            "--tasks",
            "Pendulum-v1",
            "--variants",
            "magic",
            "--seeds",
            "0",
        ],
        [
            "sweep",
            "--out",
            str(tmp_path / "b"),
            "--tasks",
            "Pendulum-v1",
            "--variants",
            "vanilla",
            "--seeds",
            "0",
            "--set",
            "lrr=1",
        ],
        ["sweep", str(bad), "--out", str(tmp_path / "c")],
        ["sweep", "--out", str(tmp_path / "d"), "--tasks", "Pendulum-v1"],
    ):
        proc = subprocess.run([sys.executable, "-m", "rbf_tutorial", *argv], capture_output=True, text=True)
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
        assert not (tmp_path / "a").exists()  # nothing ran, nothing was written


def test_overrides_and_sweep_files(tmp_path):
    assert parse_overrides(
        ["lr=1e-4,3e-4", "value_hidden=[64,64],[32]", "grad_clip=null", "td_loss=huber"]
    ) == {
        "lr": [1e-4, 3e-4],
        "value_hidden": [[64, 64], [32]],
        "grad_clip": [None],
        "td_loss": ["huber"],
    }
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["lr"])
    path = tmp_path / "grid.toml"
    path.write_text(
        'tasks = ["Pendulum-v1"]\nvariants = ["vanilla"]\nseeds = [0, 1]\nscale = "quick"\n'
        "[set]\nlr = [1e-4, 3e-4]\n"
    )
    sweep = Sweep.from_file(path)
    assert len(sweep.trials()) == 4
    assert {t.config().lr for t in sweep.trials()} == {1e-4, 3e-4}
    assert sweep.trials()[0].name == "Pendulum-v1_vanilla_quick_lr=0.0001_seed0"
    shipped = Sweep.from_file(Path(__file__).parents[1] / "data" / "sweeps" / "pendulum_cpu.toml")
    assert len(shipped.trials()) == 10


SHIPPED_GRIDS = sorted((Path(__file__).parents[1] / "data" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SHIPPED_GRIDS, ids=[p.stem for p in SHIPPED_GRIDS])
def test_every_shipped_grid_loads(path):
    """A grid in data/sweeps/ that no longer parses or validates (a renamed Config field, a rung off the
    evaluation period) fails here, not hours into a sweep."""
    sweep = Sweep.from_file(path)
    trials = sweep.trials()
    assert trials and len({t.name for t in trials}) == len(trials)
    for trial in trials:
        trial.config()  # every override is a Config field of the right type


# ---------------------------------------------------------------------- points and successive halving
def test_an_override_drops_the_preset_note_on_the_value_it_replaces():
    """A trial at other rates or exploration than Ant's cpu preset does not carry the preset's reasons for
    them in its config.json; notes on values it keeps stay."""

    def trial_extra(**overrides):
        sweep = Sweep(["Ant-v5"], ["rainbow"], [0], "cpu", None, {k: [v] for k, v in overrides.items()})
        return sweep.trials()[0].config().extra

    assert {"rates", "exploration", "sizes", "total_steps"} <= set(trial_extra())
    assert set(trial_extra(lr=1e-5)) == set(trial_extra()) - {"rates"}
    assert set(trial_extra(exploration="epsilon")) == set(trial_extra()) - {"exploration"}
    assert set(trial_extra(batch_size=64, tau=0.01)) == set(trial_extra()) - {"sizes"}
    assert trial_extra(tau=0.01) == trial_extra()
    assert trial_extra(lr=3e-4, exploration="gaussian") == trial_extra()  # the preset's own values
    assert (
        set(trial_extra(n_quantiles=8))
        == set(trial_extra(value_hidden=[64]))
        == set(trial_extra()) - {"sizes"}
    )


def test_points_are_candidates_crossed_with_the_overrides():
    sweep = Sweep(
        **dict(GRID, variants=["vanilla"], seeds=[0]),
        overrides={"tau": [0.01]},
        points=[{}, {"lr": 1e-3}, {"lr": 1e-4, "beta": 2.0}],
    )
    assert [t.overrides for t in sweep.trials()] == [
        {"tau": 0.01},
        {"tau": 0.01, "lr": 1e-3},
        {"tau": 0.01, "lr": 1e-4, "beta": 2.0},
    ]
    assert sweep.trials()[2].candidate == "Pendulum-v1_vanilla_quick_beta=2.0_lr=0.0001_tau=0.01"
    assert sweep.trials()[2].name == sweep.trials()[2].candidate + "_seed0"


@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(points=[{"lr": 1e-3}], overrides={"lr": [1e-4]}), "set both"),
        (dict(points=[{"lrr": 1e-3}]), "no field 'lrr'"),
        (dict(points=[{"double": True}]), "chosen by the variants"),
        (dict(points=["lr=1"]), "points must be a list"),
        (dict(rungs=[300, 200]), "ascend"),
        (dict(rungs=[0]), "positive step counts"),
        (dict(rungs=[400]), "not below the run length 400"),
        (dict(rungs=[200], keep=1.0), "keep must be a fraction"),
        (dict(rungs=[300]), r"not multiples of .* eval_every 200"),
        (dict(rungs=200), "rungs must be a list"),
    ],
)
def test_bad_points_and_rungs_are_refused(changes, match):
    with pytest.raises(ConfigError, match=match):
        Sweep(**GRID, **changes)


def test_rung_score_is_the_mean_over_the_second_half():
    from rbf_tutorial.sweep import rung_score

    rows = [{"step": s, "mean_return": r} for s, r in [(100, -5.0), (200, 1.0), (300, 2.0), (400, 9.0)]]
    assert rung_score(rows, 300) == pytest.approx(1.5)  # steps 200 and 300 (150 < step <= 300)
    assert math.isnan(rung_score(rows[:0], 300))


def test_successive_halving_stops_the_worse_candidates_at_the_rung(tmp_path):
    from rbf_tutorial.sweep import rung_score

    sweep = Sweep(
        tasks=["Pendulum-v1"],
        variants=["vanilla"],
        seeds=[0],
        scale="quick",
        final_episodes=2,
        points=[{}, {"lr": 3e-3}, {"lr": 1e-5, "lr_location": 1e-6}],
        rungs=[200],
        keep=0.34,  # 2 of 3 go on
    )
    folder = tmp_path / "halving"
    rows = {r["name"]: r for r in run_sweep(sweep, folder)}
    trials = sweep.trials()
    scores = {t.name: rung_score(read_csv(folder / "runs" / t.name / "evaluations.csv"), 200) for t in trials}
    worst = min(scores, key=scores.get)
    assert rows[worst]["status"] == "stopped" and rows[worst]["stopped_at"] == 200
    assert not (folder / "runs" / worst / "final_evaluation.json").exists()
    assert read_csv(folder / "runs" / worst / "evaluations.csv")[-1]["step"] == 200
    for name in set(scores) - {worst}:
        assert rows[name]["status"] == "finished"
        assert [r["step"] for r in read_csv(folder / "runs" / name / "evaluations.csv")] == [200, 400]
    with open(folder / "halving.csv", newline="") as f:
        table = list(csv.DictReader(f))
    best_first = sorted(scores.values(), reverse=True)
    assert [float(r["score_at_200"]) for r in table] == pytest.approx(best_first, abs=1e-3)
    assert [r["stopped_at"] for r in table] == ["", "", "200"]
    build_report(folder)
    assert "## Successive halving" in (folder / "report" / "summary.md").read_text()
    assert (folder / "report" / "halving_Pendulum-v1.png").is_file()
    # resuming the finished search runs nothing and keeps the table
    again = {r["name"]: r["status"] for r in run_sweep(sweep, folder, resume=True)}
    assert again == {n: r["status"] for n, r in rows.items()}


def test_an_interrupted_stage_judges_no_rung_and_stops_the_sweep(tmp_path, monkeypatch):
    # Ray Tune answers Ctrl+C by stopping its trials and returning from fit; the sweep must not then
    # promote on the partial runs and go on to the next stage (it did: a new Ray started)
    import rbf_tutorial.sweep as sweep_module

    calls = []
    # a stage cut short at once: nothing ran, nothing failed
    monkeypatch.setattr(sweep_module, "_fit", lambda *args: calls.append(args) or {})
    sweep = Sweep(
        tasks=["Pendulum-v1"],
        variants=["vanilla"],
        seeds=[0],
        scale="quick",
        points=[{}, {"lr": 3e-3}],
        rungs=[200],
    )
    with pytest.raises(KeyboardInterrupt, match="2 trials did not reach the rung at 200 steps"):
        run_sweep(sweep, tmp_path / "cut")
    assert len(calls) == 1  # no second stage
    with open(tmp_path / "cut" / "trials.csv", newline="") as f:
        assert {row["status"] for row in csv.DictReader(f)} == {"unfinished"}


def _fake_trial(folder, name, returns, status, overrides="{}", final=None):
    """A run directory written by hand (config, evaluations at 100, 200, ...; a final evaluation
    when final is given) and its trials.csv row."""
    run = folder / "runs" / name
    run.mkdir(parents=True)
    config = preset("Pendulum-v1", "vanilla", "quick")
    (run / "config.json").write_text(json.dumps(config.to_dict()))
    with open(run / "evaluations.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["step", "wall_seconds", "train_seconds", "mean_return"])
        writer.writerows([[100 * (i + 1), i + 1, i + 0.5, r] for i, r in enumerate(returns)])
    if final is not None:
        (run / "final_evaluation.json").write_text(json.dumps({"final_mean_return": final}))
    return dict(name=name, task="Pendulum-v1", variant="vanilla", overrides=overrides, status=status)


def _write_trials(folder, rows):
    with open(folder / "trials.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_candidate_curves_average_each_candidates_seeds_on_their_common_steps(tmp_path):
    from rbf_tutorial.report import candidate_curves

    rows = [
        _fake_trial(tmp_path, "a0", [-900.0, -500.0, -300.0], "finished", '{"lr": 0.001}'),
        _fake_trial(tmp_path, "a1", [-700.0, -100.0], "unfinished", '{"lr": 0.001}'),
        _fake_trial(tmp_path, "b0", [-1200.0], "stopped"),
    ]
    _write_trials(tmp_path, rows)
    curves = candidate_curves(tmp_path, "Pendulum-v1")
    assert set(curves) == {'vanilla {"lr": 0.001}', "vanilla"}
    steps, returns, stopped = curves['vanilla {"lr": 0.001}']
    assert steps.tolist() == [100, 200] and returns.tolist() == [-800.0, -300.0] and not stopped
    steps, returns, stopped = curves["vanilla"]
    assert steps.tolist() == [100] and returns.tolist() == [-1200.0] and stopped


def test_a_report_lists_unfinished_runs_apart_and_works_before_any_run_finished(tmp_path):
    rows = [
        _fake_trial(tmp_path, "killed", [-900.0, -600.0], "errored"),
        _fake_trial(tmp_path, "stop", [-1e3], "stopped"),
    ]
    _write_trials(tmp_path, rows)
    report = build_report(tmp_path)
    text = (tmp_path / "report" / "summary.md").read_text()
    assert report["rows"] == [] and report["unfinished"] == ["killed"]  # stopped: the halving table's
    assert "No run has finished yet" in text and "| killed | errored | 200 | -600.0 |" in text
    rows.append(_fake_trial(tmp_path, "done", [-400.0, -200.0], "finished", final=-180.0))
    _write_trials(tmp_path, rows)
    report = build_report(tmp_path)
    assert [(r["seeds"], r["final_mean"]) for r in report["rows"]] == [(1, -180.0)]
    assert (
        report["unfinished"] == ["killed"]
        and "## Unfinished runs" in (tmp_path / "report" / "summary.md").read_text()
    )
    # a comparison whose second variant has not finished yet is left out, and the summary says so
    report = build_report(tmp_path, compare=["rainbow", "vanilla"])
    text = (tmp_path / "report" / "summary.md").read_text()
    assert report["comparison"] == [] and "No task has finished runs of both rainbow and vanilla yet" in text
    # a plain folder of run directories (no trials.csv): every run without a final one is unfinished
    (tmp_path / "trials.csv").unlink()
    report = build_report(tmp_path)
    assert report["unfinished"] == ["killed", "stop"]
    assert "| stop | unfinished | 100 | -1000.0 |" in (tmp_path / "report" / "summary.md").read_text()
    with pytest.raises(RunDirectoryError, match="no run directories"):
        build_report(tmp_path / "runs" / "missing")
