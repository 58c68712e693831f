import numpy as np
import pytest

from rbf_tutorial.replay import ReplayBuffer


def test_ring_buffer_overwrites_oldest_and_samples_uniformly():
    buf = ReplayBuffer(5, 2, 1, np.random.default_rng(0))
    for i in range(8):
        slot = buf.add(np.full(2, i), np.array([i]), float(i), np.full(2, i + 1), i == 7, steps=2)
        assert slot == i % 5
    assert len(buf) == 5
    assert sorted(buf.rewards.tolist()) == [3.0, 4.0, 5.0, 6.0, 7.0]
    batch = buf.sample(5000)
    counts = np.bincount(batch.indices, minlength=5)
    assert counts.min() > 900 and counts.max() < 1100
    np.testing.assert_allclose(batch.obs[:, 0], batch.rewards)
    np.testing.assert_allclose(batch.terminated, (batch.rewards == 7).astype(np.float32))
    assert (batch.steps == 2).all()


def test_state_round_trip_and_empty_sample_error():
    buf = ReplayBuffer(4, 1, 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="empty"):
        buf.sample(2)
    for i in range(3):
        buf.add([i], [i], i, [i], False)
    other = ReplayBuffer(4, 1, 1, np.random.default_rng(0))
    other.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(other.rewards, buf.rewards)
    assert (other.position, other.size) == (3, 3)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(2, 1, 1, np.random.default_rng(0)).load_state_dict(buf.state_dict())
