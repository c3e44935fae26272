"""Fixed-seed R2R graph-world TopoNavEnv rollouts reduced to comparable records (the graph env speed-up test).

Same reduction as ``_rollout_record`` (every leaf of every step tensordict, small tensors verbatim, large ones
hashed), for the first val_unseen R2R-CE episodes on the real MP3D graphs. ``PYTHONPATH=src python
tests/envs/_graph_rollout_record.py tests/envs/data/graph_env_rollouts.pkl.gz`` writes the records of every case:
the golden file (point ``PYTHONPATH`` at another checkout's ``src`` to record that code).
"""

from __future__ import annotations

import gzip
import pickle
import sys

import torch

from _rollout_record import _digest, _is_uid, _reduce, compare, one_thread  # noqa: F401  (compare is re-exported for the test)
from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION
from etp_rl.envs.mp3d_graph import load_graph_split, make_r2r_graph_env

# name -> (make_r2r_graph_env overrides, B, steps, number of val_unseen episodes, policy)
CASES: dict[str, tuple[dict, int, int, int, str]] = {
    "teleport_random": ({}, 8, 40, 30, "random"),
    "control_aug_random": ({"back_algo": "control", "waypoint_aug": True, "waypoint_noise_m": 0.3,
                            "waypoint_dropout": 0.2}, 8, 40, 30, "random"),
    "expert": ({}, 16, 30, 40, "expert"),
}


def record(name: str, **extra) -> dict:
    """The records of case ``name``; ``extra`` env overrides (e.g. ``map_backend="torch"``)."""
    return one_thread(_record, name, extra)


def _record(name: str, extra: dict) -> dict:
    over, B, steps, n_eps, policy = CASES[name]
    es, _ = load_graph_split("val_unseen", limit=n_eps)
    env = make_r2r_graph_env("val_unseen", B, episodes=es, schedule="shuffle", seed=0, **over, **extra)
    sim = env.sim
    fp = {"scenes": list(es.scene_ids), "start": _digest(es.start_pos), "goal": _digest(es.goal)}
    gen = torch.Generator().manual_seed(0)
    td, out_steps = env.reset(), []
    for _ in range(steps):
        if policy == "expert":
            act = td[EXPERT_ACTION]
        else:
            act = torch.multinomial(td[ACTION_MASK].float(), 1, generator=gen).squeeze(-1)
        td = td.set("action", act)
        out, td = env.step_and_maybe_reset(td)
        rec = {"/".join(k if isinstance(k, tuple) else (k,)): _reduce(out[k])
               for k in out.keys(include_nested=True, leaves_only=True) if not _is_uid(k)}
        rec.update({"sim/pos": _reduce(sim.positions), "sim/yaw": _reduce(sim.yaws),
                    "rec/path": _digest(env.recorder.path), "rec/lengths": _reduce(env.recorder.lengths)})
        out_steps.append(rec)
    return {"fingerprint": fp, "steps": out_steps}


if __name__ == "__main__":
    from _kernels import KEY, kernel_signature

    torch.set_num_threads(1)
    with gzip.open(sys.argv[1], "wb") as f:
        pickle.dump({name: record(name) for name in CASES} | {KEY: kernel_signature()}, f)
