"""Run by torchrun in tests/stages/test_distributed.py: SFT on the box world, then dump a parameter checksum."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch
import torch.distributed as dist

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _box_world import box_cfg  # noqa: E402

from etp_rl.runtime.distributed import rank  # noqa: E402
from etp_rl.stages import sft  # noqa: E402

out = Path(sys.argv[1])
torch.set_num_threads(1)
captured = {}
orig = sft.make_optimizer


def capture(model, **kw):
    captured["model"] = model
    return orig(model, **kw)


sft.make_optimizer = capture
cfg = box_cfg("sft", out / "run", "sft.num_iters=2", "sft.num_envs=4", "sft.eval_every=2", "sft.eval_episodes=2",
              "sft.optim.lr=1e-2", "sft.teacher_initial=0.0", *sys.argv[2:])  # extra overrides, e.g. device=cuda
sft.run(cfg)
params = torch.cat([p.detach().flatten() for p in captured["model"].parameters()])
(out / f"rank{rank()}.json").write_text(json.dumps({"sum": float(params.double().sum()),
                                                    "abs": float(params.double().abs().sum()),
                                                    "world": int(os.environ.get("WORLD_SIZE", 1)),
                                                    "backend": str(dist.get_backend()),
                                                    "device": str(next(captured["model"].parameters()).device)}))
