"""Diagnostics: each quantity against a brute-force float64 computation, and the callback leaves
the run it measures exactly as it would have been."""

import math

import gymnasium
import numpy as np
import pytest
import torch
from toy_envs import TargetReach, toy_config

from rbf_tutorial import RBFDQN, ConfigError, Diagnostics, preset
from rbf_tutorial.diagnostics import (
    DIAGNOSTIC_FIELDS,
    MAX_MISSING,
    before_termination,
    centroid_stats,
    discounted_returns,
    greedy_episodes,
    horizon,
    measure,
    update_stats,
    value_vs_returns,
)
from rbf_tutorial.run_dir import read_csv


def test_discounted_returns_against_the_double_sum():
    rewards = np.random.default_rng(0).normal(size=37)
    gamma = 0.93
    brute = [sum(gamma**k * rewards[t + k] for k in range(len(rewards) - t)) for t in range(len(rewards))]
    np.testing.assert_allclose(discounted_returns(rewards, gamma), brute, rtol=1e-12)


def test_value_vs_returns_drops_the_steps_a_time_limit_cut_short():
    gamma, rng = 0.9, np.random.default_rng(1)
    # step t misses 0.9^(40 - t) of its return: <= 0.05 while 40 - t >= 29 (log 0.05 / log 0.9 = 28.4)
    cut = {"rewards": rng.normal(size=40), "q": rng.normal(size=40), "terminated": False}
    ended = {"rewards": rng.normal(size=10), "q": rng.normal(size=10), "terminated": True}
    out = value_vs_returns([cut, ended], gamma, max_missing=0.05)
    g_cut = [sum(gamma**k * cut["rewards"][t + k] for k in range(40 - t)) for t in range(12)]
    g_end = [sum(gamma**k * ended["rewards"][t + k] for k in range(10 - t)) for t in range(10)]
    q = np.concatenate([cut["q"][:12], ended["q"]])
    g = np.array(g_cut + g_end)
    assert out["q_mean"] == pytest.approx(q.mean())
    assert out["mc_return_mean"] == pytest.approx(g.mean())
    assert out["q_bias"] == pytest.approx((q - g).mean())
    assert out["q_relative_bias"] == pytest.approx((q - g).mean() / np.abs(g).mean())
    assert out["q_start"] == pytest.approx((cut["q"][0] + ended["q"][0]) / 2)
    assert out["mc_return_start"] == pytest.approx((g_cut[0] + g_end[0]) / 2)
    short = {"rewards": np.ones(5), "q": np.ones(5), "terminated": False}
    assert math.isnan(value_vs_returns([short], gamma, 0.05)["q_bias"])  # nothing left to compare
    with pytest.raises(ConfigError, match="max_missing"):
        value_vs_returns([cut], gamma, max_missing=1.5)


def test_before_termination_against_loops():
    gamma, rng = 0.95, np.random.default_rng(3)
    fell = [dict(rewards=rng.normal(size=n), q=rng.normal(size=n), terminated=True) for n in (120, 30, 60)]
    cut = {"rewards": rng.normal(size=80), "q": rng.normal(size=80), "terminated": False}
    late = {"rewards": rng.normal(size=90), "q": rng.normal(size=90), "terminated": True, "length": 70}
    out = before_termination([*fell, cut, late], gamma, steps_before=(100, 50, 10, 1))
    assert out["terminations"] == 3 and out["steps_before"] == [100, 50, 10, 1]  # not cut, not past its limit
    for i, k in enumerate((100, 50, 10, 1)):
        q, g = [], []
        for e in fell:
            T = len(e["rewards"])
            if T >= k:  # the state k steps before the end: index T - k
                q.append(e["q"][T - k])
                g.append(sum(gamma**j * e["rewards"][T - k + j] for j in range(k)))
        assert out["q"][i] == pytest.approx(np.mean(q)) and out["mc_return"][i] == pytest.approx(np.mean(g))
        gaps = [a - b for a, b in zip(q, g)]
        if len(gaps) > 1:
            mean = sum(gaps) / len(gaps)
            sd = math.sqrt(sum((x - mean) ** 2 for x in gaps) / (len(gaps) - 1))
            assert out["gap_sd"][i] == pytest.approx(sd)
        else:
            assert math.isnan(out["gap_sd"][i])
    assert len([e for e in fell if len(e["rewards"]) >= 100]) == 1  # k = 100: one episode is long enough
    assert math.isnan(before_termination([cut], gamma)["q"][0])


@pytest.fixture(scope="module")
def trained():
    torch.manual_seed(0)
    # float32 products: the checks below recompute Q by another path, exact to rounding
    agent = RBFDQN(toy_config("rainbow", matmul_precision="float32"), TargetReach(), seed=2)
    agent.learn(200, progress_bar=False)
    return agent


