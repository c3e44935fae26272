"""TopoNavEnv on the real MP3D graphs (env=r2r_graph): specs, the expert reaches the goal, STOP-at-once fails."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from etp_rl.envs.contract import EPISODE_ID, EXPERT_ACTION
from etp_rl.envs.mp3d_graph import load_graph_split, make_r2r_graph_env
from etp_rl.nav.graph_controller import GraphController
from etp_rl.paths import data_root

ROOT = data_root()
pytestmark = pytest.mark.skipif(
    not (ROOT / "r2r_ce" / "R2R_VLNCE_v1-3_preprocessed" / "val_unseen" / "val_unseen_gt.json.gz").is_file(),
    reason=f"real R2R-CE / MP3D data absent under {ROOT}; see docs/data.md §1",
)
N = 16


@pytest.fixture(scope="module")
def episodes():
    es, rep = load_graph_split("val_unseen", limit=N)
    assert rep.n_skipped == 0
    return es


def _play(env, policy) -> dict[str, torch.Tensor]:
    td = env.reset()
    rows, seen = [], set()
    for _ in range(200):
        td["action"] = policy(td)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        done = nxt["done"].squeeze(-1) & (nxt[EPISODE_ID] >= 0)
        for i in done.nonzero().flatten().tolist():
            if int(nxt[EPISODE_ID][i]) not in seen:
                seen.add(int(nxt[EPISODE_ID][i]))
                rows.append({k: float(v[i]) for k, v in nxt["metrics"].items()})
        if len(rows) == N:
            break
    return {k: torch.tensor([r[k] for r in rows]) for k in rows[0]}


def test_specs_and_graph_controller(episodes):
    env = make_r2r_graph_env("val_unseen", 4, episodes=episodes, schedule="sequential")
    assert isinstance(env.controller, GraphController)
    check_env_specs(env)


def test_expert_succeeds_and_stop_at_once_does_not(episodes):
    env = make_r2r_graph_env("val_unseen", 8, episodes=episodes, schedule="sequential")
    m = _play(env, lambda td: td[EXPERT_ACTION])
    assert len(m["success"]) == N
    assert m["success"].mean() == 1.0 and (m["distance_to_goal"] < 1.5 + 1e-4).all()
    assert (m["spl"] > 0.8).all() and (m["ndtw"] > 0.5).all()
    env = make_r2r_graph_env("val_unseen", 8, episodes=episodes, schedule="sequential")
    s = _play(env, lambda td: torch.zeros(td.shape[0], dtype=torch.long))
    # stopping at the start succeeds only where the start is within 3 m of the goal (graph geodesic)
    start_to_goal = episodes.shortest[:N]
    assert s["success"].sum() == (start_to_goal <= 3.0).sum()
    assert torch.allclose(s["path_length"], torch.zeros(N))


def test_make_env_dispatch():
    from etp_rl.envs import make_env

    env = make_env({"name": "r2r_graph", "split": "val_unseen", "num_envs": 2, "waypoints": {"predictor": "graph_oracle"},
                    "max_ghosts": 64, "graph": {"limit": 4}, "schedule": "sequential"})
    td = env.reset()
    assert td[EXPERT_ACTION].shape == (2,) and isinstance(env.controller, GraphController)


if __name__ == "__main__":
    pytest.main([__file__])
