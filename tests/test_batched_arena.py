"""The batched arena: its streams are fixed by their seeds (same seeds, same bits; other seeds, another
stream), and a batch of episodes steps each of them exactly as it would step alone."""

import hashlib
import itertools

import numpy as np
import pytest

from mmots.envs import pursuit_evasion_v0
from mmots.envs.batched import BatchedArena
from mmots.registry import load_policy
from mmots.rollout import run_episodes

#: the arenas whose streams are compared: both modes, both layouts, every evader
STREAMS = list(itertools.product(("train", "game"), ("default", "random"), ("static", "avoid", "flee")))


def _team(mode):
    return dict(n_pursuers=2, n_evaders=2) if mode == "train" else dict(n_pursuers=3)


def _feed(h, obs, infos, *rest):
    for a in sorted(obs):
        h.update(a.encode())
        h.update(obs[a].tobytes())
        i = infos[a]
        h.update(np.asarray(i["position"], np.float64).tobytes())
        nums = [i["heading"], i["speed"], i["yaw_rate"], i["clearance"], i["target_distance"], i["captures"]]
        h.update(np.array(nums, np.float64).tobytes())
        h.update(f"{i['target']}{i['captured']}{i['collided']}{i['collided_with']}{i['role']}".encode())
        h.update(np.asarray(i["action"], np.float32).tobytes())
        if "pursuer_positions" in i:
            h.update(np.asarray(i["pursuer_positions"], np.float64).tobytes())
    for d in rest:
        for a in sorted(d):
            h.update(f"{a}{d[a]!r}".encode())


def _env(mode, layout, evader):
    return pursuit_evasion_v0.parallel_env(
        mode=mode, obstacles=layout, evader=evader, max_steps=40, **_team(mode)
    )


def _trace(env, seed, steps=90):
    """A digest of everything ``env`` emits over ``steps`` steps of random and bang-bang pursuer actions,
    reset with ``seed`` first and with the next seed whenever an episode ends."""
    h = hashlib.sha256()
    rng = np.random.default_rng(7)
    _feed(h, *env.reset(seed=seed))
    for k in range(steps):
        if not env.agents:
            seed += 1
            _feed(h, *env.reset(seed=seed))
        acts = {
            a: rng.uniform(-1.2, 1.2, 2).astype(np.float32) for a in env.agents if a.startswith("pursuer")
        }
        if k % 3 == 0:  # bang-bang
            acts = {a: np.sign(v) for a, v in acts.items()}
        obs, rew, te, tr, infos = env.step(acts)
        _feed(h, obs, infos, rew, te, tr)
    return h.hexdigest()


def _records(mode, evader, seeds):
    kw = _team(mode) if mode == "train" else dict(n_pursuers=3, start="fig6", start_jitter=5.0)
    return run_episodes(dict(mode=mode, evader=evader, max_steps=40, **kw), load_policy("scripted"), seeds)


def _same_records(a, b):
    if len(a) != len(b):
        return False
    for r, s in zip(a, b):
        head = ("length", "outcome", "success", "time_to_capture", "min_separation", "agent_ids")
        items = ("returns", "captures", "collided_with", "terminated", "truncated")
        if any(getattr(r, f) != getattr(s, f) for f in (*head, *items)):
            return False
        for d in ("positions", "observations", "actions", "rewards"):
            if any(not np.array_equal(getattr(r, d)[x], getattr(s, d)[x]) for x in r.agent_ids):
                return False
    return True


@pytest.mark.parametrize(("mode", "layout", "evader"), STREAMS)
def test_an_env_stream_is_fixed_by_its_seeds_and_changes_with_them(mode, layout, evader):
    """The PettingZoo ``seed_test`` over many steps and resets: two fresh envs given the same seeds emit the
    same stream to the bit, so does a used env reset with them again, and other seeds give another stream."""
    first, second = _env(mode, layout, evader), _env(mode, layout, evader)
    stream = _trace(first, 0)
    assert _trace(second, 0) == stream
    assert _trace(first, 0) == stream  # reset rebuilds everything a seed decides
    assert _trace(second, 100) != stream


@pytest.mark.parametrize(
    ("mode", "evader"), list(itertools.product(("train", "game"), ("static", "avoid", "flee")))
)
def test_run_episodes_records_are_fixed_by_their_seeds_and_change_with_them(mode, evader):
    records = _records(mode, evader, [0, 1])
    assert _same_records(_records(mode, evader, [0, 1]), records)
    assert not _same_records(_records(mode, evader, [5, 6]), records)


@pytest.mark.parametrize(("mode", "evader"), list(itertools.product(("train", "game"), ("avoid", "flee"))))
def test_a_batch_steps_every_episode_as_it_steps_alone(mode, evader):
    cfg = dict(mode=mode, evader=evader, obstacles="random", max_steps=60, **_team(mode))
    seeds = [3, 4, 5, 6]
    batch = BatchedArena(cfg, len(seeds))
    alone = [BatchedArena(cfg, 1) for _ in seeds]
    for e, s in enumerate(seeds):
        batch.reset(e, seed=s)
        alone[e].reset(0, seed=s)
    rng = np.random.default_rng(0)
    while batch.live.any():
        acts = np.sign(rng.uniform(-1, 1, (len(seeds), batch.m, 2))).astype(np.float32)
        res = batch.step(acts)
        for e in res.episodes.tolist():
            one = alone[e].step(acts[e : e + 1])
            k = res.episodes.tolist().index(e)
            np.testing.assert_array_equal(res.rewards[k], one.rewards[0])
            np.testing.assert_array_equal(res.terminated[k], one.terminated[0])
            np.testing.assert_array_equal(batch.last_obs[e], alone[e].last_obs[0])
            np.testing.assert_array_equal(batch.pos[e], alone[e].pos[0])
            assert batch.infos(e, range(batch.m)).keys() == alone[e].infos(0, range(batch.m)).keys()


def test_a_finished_episode_is_masked_and_can_be_reset_alone():
    arena = BatchedArena(dict(n_pursuers=1, obstacles="empty", evader="static", max_steps=5), 2)
    near = {"start": {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [7.0, 0.0, 0.0]}}
    arena.reset(0, seed=0, options=near)  # captured on the first step
    arena.reset(1, seed=1)
    res = arena.step(np.zeros((2, 2, 2), np.float32))
    assert res.terminated[0].all() and not arena.live[0].any() and arena.live[1].all()
    res = arena.step(np.zeros((2, 2, 2), np.float32))
    assert res.episodes.tolist() == [1]
    arena.reset(0, seed=0, options=near)
    assert arena.step(np.zeros((2, 2, 2), np.float32)).episodes.tolist() == [0, 1]


def test_bad_sizes_and_finished_batches_are_refused():
    with pytest.raises(ValueError, match="n_episodes"):
        BatchedArena(None, 0)
    arena = BatchedArena(dict(max_steps=1), 1)
    with pytest.raises(RuntimeError, match="reset one first"):
        arena.step(np.zeros((1, arena.m, 2), np.float32))
