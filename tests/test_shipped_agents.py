"""Every shipped agent (data/checkpoints/, listed in its manifest.json) loads with RBFDQN.load and, on
evaluation seeds it has never seen, plays within noise of the final evaluation recorded in its run."""

import json
import math
from pathlib import Path

import pytest

from rbf_tutorial import RBFDQN

DATA = Path(__file__).parent.parent / "data"
CHECKPOINTS = DATA / "checkpoints"
MANIFEST = json.loads((CHECKPOINTS / "manifest.json").read_text())
EPISODES = 50
UNSEEN = 900_000  # evaluations use seeds 10_000 + 1_000 * seed + i, training episodes the agent's generator


def test_every_shipped_checkpoint_is_listed_with_its_run():
    assert {p.name for p in CHECKPOINTS.glob("*.pt")} == set(MANIFEST)
    for name, entry in MANIFEST.items():
        assert (DATA / entry["run"] / "final_evaluation.json").is_file(), name
        assert entry["command"].startswith("python -m rbf_tutorial "), name  # how to make it again


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_shipped_agent_plays_like_its_recorded_final_evaluation(name):
    agent = RBFDQN.load(CHECKPOINTS / name, device="cpu")
    final = json.loads((DATA / MANIFEST[name]["run"] / "final_evaluation.json").read_text())
    assert agent.config.task == final["task"] and agent.num_timesteps == final["steps"]
    returns = agent.evaluate(EPISODES, seed=UNSEEN)
    # the two means differ by their evaluation noise: if the file is the agent that was evaluated, both sets
    # of episodes come from one distribution, whose spread the two estimate together (pooled)
    n1, n2 = final["final_episodes"], EPISODES
    # the recorded spread divides by n1 (np.std), the fresh one by n2 - 1: both give sums of squares
    pooled = (n1 * final["final_std_return"] ** 2 + (n2 - 1) * returns.var(ddof=1)) / (n1 + n2 - 2)
    noise = math.sqrt(pooled * (1 / n1 + 1 / n2))
    assert abs(returns.mean() - final["final_mean_return"]) <= 4 * noise, (
        f"{name}: {returns.mean():.1f} on unseen seeds against {final['final_mean_return']:.1f} recorded "
        f"(noise {noise:.1f})"
    )
