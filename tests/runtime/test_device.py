"""The root ``device`` setting: values, errors, torchrun ranks, the CUDA precision guard, CPU checkpoints."""

from __future__ import annotations

from collections import OrderedDict

import pytest
import torch

from etp_rl.runtime import device as dev
from etp_rl.runtime.device import precision_for_device, resolve_device, to_cpu


@pytest.fixture
def fake_gpus(monkeypatch):
    """Pretend this machine has ``n`` GPUs (only the availability calls; nothing is put on them)."""

    def make(n: int):
        monkeypatch.setattr(torch.cuda, "is_available", lambda: n > 0)
        monkeypatch.setattr(torch.cuda, "device_count", lambda: n)
        monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)

    return make


def test_cpu_and_auto_without_gpu(fake_gpus, monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    fake_gpus(0)
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device(None) == torch.device("cpu")
    assert resolve_device(" CPU ") == torch.device("cpu")
    with pytest.raises(ValueError, match=r"device='cuda' asks for CUDA.*no GPU"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match=r"device='cuda:0' asks for CUDA"):
        resolve_device("cuda:0")


@pytest.mark.parametrize("bad", ["gpu", "cuda:", "cuda:x", "mps", "cuda0", ""])
def test_bad_values_name_the_key_and_the_choices(bad):
    with pytest.raises(ValueError, match=r"device=.* is not a device; allowed: auto \| cpu \| cuda \| cuda:N"):
        resolve_device(bad)


def test_gpu_choices(fake_gpus, monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    fake_gpus(2)
    assert resolve_device("auto") == torch.device("cuda", 0)
    assert resolve_device("cuda") == torch.device("cuda", 0)
    assert resolve_device("cuda:1") == torch.device("cuda", 1)
    with pytest.raises(ValueError, match=r"GPU 2 does not exist \(2 visible"):
        resolve_device("cuda:2")


def test_torchrun_ranks_take_their_local_gpu(fake_gpus, monkeypatch):
    fake_gpus(2)
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert resolve_device("cuda") == torch.device("cuda", 1)
    assert resolve_device("auto") == torch.device("cuda", 1)
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(ValueError, match="every rank on one GPU"):
        resolve_device("cuda:0")
    monkeypatch.setenv("LOCAL_RANK", "2")
    with pytest.raises(ValueError, match="GPU 2 does not exist"):
        resolve_device("cuda")


def test_cpu_only_bf16_paths_become_autocast_on_cuda():
    cfg = {"hidden_size": 32, "bf16_inference": True, "bf16_training": True, "autocast_bf16": False}
    assert precision_for_device(cfg, torch.device("cpu")) is cfg  # the CPU keeps its speed paths
    gpu = precision_for_device(cfg, torch.device("cuda", 0))
    assert gpu == {"hidden_size": 32, "bf16_inference": False, "bf16_training": False, "autocast_bf16": True}
    plain = {"autocast_bf16": False, "bf16_inference": False}
    assert precision_for_device(plain, torch.device("cuda", 0)) is plain  # fp32 stays fp32


def test_to_cpu_keeps_structure_and_cpu_tensors():
    sd = OrderedDict(w=torch.ones(2))
    sd._metadata = {"": {"version": 1}}
    payload = {"model": sd, "opt": {"state": {0: {"step": torch.tensor(3.0)}}, "param_groups": [{"lr": 1e-3}]},
               "rng": (3, (1, 2), None), "n": 5}
    out = to_cpu(payload)
    assert type(out["model"]) is OrderedDict and out["model"]._metadata == {"": {"version": 1}}
    assert out["model"]["w"] is sd["w"]  # CPU tensors are not copied
    assert out["opt"]["state"][0]["step"] is payload["opt"]["state"][0]["step"]
    assert out["rng"] == (3, (1, 2), None) and out["n"] == 5 and out["opt"]["param_groups"] == [{"lr": 1e-3}]


def test_to_cpu_moves_other_devices():
    t = torch.ones(3, device="meta")  # a non-CPU tensor without a GPU: its move is what is checked
    moved = []
    orig = torch.Tensor.cpu

    def spy(self, *a, **k):
        moved.append(self.device.type)
        return torch.zeros(self.shape) if self.device.type == "meta" else orig(self, *a, **k)

    torch.Tensor.cpu = spy
    try:
        out = to_cpu({"a": [t]})
    finally:
        torch.Tensor.cpu = orig
    assert moved == ["meta"] and out["a"][0].device.type == "cpu"


def test_cap_threads(monkeypatch):
    before = torch.get_num_threads()
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    try:
        dev.cap_threads(1)
        assert torch.get_num_threads() == 1
        import os

        assert os.environ["OMP_NUM_THREADS"] == "1"
        dev.cap_threads(None)  # no cap: unchanged
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
