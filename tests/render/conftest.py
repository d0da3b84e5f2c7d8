"""Fixtures for the render tests."""

import pytest
import torch


@pytest.fixture(scope="module")
def one_torch_thread():
    """Run a module's torch work on one thread: on a loaded 2-core machine two OpenMP
    threads make the proxy renderer's small tensor ops 10-30x slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
