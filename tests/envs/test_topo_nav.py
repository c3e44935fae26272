from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from _box_sim import BoxSim, box_episodes, simple_tokenizer
from etp_rl.envs import make_env
from etp_rl.envs.contract import ACTION_MASK, DEPTH_FEATS, EXPERT_ACTION, NODE_MASK, NODE_UID, PAIR_DIST, RGB_FEATS, VIEW_CAND

N_EP = 12


def build(B=4, n=N_EP, seed=0, worker_id=0, num_workers=1, **kw):
    kw.setdefault("max_text_len", 16)
    return make_env({"num_envs": B, **kw}, sim=BoxSim(B), episodes=box_episodes(n, min_dist=5), gt=None,
                    tokenizer=simple_tokenizer, seed=seed, worker_id=worker_id, num_workers=num_workers)


def expert_policy(td):
    return td.set("action", td[EXPERT_ACTION].clone())


def random_policy(gen):
    def pol(td):
        m = td[ACTION_MASK].float()
        return td.set("action", torch.multinomial(m, 1, generator=gen).squeeze(-1))
    return pol


def play_all(env, policy, max_iters=400):
    """Sequential schedule: play until every episode finished; returns {dataset_index: metrics dict}."""
    td = env.reset()
    res = {}
    for _ in range(max_iters):
        out, td = env.step_and_maybe_reset(policy(td))
        done = out["next", "done"].squeeze(-1) & (out["dataset_index"] >= 0)
        for r in done.nonzero().flatten().tolist():
            k = int(out["dataset_index"][r])
            assert k not in res, f"episode {k} played twice"
            res[k] = {m: float(v[r]) for m, v in out["next", "metrics"].items()} | {"reward": float(out["next", "reward"][r])}
        if env.exhausted and not (td["dataset_index"] >= 0).any():
            break
    return res


@pytest.mark.parametrize("stop_rule", ["in_place", "best_stop_node"])
def test_check_env_specs(stop_rule):
    check_env_specs(build(stop_rule=stop_rule))


def test_masks_and_illegal_action_raises():
    env = build()
    td = env.reset()
    m, nm = td[ACTION_MASK], td[NODE_MASK]
    Nv = env.dims.max_visited
    assert m[:, 0].all() and not m[:, 1:1 + Nv].any() and (m <= nm).all()
    assert m.gather(1, td[EXPERT_ACTION][:, None]).all()
    bad = td.clone().set("action", torch.ones(4, dtype=torch.long))  # a visited node: never legal
    with pytest.raises(ValueError, match="illegal action 1 in row 0"):
        env.step(bad)
    for _ in range(10):  # rand_action respects the mask (spec.update_mask)
        a = env.full_action_spec["action"].rand()
        assert td[ACTION_MASK].gather(1, a[:, None]).all()


def test_sequential_every_episode_once_expert_succeeds_and_random_worse():
    res = play_all(build(schedule="sequential"), expert_policy)
    assert sorted(res) == list(range(N_EP))
    sr = sum(r["success"] for r in res.values()) / N_EP
    assert sr >= 0.9
    assert all(r["reward"] > 1.5 for r in res.values() if r["success"])
    stop = play_all(build(schedule="sequential"), lambda td: td.set("action", torch.zeros(4, dtype=torch.long)))
    assert sum(r["success"] for r in stop.values()) / N_EP < sr
    assert all(r["num_steps"] == 1 and r["path_length"] == 0 for r in stop.values())


def test_sharded_workers_cover_the_split_once():
    a = play_all(build(schedule="sequential", worker_id=0, num_workers=2), expert_policy)
    b = play_all(build(schedule="sequential", worker_id=1, num_workers=2), expert_policy)
    assert sorted(list(a) + list(b)) == list(range(N_EP)) and not set(a) & set(b)


def test_partial_reset_only_touches_requested_rows():
    env = build()
    td = env.reset()
    td = env.step(expert_policy(td))["next"]
    ids = td["episode_id"].clone()
    pair = td[PAIR_DIST].clone()
    # TorchRL semantics: rows with _reset False keep the *input* td's values, so pass the full td
    r = env.reset(td.clone().set("_reset", torch.tensor([[True], [False], [False], [True]])))
    assert (r["episode_id"][[1, 2]] == ids[[1, 2]]).all() and (r["episode_id"][[0, 3]] != ids[[0, 3]]).all()
    assert torch.equal(r[PAIR_DIST][[1, 2]], pair[[1, 2]])
    assert (r["graph", "step_ids"][[0, 3]].amax(1) == 1).all()  # fresh maps: one visited node


def test_seeding_is_reproducible_with_waypoint_aug():
    def run(seed):
        env = build(seed=seed, waypoint_aug=True)
        env.set_seed(seed)
        return env.rollout(8, expert_policy, break_when_any_done=False)
    a, b, c = run(3), run(3), run(4)
    assert torch.equal(a["dataset_index"], b["dataset_index"]) and torch.equal(a[PAIR_DIST], b[PAIR_DIST])
    assert torch.equal(a["next", "reward"], b["next", "reward"])
    assert not torch.equal(a["dataset_index"], c["dataset_index"]) or not torch.equal(a[PAIR_DIST], c[PAIR_DIST])


def test_returned_tensors_are_not_reused_buffers():
    env = build()
    td = env.reset()
    td[PAIR_DIST].fill_(7.0)
    out = env.step(expert_policy(env.reset()))
    assert not (out["next", PAIR_DIST] == 7.0).any()


