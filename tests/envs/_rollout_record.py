"""Fixed-seed house-world TopoNavEnv rollouts reduced to comparable records (``test_house_env_invariance``).

``record(name, **overrides)`` plays one of ``CASES`` (random legal actions from a seeded generator, resets included) and
returns ``{"fingerprint": ..., "steps": [...]}``: per step, every leaf of the step tensordict (small tensors
verbatim, large ones as a SHA-256 of their bytes + dtype + shape), plus the simulator poses, collision counters,
the recorded low-level path and the low-level step count. Bit-identical rollouts give equal records.

``PYTHONPATH=src python tests/envs/_rollout_record.py tests/envs/data/house_env_rollouts.pkl.gz`` writes the
records of every case (gzipped pickle): the golden file (point ``PYTHONPATH`` at another checkout's ``src`` to
record that code).
"""

from __future__ import annotations

import gzip
import hashlib
import pickle
import sys

import torch

from etp_rl.envs import make_env
from etp_rl.envs.contract import ACTION_MASK

# name -> (env config overrides, B, steps, number of episodes from val_unseen)
CASES: dict[str, tuple[dict, int, int, int]] = {
    "teleport": ({"back_algo": "teleport"}, 6, 10, 14),
    "control": ({"back_algo": "control"}, 6, 10, 14),
    "control_noslide_rxr": ({"back_algo": "control", "tryout": True, "sim": {"allow_sliding": False},
                             "expert": {"mode": "rxr"}, "stop_rule": "best_stop_node"}, 4, 10, 10),
    # RxR-CE-like agent (0.18 m, 30 deg) without sliding: forward steps collide, so tryout runs (14 times)
    "control_noslide_tryout": ({"back_algo": "control", "tryout": True,
                                "sim": {"allow_sliding": False, "agent_radius_m": 0.18, "turn_angle_deg": 30.0}},
                               8, 10, 16),
}
_VERBATIM = 128  # tensors with at most this many elements are stored as they are (the rest hashed)


def _digest(t: torch.Tensor) -> str:
    t = t.detach().contiguous()
    h = hashlib.sha256(f"{t.dtype}{tuple(t.shape)}".encode())
    h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _is_uid(key) -> bool:
    """``("graph","node_uid")`` holds process-dependent ids (test_topo_nav checks them): not recorded."""
    return isinstance(key, tuple) and key[-2:] == ("graph", "node_uid")


def _reduce(t: torch.Tensor) -> tuple | str:
    """(dtype, shape, raw bytes) of a small tensor (compact to store, bit-exact to compare), else its digest."""
    t = t.detach().contiguous()
    if t.numel() > _VERBATIM:
        return _digest(t)
    return str(t.dtype), tuple(t.shape), t.view(torch.uint8).numpy().tobytes() if t.numel() else b""


def make_case_env(name: str, **extra):
    over, B, steps, n_eps = CASES[name]
    env = make_env({"split": "val_unseen", "num_envs": B, "schedule": "shuffle", **over, **extra}, max_episodes=n_eps,
                   seed=0)
    return env, steps


def one_thread(fn, *args):
    """``fn(*args)`` with 1 torch thread, as the fixtures were recorded: the perception projections' float sums
    depend on the thread count."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        torch.set_num_threads(threads)


def record(name: str, **extra) -> dict:
    """The records of case ``name``; ``extra`` env config overrides (e.g. ``map_backend="torch"``)."""
    return one_thread(_record, name, extra)


def _record(name: str, extra: dict) -> dict:
    env, steps = make_case_env(name, **extra)
    sim = env.sim
    fp = {"scenes": list(env.episodes.scene_ids), "start": _digest(env.episodes.start_pos),
          "goal": _digest(env.episodes.goal)}
    gen = torch.Generator().manual_seed(0)
    td, out_steps = env.reset(), []
    for _ in range(steps):
        act = torch.multinomial(td[ACTION_MASK].float(), 1, generator=gen).squeeze(-1)
        td = td.set("action", act)
        if env.stop_rule == "best_stop_node":
            td = td.set("stop_score", torch.rand(act.shape, generator=gen))
        out, td = env.step_and_maybe_reset(td)
        rec = {"/".join(k if isinstance(k, tuple) else (k,)): _reduce(out[k])
               for k in out.keys(include_nested=True, leaves_only=True) if not _is_uid(k)}
        rec.update({"sim/pos": _reduce(sim.positions), "sim/yaw": _reduce(sim.yaws),
                    "sim/collisions": _reduce(sim.collision_count), "rec/path": _digest(env.recorder.path),
                    "rec/lengths": _reduce(env.recorder.lengths), "rec/collided": _digest(env.recorder.collided),
                    "ctl/low_level_steps": env.controller.num_low_level_steps})
        out_steps.append(rec)
    return {"fingerprint": fp, "steps": out_steps}


def compare(a: dict, b: dict) -> list[str]:
    """Differences between two records of one case (empty: bit-identical)."""
    diffs = []
    if len(a["steps"]) != len(b["steps"]):
        return [f"{len(a['steps'])} vs {len(b['steps'])} steps"]
    for t, (x, y) in enumerate(zip(a["steps"], b["steps"])):
        if set(x) != set(y):
            diffs.append(f"step {t}: keys differ {sorted(set(x) ^ set(y))}")
        diffs += [f"step {t}: {k}" for k in sorted(set(x) & set(y)) if x[k] != y[k]]
    return diffs


if __name__ == "__main__":
    from _kernels import KEY, kernel_signature

    torch.set_num_threads(1)
    with gzip.open(sys.argv[1], "wb") as f:
        pickle.dump({name: record(name) for name in CASES} | {KEY: kernel_signature()}, f)
