"""How much of PER's sampling goes to the transitions just before a fall: python replay_share.py BUFFER.npz

A run's replay buffer at its end (RUN_DIR/checkpoints/last.buffer.npz, written with every checkpoint; not
committed: 25 MB each). Its `priorities` are the sum-tree's leaves, p_i^alpha, so a set of transitions is
drawn in proportion to its share of their sum. The buffer holds the run's 200k transitions in time order
(no wrap-around at this budget), so "within 50 steps before a termination" is read off the indices.
"""

import sys

import numpy as np

for path in sys.argv[1:]:
    z = np.load(path)
    size = int(z["size"])
    leaves, terminated = z["priorities"][:size], z["terminated"][:size].astype(bool)
    assert int(z["position"]) == size, "the buffer wrapped around: its indices are not in time order"
    to_end = np.full(size, np.iinfo(np.int64).max)  # steps to the next termination
    following = np.iinfo(np.int64).max
    for i in range(size - 1, -1, -1):
        following = i if terminated[i] else following
        to_end[i] = following - i if following != np.iinfo(np.int64).max else following
    before = to_end <= 50
    print(
        f"{path}: terminal transitions {terminated.mean():.4f} of the buffer; within 50 steps before one "
        f"{before.mean():.3f} of the buffer, {leaves[before].sum() / leaves.sum():.3f} of the sampling"
    )