def test_group_mode_slots_share_episodes():
    env = build(B=6, group_size=3)
    td = env.reset()
    ds, gid, eid = td["dataset_index"], td["group_id"], td["episode_id"]
    assert ds[0] == ds[1] == ds[2] and ds[3] == ds[4] == ds[5] and ds[0] != ds[3]
    assert gid[0] == gid[2] and gid[0] != gid[3] and len(set(eid.tolist())) == 6
    # a member resetting alone gets the group's NEXT episode, and so do its partners later
    r = env.reset(td.clone().set("_reset", torch.tensor([[True], [False], [False], [False], [False], [False]])))
    first = int(r["group_id"][0])
    assert first != int(gid[0]) and r["group_id"][1] == gid[1]
    r = env.reset(r.set("_reset", torch.tensor([[False], [True], [True], [False], [False], [False]])))
    assert (r["group_id"][:3] == first).all() and (r["dataset_index"][:3] == r["dataset_index"][0]).all()


def test_rollout_auto_reset_and_truncation():
    env = build(max_steps=3, max_visited=4)
    gen = torch.Generator().manual_seed(0)
    ro = env.rollout(12, random_policy(gen), break_when_any_done=False)
    assert ro.batch_size == torch.Size([4, 12])
    done = ro["next", "done"].squeeze(-1)
    assert done.any()
    # at most 3 decisions per episode: the third observation allows STOP only
    assert (ro["next", "metrics", "num_steps"][done] <= 3).all()
    assert (ro["next", "terminated"] | ro["next", "truncated"]).eq(ro["next", "done"]).all()


class _StickySim(BoxSim):
    """BoxSim whose agents are blocked on every other forward step (collided, no move), first step included."""

    def reset(self, scene_ids, positions, yaws) -> None:
        super().reset(scene_ids, positions, yaws)
        self.blocked_next = torch.ones(self.batch_size, dtype=torch.bool)
        self.collided_steps = torch.zeros(self.batch_size, dtype=torch.long)

    def step(self, idx, actions):
        fw = actions == 1  # MOVE_FORWARD
        stuck = fw & self.blocked_next[idx]
        before = self._pos[idx[stuck]].clone()
        col = super().step(idx, actions) | stuck
        self._pos[idx[stuck]] = before
        self.blocked_next[idx[fw]] = ~self.blocked_next[idx[fw]]
        self.collided_steps.index_add_(0, idx, col.long())
        return col


def test_collision_metric_counts_every_collided_step():
    """The env's ``collisions`` metric is Habitat's count of collided low-level steps (blocked ones included)."""
    sim = _StickySim(4)
    env = make_env({"num_envs": 4, "max_text_len": 16, "schedule": "sequential", "back_algo": "control"}, sim=sim,
                   episodes=box_episodes(4, min_dist=5), gt=None, tokenizer=simple_tokenizer, seed=0)
    td = env.reset()
    traj = env.rollout(env.max_steps + 1, random_policy(torch.Generator().manual_seed(0)), auto_reset=False,
                       tensordict=td, break_when_all_done=True)
    done = traj["next", "done"].squeeze(-1)
    final = traj["next"][torch.arange(4), done.float().argmax(1)]["metrics"]
    n = sim.collided_steps.float()
    assert int((n > 0).sum()) >= 2  # some episodes walked (and bumped)
    assert final["collisions"].tolist() == n.tolist()
    assert env.recorder.collisions.tolist() == sim.collided_steps.tolist()


if __name__ == "__main__":
    pytest.main([__file__])


def test_node_uid_names_each_panorama_capture():
    """Equal ids carry equal panorama rows (what the planner's panorama cache relies on); every capture gets a fresh
    id, also across resets and between two envs of one process; padding slots are 0."""
    env, other = build(B=4, n=N_EP), build(B=4, n=N_EP)
    traj = env.rollout(40, random_policy(torch.Generator().manual_seed(0)), break_when_any_done=False)
    flat = traj.reshape(-1)
    uid, real = flat[NODE_UID], flat[NODE_MASK][:, 1:1 + flat[NODE_UID].shape[1]]
    assert (uid[~real] == 0).all() and (uid[real] > 0).all()
    ids, first = {}, {}
    for row, slot in real.nonzero().tolist():
        u = int(uid[row, slot])
        feats = (flat[RGB_FEATS][row, slot], flat[DEPTH_FEATS][row, slot], flat[VIEW_CAND][row, slot])
        if u in ids:
            assert all(torch.equal(a, b) for a, b in zip(ids[u], feats)), "one id, two different panoramas"
        else:
            ids[u] = feats
            first[u] = row
    assert int(traj["next", "done"].sum()) >= 4, "resets not covered"
    assert len(ids) > 4 * 8  # many captures, each with its own id
    assert not set(ids) & set(other.reset()[NODE_UID][other.reset()[NODE_UID] > 0].tolist())


def test_without_expert_the_rollout_is_the_same_and_expert_action_is_zero():
    """``expert.enabled=false`` (GRPO's rollouts): the expert is not run, nothing else changes."""
    runs = []
    for enabled in (True, False):
        env = build(B=4, expert={"enabled": enabled})
        runs.append(env.rollout(12, random_policy(torch.Generator().manual_seed(3)), break_when_any_done=False))
    a, b = runs
    assert (b[EXPERT_ACTION] == 0).all() and (b["next", EXPERT_ACTION] == 0).all() and (a[EXPERT_ACTION] > 0).any()
    for key in (("next", "reward"), PAIR_DIST, ACTION_MASK, ("next", "done"), ("next", "metrics", "spl")):
        assert torch.equal(a[key], b[key]), key