def test_greedy_episodes_record_the_greedy_q_and_the_evaluation_returns(trained):
    episodes = greedy_episodes(trained, 3)
    returns = trained.evaluate(3)
    np.testing.assert_allclose([e["rewards"].sum() for e in episodes], returns, rtol=1e-5)
    e = episodes[0]
    assert e["obs"].shape == (20, 2) and e["actions"].shape == (20, 2) and not e["terminated"]
    with torch.no_grad():
        obs = torch.as_tensor(e["obs"], dtype=torch.float32)
        q = trained.online.q(obs, torch.as_tensor(e["actions"]).unsqueeze(1)).squeeze(1).mean(-1)
    np.testing.assert_allclose(e["q"], q.numpy(), rtol=1e-4, atol=1e-5)  # Q of the action taken


def test_episodes_are_played_past_the_time_limit_and_compared_within_it():
    # Pendulum's 200 steps are shorter than the 459-step horizon at gamma 0.99: without playing on
    # past the limit no step would have a return missing less than 1% of its weight
    agent = RBFDQN(preset("Pendulum-v1", "vanilla", "quick"), seed=3)
    gamma, extra = agent.config.gamma, horizon(agent.config.gamma)
    assert extra == 459 and gamma**extra <= MAX_MISSING < gamma ** (extra - 1)
    episodes = greedy_episodes(agent, 2, past_limit=extra)
    assert [len(e["rewards"]) for e in episodes] == [200 + extra] * 2
    assert [e["length"] for e in episodes] == [200, 200] and not episodes[0]["terminated"]
    # within the limit they are the episodes `evaluate` plays
    np.testing.assert_allclose([e["rewards"][:200].sum() for e in episodes], agent.evaluate(2), rtol=1e-5)
    out = value_vs_returns(episodes, gamma)
    g = [[sum(gamma**k * e["rewards"][t + k] for k in range(len(e["rewards"]) - t)) for t in range(200)]
         for e in episodes]  # fmt: skip
    q = np.concatenate([e["q"][:200] for e in episodes])
    assert out["mc_return_mean"] == pytest.approx(np.mean(g), rel=1e-9)
    assert out["q_bias"] == pytest.approx(np.mean(q - np.concatenate(g)), rel=1e-9)
    assert out["mc_return_start"] == pytest.approx((g[0][0] + g[1][0]) / 2, rel=1e-9)
    row = measure(agent, episodes=2)
    assert row["mean_length"] == 200 and math.isfinite(row["q_start"])
    assert row["mean_return"] == pytest.approx(agent.evaluate(2).mean(), rel=1e-5)


class EndsAt15(TargetReach):
    """TargetReach that terminates at its 15th step (and never truncates itself)."""

    def step(self, action):
        obs, reward, _, _, info = super().step(action)
        return obs, reward, self.t >= 15, False, info


def test_an_episode_that_terminates_past_the_limit_is_compared_in_full_within_it():
    gymnasium.register("EndsAt15-v0", entry_point=EndsAt15, max_episode_steps=10)
    try:
        agent = RBFDQN(toy_config("vanilla"), gymnasium.make("EndsAt15-v0"), seed=1)
        gamma = agent.config.gamma
        (episode,) = greedy_episodes(agent, 1)  # past_limit defaults to horizon(gamma), far past 15
        assert len(episode["rewards"]) == 15 and episode["length"] == 10
        assert episode["terminated"] and episode["extended"]
        g = [sum(gamma**k * episode["rewards"][t + k] for k in range(15 - t)) for t in range(10)]
        out = value_vs_returns([episode], gamma)
        assert out["mc_return_mean"] == pytest.approx(np.mean(g), rel=1e-9)  # exact: all 10 kept
        assert out["q_mean"] == pytest.approx(episode["q"][:10].mean(), rel=1e-9)
        row = measure(agent, episodes=1)
        assert row["mean_length"] == 10
        assert row["mean_return"] == pytest.approx(episode["rewards"][:10].sum(), rel=1e-6)
    finally:
        gymnasium.registry.pop("EndsAt15-v0")


def test_an_env_that_cuts_its_own_episodes_is_not_extended_and_says_so():
    agent = RBFDQN(toy_config("vanilla"), TargetReach(), seed=1)  # truncates itself at 20, no TimeLimit
    (episode,) = greedy_episodes(agent, 1)
    assert len(episode["rewards"]) == 20 and episode["length"] == 20 and not episode["extended"]
    with pytest.warns(UserWarning, match="could not be played on past it"):
        measure(agent, episodes=1)


