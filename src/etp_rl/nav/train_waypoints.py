"""Train the learned waypoint predictor on HouseSim's true navigability.

    python -m etp_rl.nav.train_waypoints --world house_default --samples 4096 --epochs 8 \
        --out envs/house_default/waypoint_predictor.pt

Samples random navigable poses in the world's train houses, renders their depth panoramas and labels them with
``HouseSim.navigable_heatmap`` (bool [K,120,12]); reports held-out (val_unseen houses) cell accuracy and F1.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import torch
import torch.nn.functional as F

from etp_rl.nav.waypoints.learned import WaypointNet, depth_input

log = logging.getLogger(__name__)


def make_data(world: str, split: str, n: int, batch: int, seed: int, image_size: int):
    from etp_rl.sim.base import SimSettings  # noqa: PLC0415
    from etp_rl.sim.house import HouseSim  # noqa: PLC0415

    sim = HouseSim(world, batch, SimSettings(image_size=image_size))
    scenes = sim.world.scene_ids(split)
    g = torch.Generator().manual_seed(seed)
    xs, ys = [], []
    for i in range(math.ceil(n / batch)):
        sid = scenes[int(torch.randint(len(scenes), (1,), generator=g))]
        pos = sim.sample_navigable_points(sid, batch, seed=seed * 100003 + i)
        sim.reset([sid] * batch, pos, torch.rand(batch, generator=g) * 2 * math.pi)
        idx = torch.arange(batch)
        _, depth = sim.panorama(idx)
        xs.append(depth_input(depth, sim.settings.depth_max_m))
        ys.append(sim.navigable_heatmap(idx).float())
    return torch.cat(xs)[:n], torch.cat(ys)[:n]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--world", default="house_default")
    p.add_argument("--samples", type=int, default=4096)
    p.add_argument("--val-samples", type=int, default=512)
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.manual_seed(a.seed)
    x, y = make_data(a.world, "train", a.samples, 16, a.seed, a.image_size)
    xv, yv = make_data(a.world, "val_unseen", a.val_samples, 16, a.seed + 1, a.image_size)
    net = WaypointNet()
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    for ep in range(a.epochs):
        perm = torch.randperm(x.shape[0])
        tot = 0.0
        for i in range(0, x.shape[0], a.batch):
            j = perm[i:i + a.batch]
            loss = F.binary_cross_entropy_with_logits(net(x[j]), y[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * j.numel()
        with torch.no_grad():
            pv = net(xv) > 0
            acc = float((pv == yv.bool()).float().mean())
            tp = float((pv & yv.bool()).sum())
            f1 = 2 * tp / max(float(pv.sum() + yv.sum()), 1.0)
        log.info("epoch %d: train BCE %.4f, val_unseen cell accuracy %.3f, F1 %.3f", ep, tot / x.shape[0], acc, f1)
    out = a.out or Path("envs") / a.world / "waypoint_predictor.pt"
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": net.state_dict(), "net_kwargs": {"rows": net.rows, "cols": net.cols, "hidden": net.hidden},
                "val_accuracy": acc, "val_f1": f1, "args": vars(a) | {"out": str(out)}}, out)
    log.info("saved %s", out)


if __name__ == "__main__":
    main()
