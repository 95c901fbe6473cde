"""Fixtures shared by the unit tests (a test module opts in with ``pytestmark``)."""
import pytest
import torch


@pytest.fixture()
def float64():
    """Exact comparisons: run a test with float64 as torch's default dtype."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


@pytest.fixture(scope="module")
def one_thread():
    """Small networks: one thread is faster than two (and the other core may be busy)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