def test_centroid_stats_against_numpy(trained):
    obs = np.random.default_rng(3).uniform(-1, 1, size=(6, 2)).astype(np.float32)
    low, high = trained.action_low.astype(np.float64), trained.action_high.astype(np.float64)
    actions = np.array([low, high, (low + high) / 2, low + 0.005 * (high - low)])
    out = centroid_stats(trained, obs, actions)
    trained.online.locations.eval()
    with torch.no_grad():
        c = trained.online.locations(torch.as_tensor(obs)).double().numpy()  # [6, N, 2]
    spread = np.mean([[c[b, :, d].std() / ((high[d] - low[d]) / 2) for d in range(2)] for b in range(6)])
    assert out["centroid_spread"] == pytest.approx(spread, rel=1e-5)
    near = 0.01 * (high - low)
    on = (c - low <= near) | (high - c <= near)
    assert out["centroids_on_bounds"] == pytest.approx(on.mean())
    assert out["greedy_on_bounds"] == pytest.approx(6 / 8)  # low, high, and the first coordinate pair


def test_update_stats_gradients_match_a_backward_pass_and_leave_no_trace(trained):
    rng_state = torch.random.get_rng_state()
    before = {k: v.clone() for k, v in trained.online.state_dict().items()}
    grads = [None if p.grad is None else p.grad.clone() for p in trained.online.parameters()]
    out = update_stats(trained, rng=np.random.default_rng(7))
    assert torch.equal(torch.random.get_rng_state(), rng_state)
    for p, g in zip(trained.online.parameters(), grads):  # the last update's gradients, untouched
        assert (p.grad is None and g is None) or torch.equal(p.grad, g)
    assert all(torch.equal(v, before[k]) for k, v in trained.online.state_dict().items())

    # by hand: the same batch, a backward pass with the same dropout draw
    index = np.random.default_rng(7).integers(0, len(trained.buffer), size=trained.config.batch_size)
    from rbf_tutorial.replay import Batch

    b = trained.buffer
    batch = Batch(b.obs[index], b.actions[index], b.rewards[index], b.next_obs[index],
                  b.terminated[index], b.steps[index], index)  # fmt: skip
    trained.optimizer.zero_grad(set_to_none=True)
    with torch.random.fork_rng():
        trained.online.train()
        trained.target.locations.eval()
        loss, _ = trained.losses(*trained.batch_tensors(batch))
        loss.backward()
    norm = lambda ps: math.sqrt(sum(float((p.grad.double() ** 2).sum()) for p in ps))  # noqa: E731
    assert out["td_loss"] == pytest.approx(float(loss))
    assert out["grad_norm_values"] == pytest.approx(norm(trained.online.values.parameters()), rel=1e-5)
    assert out["grad_norm_locations"] == pytest.approx(norm(trained.online.locations.parameters()), rel=1e-5)
    trained.optimizer.zero_grad(set_to_none=True)
    size = len(b)
    assert out["terminal_share"] == pytest.approx(b.terminated[:size].mean())
    assert out["max_abs_reward"] == pytest.approx(np.abs(b.rewards[:size]).max())
    clip = trained.config.reward_clip
    assert out["clipped_reward_share"] == pytest.approx((np.abs(b.rewards[:size]) > clip).mean())


@pytest.mark.parametrize("variant", ["vanilla", "rainbow"])
def test_a_run_with_the_callback_is_the_run_without_it(tmp_path, variant):
    def run(callback):
        torch.manual_seed(0)
        agent = RBFDQN(toy_config(variant, eval_every=50), TargetReach(), seed=4)
        agent.learn(200, callback=callback, progress_bar=False)
        return agent.online.state_dict()

    diagnostics = Diagnostics(tmp_path / "d.csv", episodes=2, max_missing=0.9)
    plain, measured = run(None), run(diagnostics)
    for key in plain:
        torch.testing.assert_close(measured[key], plain[key], rtol=0, atol=0, msg=key)
    rows = read_csv(tmp_path / "d.csv")
    assert [r["step"] for r in rows] == [50, 100, 150, 200]
    assert list(rows[0]) == DIAGNOSTIC_FIELDS
    assert all(math.isfinite(r["q_bias"]) and r["grad_norm_values"] > 0 for r in rows)
    # a resumed run's callback keeps the rows before the step it resumes from
    again = Diagnostics(tmp_path / "d.csv", episodes=2, max_missing=0.9)
    assert [r["step"] for r in again.rows] == [50, 100, 150, 200]


def test_chained_callback_still_stops_training():
    agent = RBFDQN(toy_config(eval_every=50), TargetReach(), seed=4)
    diagnostics = Diagnostics(episodes=1, then=lambda a, row: row["step"] < 100)
    agent.learn(200, callback=diagnostics, progress_bar=False)
    assert agent.num_timesteps == 100 and len(diagnostics.rows) == 2


def test_bad_arguments_name_what_is_accepted(trained):
    with pytest.raises(ConfigError, match="episodes must be a positive integer"):
        Diagnostics(episodes=0)
    with pytest.raises(ConfigError, match="max_missing must be a fraction"):
        Diagnostics(max_missing=0.0)
    with pytest.raises(ConfigError, match="n_episodes must be a positive integer"):
        greedy_episodes(trained, 0)
    with pytest.raises(ConfigError, match="past_limit must be a non-negative integer"):
        greedy_episodes(trained, 1, past_limit=-1)
