import numpy as np
import pytest
import torch

# the tests' networks are small, and one thread keeps the suite from crawling when the other core trains (a
# waiting second thread made greedy episodes 20 times slower: DESIGN.md 8.36); on idle cores not compared
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    np.random.seed(0)
    yield
