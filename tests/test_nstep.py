import numpy as np
import pytest

from rbf_tutorial.nstep import NStepAccumulator


def run(episode, n, gamma):
    """episode: list of (reward, terminated, truncated); states are the step numbers."""
    acc, out = NStepAccumulator(n, gamma), []
    for t, (r, term, trunc) in enumerate(episode):
        out += acc.push(np.array([t]), np.array([0.0]), r, np.array([t + 1]), term, trunc)
    return out, acc


def brute(episode, n, gamma):
    """Per start t: sum up to n rewards, stopping at the episode end."""
    out, T = [], len(episode)
    for t in range(T):
        total, k, term = 0.0, 0, False
        for m in range(n):
            if t + m >= T:
                break
            r, te, tr = episode[t + m]
            total += gamma**m * r
            k += 1
            if te or tr:
                term = te
                break
        out.append((t, total, t + k, term, k))
    return out


@pytest.mark.parametrize("n", [1, 3])
def test_termination_inside_the_window(n):
    ep = [(1.0, False, False), (2.0, False, False), (3.0, False, False), (4.0, True, False)]
    out, acc = run(ep, n, 0.5)
    got = [(int(x.obs[0]), x.reward, int(x.next_obs[0]), x.terminated, x.steps) for x in out]
    assert got == pytest.approx(brute(ep, n, 0.5))
    assert len(acc) == 0
    if n == 3:  # hand-computed: from t=2, r=3 + 0.5*4 and no bootstrap
        assert got[2] == (2, 5.0, 4, True, 2)
        assert got[0] == (0, 1 + 0.5 * 2 + 0.25 * 3, 3, False, 3)


def test_truncation_bootstraps_with_the_steps_summed():
    ep = [(1.0, False, False), (1.0, False, False), (1.0, False, True)]
    out, _ = run(ep, 5, 0.9)
    assert [(x.reward, x.terminated, x.steps, int(x.next_obs[0])) for x in out] == pytest.approx(
        [(1 + 0.9 + 0.81, False, 3, 3), (1.9, False, 2, 3), (1.0, False, 1, 3)]
    )


def test_short_tail_and_long_episode_against_brute_force():
    rng = np.random.default_rng(0)
    ep = [(float(r), False, False) for r in rng.normal(size=11)] + [(0.5, True, False)]
    out, _ = run(ep, 4, 0.99)
    got = [(int(x.obs[0]), x.reward, int(x.next_obs[0]), x.terminated, x.steps) for x in out]
    assert got == pytest.approx(brute(ep, 4, 0.99))
    assert [x.steps for x in out[-4:]] == [4, 3, 2, 1]  # the short tail at the episode end


def test_window_waits_until_full():
    acc = NStepAccumulator(3, 0.9)
    assert acc.push([0], [0], 1.0, [1], False, False) == []
    assert acc.push([1], [0], 1.0, [2], False, False) == []
    assert len(acc.push([2], [0], 1.0, [3], False, False)) == 1
    with pytest.raises(ValueError, match="positive"):
        NStepAccumulator(0, 0.9)
