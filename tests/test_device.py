"""hairlib.device: the device comes from the config, and the workflow's gpu resource."""

from __future__ import annotations

import os

import pytest
import torch

from hairlib import device as hd


def test_resolve_device_from_the_config_string():
    assert hd.resolve_device("cpu") == torch.device("cpu")
    if not torch.cuda.is_available():
        assert hd.resolve_device("auto") == torch.device("cpu")


def test_gpu_slots_do_not_serialise_cpu_jobs(monkeypatch):
    monkeypatch.setattr(hd, "gpu_count", lambda: 0)
    assert hd.gpu_slots() == max(1, os.cpu_count() or 1)
    monkeypatch.setattr(hd, "gpu_count", lambda: 3)
    assert hd.gpu_slots() == 3


def test_configure_torch_sets_threads():
    before = torch.get_num_threads()
    try:
        assert hd.configure_torch("cpu", 1) == torch.device("cpu")
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("bad", ["gpu", "cuda:x"])
def test_bad_device_string_is_named(bad):
    with pytest.raises((ValueError, RuntimeError), match=bad.split(":")[0]):
        hd.resolve_device(bad)
