"""The agent: acting, predicting, its own save/load, train/eval modes and the spaces it accepts.
(Training loops: test_trainer.py; checkpoint files: test_checkpoint.py; configs: test_config.py.)"""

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
    toy_config,
)

from rbf_tutorial import RBFDQN, ConfigError, preset
from rbf_tutorial.schedules import epsilon_at


@pytest.mark.parametrize(
    "variant", ["vanilla", "rainbow", "dist_double_dueling_per", "noisy", "nstep", "dueling"]
)
def test_learn_predict_save_load_round_trip(tmp_path, variant):
    config = toy_config(variant)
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


def test_noisy_and_dropout_differ_between_train_and_eval():
    agent = RBFDQN(
        toy_config(variant="dist_double_per_noisy", noisy=True, location_dropout=0.4), TargetReach(), seed=0
    )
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


def test_exploration_none_acts_greedily_with_the_noisy_weights():
    obs = np.random.default_rng(0).uniform(-1, 1, size=(6, 2)).astype(np.float32)
    plain = RBFDQN(toy_config("vanilla", exploration="none"), TargetReach(), seed=0)
    state = plain.rng.bit_generator.state
    for o in obs:  # epsilon would be 1 at step 0: every action would be uniform
        np.testing.assert_array_equal(plain.act(o), plain.act(o, explore=False))
    assert plain.rng.bit_generator.state == state and plain.epsilon == 0.0
    noisy = RBFDQN(toy_config("noisy", exploration="none"), TargetReach(), seed=0)
    acted = np.stack([noisy.act(o) for o in obs])
    noisy.online.values.train(True)  # the same noise draw: noise changes only after an update
    with torch.no_grad():
        expected = noisy.online.greedy(torch.as_tensor(obs))[0].numpy()
    np.testing.assert_allclose(acted, expected, rtol=0, atol=1e-6)
    mean_weights = np.stack([noisy.act(o, explore=False) for o in obs])
    assert np.abs(acted - mean_weights).max() > 1e-3  # parameter noise is what explores


@pytest.mark.parametrize("per_weights", [True, False])
def test_per_weights_switch_applies_or_drops_the_importance_weights(per_weights):
    config = toy_config("per", per_weights=per_weights, learning_starts=64, total_steps=64)
    agent = RBFDQN(config, TargetReach(), seed=0).learn(64, progress_bar=False)
    batches, weights = [], []
    sample, losses = agent.buffer.sample, agent._losses
    agent.buffer.sample = lambda *args: batches.append(sample(*args)) or batches[-1]
    agent._losses = lambda *args: weights.append(args[-1]) or losses(*args)
    before = agent.buffer.tree[np.arange(agent.buffer.size)].copy()
    agent.update()
    changed = agent.buffer.tree[np.arange(agent.buffer.size)] != before
    assert changed.any() and set(np.flatnonzero(changed)) <= set(batches[0].indices)  # priorities still learn
    if per_weights:  # the sampled batch's (N P(i))^-beta / max, as the loss's factors
        assert float(batches[0].weights.min()) < 1.0
        np.testing.assert_array_equal(weights[0].numpy(), batches[0].weights)
    else:
        assert weights == [None]  # sampled by priority, but every sample's loss counts alike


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
        (lambda: RBFDQN(toy_config(task="NoSuchEnv-v9")), "cannot make environment 'NoSuchEnv-v9'"),
        (lambda: RBFDQN(toy_config(), TargetReach(), device="tpu"), "unknown device 'tpu'"),
        (lambda: RBFDQN(toy_config().to_dict(), TargetReach()), "config must be a rbf_tutorial.Config"),
        (lambda: RBFDQN(toy_config(), TargetReach()).evaluate(0), "n_episodes must be a positive integer"),
    ],
)
def test_bad_input_raises_a_named_error(call, match):
    with pytest.raises(ConfigError, match=match):
        call()


@pytest.mark.slow
def test_vanilla_learns_pendulum():
    """Learning check: the cpu preset on Pendulum-v1 clears -400 after its budget (random play scores
    about -1200). Not earlier: seed 0's greedy return passes -140 at 4k steps, dips to -430 to -520
    at 6k (1 and 2 threads) and is back near -130 at 8k and 10k."""
    config = preset("Pendulum-v1", "vanilla", "cpu")
    agent = RBFDQN(config, seed=0).learn(config.total_steps, progress_bar=False)
    returns = agent.evaluate(20)
    assert returns.mean() > -400, returns.mean()


