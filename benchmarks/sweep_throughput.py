"""Aggregate training throughput of a sweep on this machine, and what Ray costs per trial.

    python benchmarks/sweep_throughput.py [--variants vanilla rainbow] [--steps 3000]

For each variant (Pendulum-v1, cpu scale), side by side in one run:
- no Ray: one run in this process with two torch threads (`RBFDQN.learn`);
- one trial x two threads: a sweep of one seed, `cpus_per_trial=2`;
- two trials x one thread: a sweep of two seeds, `cpus_per_trial=1`, running at the same time.
Throughput is environment steps per training second (evaluations excluded, from each run's
evaluations.csv), summed over the trials that run together. Ray's cost: seconds from the call to
run_sweep until each trial's run directory appears (Ray start, Tune, the worker, imports), the wall
time of the whole call, and the peak memory (RSS) of Ray's own processes and of a trial's worker.
Writes data/benchmarks/sweep_throughput.csv.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import psutil
import torch

from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.run_dir import read_csv, write_csv
from rbf_tutorial.sweep import Sweep, run_sweep

TASK = "Pendulum-v1"


class MemoryPeak:
    """Peak summed RSS (MB) of Ray's system processes and of the largest trial worker, sampled."""

    def __init__(self):
        self.system, self.worker, self._stop = 0.0, 0.0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            system, worker = 0.0, 0.0
            for proc in psutil.process_iter(["name", "cmdline", "memory_info"]):
                try:
                    text = " ".join(proc.info["cmdline"] or []) or proc.info["name"] or ""
                    rss = proc.info["memory_info"].rss / 2**20
                except (psutil.Error, TypeError, AttributeError):
                    continue
                if "ImplicitFunc" in text or "ray::_run_trial" in text:
                    worker = max(worker, rss)
                elif "ray" in text and ("site-packages/ray" in text or text.startswith("ray::")):
                    system += rss
            self.system, self.worker = max(self.system, system), max(self.worker, worker)
            time.sleep(0.5)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def training_speed(run_dir: Path, steps: int) -> float:
    return steps / read_csv(run_dir / "evaluations.csv")[-1]["train_seconds"]


def no_ray(variant: str, steps: int) -> dict:
    torch.set_num_threads(2)
    with tempfile.TemporaryDirectory() as tmp:
        agent = RBFDQN(preset(TASK, variant, "cpu"), seed=0, device="cpu")
        agent.learn(steps, run_dir=Path(tmp) / "run", progress_bar=False, final_episodes=1, video=False)
        speed = training_speed(Path(tmp) / "run", steps)
    return {"layout": "no Ray, 1 run x 2 threads", "trials": 1, "steps_per_second": round(speed, 1)}


def swept(variant: str, steps: int, seeds: list[int], cpus: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp, MemoryPeak() as memory:
        folder = Path(tmp) / "sweep"
        start = time.time()
        sweep = Sweep(
            tasks=[TASK], variants=[variant], seeds=seeds, scale="cpu", steps=steps, final_episodes=1
        )
        rows = run_sweep(sweep, folder, cpus_per_trial=cpus, num_cpus=2)
        wall = time.time() - start
        assert all(r["status"] == "finished" for r in rows), rows
        runs = [folder / "runs" / r["name"] for r in rows]
        startup = [(r / "run.json").stat().st_mtime - start for r in runs]
        seconds = [read_csv(r / "evaluations.csv")[-1]["train_seconds"] for r in runs]
    return {
        "layout": f"Ray, {len(seeds)} trial(s) x {cpus} thread(s)",
        "trials": len(seeds),
        "steps_per_second": round(len(seeds) * steps / max(seconds), 1),  # they run side by side
        "trial_start_seconds": round(max(startup), 1),
        "sweep_wall_seconds": round(wall, 1),
        "ray_system_rss_mb": round(memory.system),
        "trial_worker_rss_mb": round(memory.worker),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--variants", nargs="+", default=["vanilla", "rainbow"])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--out", default="data/benchmarks/sweep_throughput.csv")
    args = parser.parse_args()
    rows = []
    for variant in args.variants:
        for row in (
            no_ray(variant, args.steps),
            swept(variant, args.steps, [0], cpus=2),
            swept(variant, args.steps, [0, 1], cpus=1),
        ):
            row = {"task": TASK, "variant": variant, "steps": args.steps} | row
            rows.append(row)
            print(row, flush=True)
    fields = list(dict.fromkeys(k for row in rows for k in row))
    write_csv(Path(args.out), fields, rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
