"""The one torch thread manager (`pecan.stack.torch_threads`) and the decode's `one_thread` built
on it: one intra-op thread inside, the caller's setting back afterwards, even after an error."""

from __future__ import annotations

import pytest
import torch

from pecan.base import one_thread
from pecan.stack import torch_threads


@pytest.fixture
def threads():
    """Restore the process's torch thread count after the test."""
    old = torch.get_num_threads()
    yield
    torch.set_num_threads(old)


@pytest.mark.parametrize("start", [1, 2])
def test_one_thread_runs_one_thread_without_gradients_and_restores(threads, start: int) -> None:
    torch.set_num_threads(start)
    with one_thread():
        assert torch.get_num_threads() == 1 and not torch.is_grad_enabled()
    assert torch.get_num_threads() == start and torch.is_grad_enabled()
    with pytest.raises(KeyError), one_thread():
        raise KeyError("a failed decode")
    assert torch.get_num_threads() == start and torch.is_grad_enabled()


def test_torch_threads_sets_and_restores_and_none_leaves_the_setting(threads) -> None:
    torch.set_num_threads(2)
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with torch_threads(None):
        assert torch.get_num_threads() == 2 and torch.is_grad_enabled()