def test_bf16_matmul_precision_is_close_to_float32_and_scoped():
    from rbf_tutorial.networks import cpu_has_bf16_units, matmul_precision

    agent = RBFDQN(
        toy_config(matmul_precision="bf16", value_hidden=(256,), n_centroids=32), TargetReach(), seed=0
    )
    obs = torch.rand(64, 2) * 2 - 1
    actions = torch.rand(64, 5, 2) * torch.tensor([2.0, 5.0]) + torch.tensor([-3.0, 0.0])
    exact = RBFDQN(dataclasses.replace(agent.config, matmul_precision="float32"), TargetReach(), seed=0)
    exact.online.load_state_dict(agent.online.state_dict())
    for net in (agent.online, exact.online):
        net.eval()
    with torch.no_grad():
        q_bf16, q_f32 = agent.online.q(obs, actions), exact.online.q(obs, actions)
        v_bf16, v_f32 = agent.online.values(obs), exact.online.values(obs)
    # the MLPs run with bfloat16 inside: close to float32, not equal; the kernel stays float32. On a
    # CPU without bf16 units (AVX-512 BF16 or AMX) oneDNN has no bf16 kernel and the products stay
    # float32: then the two agree exactly
    difference = (v_bf16 - v_f32).abs().max()
    if cpu_has_bf16_units():
        assert 0 < difference <= 2e-2 * v_f32.abs().max()
    else:
        assert difference == 0
    assert (q_bf16 - q_f32).abs().max() <= 2e-2 * v_f32.abs().max()
    with matmul_precision("bf16"):
        assert torch.backends.mkldnn.matmul.fp32_precision == "bf16"
    before = torch.backends.mkldnn.matmul.fp32_precision
    agent.learn(60, progress_bar=False)  # acting and updates run in bf16 ...
    assert torch.backends.mkldnn.matmul.fp32_precision == before  # ... and leave the setting as it was
    with pytest.raises(ValueError, match="matmul_precision"):
        toy_config(matmul_precision="fp8")


def test_auto_matmul_precision_is_bf16_only_where_the_cpu_has_bf16_units(monkeypatch):
    import rbf_tutorial.networks as networks

    for has_units, expected in ((True, "bf16"), (False, "float32")):
        monkeypatch.setattr(networks, "cpu_has_bf16_units", lambda has=has_units: has)
        agent = RBFDQN(toy_config(matmul_precision="auto"), TargetReach(), seed=0)
        assert agent.online.precision == agent.online.values.precision == expected
        assert agent.online.locations.precision == expected
        with networks.matmul_precision("auto"):
            inside = torch.backends.mkldnn.matmul.fp32_precision
            assert inside in (("bf16",) if has_units else ("none", "ieee"))
    for explicit in ("float32", "bf16"):
        agent = RBFDQN(toy_config(matmul_precision=explicit), TargetReach(), seed=0)
        assert agent.online.precision == explicit
    assert toy_config().matmul_precision == "auto"  # the default


@pytest.mark.parametrize(
    "variant, precision", [("vanilla", "float32"), ("rainbow", "float32"), ("rainbow", "bf16")]
)
def test_compiled_losses_and_greedy_equal_eager(variant, precision):
    """config.compile traces the same functions: the same loss, priorities and greedy actions (up to
    float reassociation, or bf16 rounding), and training runs through it."""
    config = toy_config(variant, matmul_precision=precision, location_dropout=0.0)
    tol = dict(rtol=1e-4, atol=1e-5) if precision == "float32" else dict(rtol=3e-2, atol=3e-2)
    eager = RBFDQN(config, TargetReach(), seed=0)
    compiled = RBFDQN(dataclasses.replace(config, compile=True), TargetReach(), seed=0)
    compiled.online.load_state_dict(eager.online.state_dict())
    compiled.target.load_state_dict(eager.target.state_dict())
    gen = torch.Generator().manual_seed(0)
    obs, next_obs = torch.rand(32, 2, generator=gen) * 2 - 1, torch.rand(32, 2, generator=gen) * 2 - 1
    actions = torch.rand(32, 2, generator=gen) * torch.tensor([2.0, 5.0]) + torch.tensor([-3.0, 0.0])
    rewards, discounts = torch.randn(32, generator=gen), torch.full((32,), 0.99)
    for agent in (eager, compiled):
        agent.online.train()
        agent.target.eval()
    loss, priorities = eager.losses(obs, actions, rewards, next_obs, discounts)
    loss_c, priorities_c = compiled._losses(obs, actions, rewards, next_obs, discounts)
    torch.testing.assert_close(loss_c, loss, **tol)
    torch.testing.assert_close(priorities_c, priorities, **tol)
    before = torch.backends.mkldnn.matmul.fp32_precision
    probe = np.random.default_rng(1).uniform(-1, 1, size=(16, 2)).astype(np.float32)
    if precision == "float32":  # (bf16 rounding may flip near-ties of the argmax)
        np.testing.assert_allclose(compiled.predict(probe)[0], eager.predict(probe)[0], **tol)
    assert torch.backends.mkldnn.matmul.fp32_precision == before
    compiled.learn(60, progress_bar=False)
    assert compiled.num_updates > 0 and np.isfinite(compiled.evaluate(2)).all()
