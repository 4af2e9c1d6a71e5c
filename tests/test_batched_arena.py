"""The batched arena: the PettingZoo env is its one-episode view, bit for bit, and a batch of episodes
steps each of them exactly as it would step alone."""

import hashlib
import itertools

import numpy as np
import pytest

from mmots.envs import pursuit_evasion_v0
from mmots.envs.batched import BatchedArena
from mmots.registry import load_policy
from mmots.rollout import run_episodes

# sha256 prefixes of the env's streams as the single-episode env of main afc736e (before the batched
# arena) produced them on the project machine; ``_trace`` is the stream: 500 steps of random and
# bang-bang pursuer actions, resets with the next seed when an episode ends
GOLDEN = {
    ("train", "default", "static"): "7d70949a82371be0",
    ("train", "default", "avoid"): "025dc0430718527d",
    ("train", "default", "flee"): "61a84cf0a87a8b14",
    ("train", "random", "static"): "2422e7b7a5bee577",
    ("train", "random", "avoid"): "29c5c530c0668256",
    ("train", "random", "flee"): "2602d29bc17e4908",
    ("game", "default", "static"): "81dbaf8fd2d1cc83",
    ("game", "default", "avoid"): "4e50a411d9ea334c",
    ("game", "default", "flee"): "20de5ca39c108a52",
    ("game", "random", "static"): "a829720a1129a846",
    ("game", "random", "avoid"): "8188e63b362940ca",
    ("game", "random", "flee"): "8bec3ccaea025c72",
}
#: the same for ``run_episodes`` with the scripted pursuer on seeds 0, 1, 2 (``_rollout_hash``)
GOLDEN_ROLLOUT = {
    ("train", "static"): "f6799247d7aa8958",
    ("train", "avoid"): "a04b1fb50fc4a86c",
    ("train", "flee"): "0d183ff25309a207",
    ("game", "static"): "8c938d4972c9bfbc",
    ("game", "avoid"): "1544bf5478e7491b",
    ("game", "flee"): "6453a31acf7cd4c7",
}
#: numpy's float64 ``arctan2``/``cos``/``sin`` (the evaders' steering) differ in the last bit from CPU to
#: CPU: those of the project machine (AVX-512 ones, by all signs) against the baseline ``arctan2`` and AVX2
#: ``cos``/``sin`` of an AVX2 AMD EPYC. Where the loops are those of such a machine, the goldens are
#: afc736e's own streams flown there (21 Dec 2026: every env stream equal to the project machine's, one
#: rollout not)
AVX2_LOOPS = ("baseline(X86_V2)", "X86_V3", "X86_V3")
GOLDEN_ROLLOUT_AVX2 = {**GOLDEN_ROLLOUT, ("train", "avoid"): "90cd98911d86bf33"}


def _numpy_loops() -> tuple[str, ...]:
    """The dispatch targets numpy runs float64 ``arctan2``, ``cos`` and ``sin`` on here."""
    try:
        from numpy.lib.introspect import opt_func_info  # numpy >= 2.0
    except ImportError:
        return ()
    info = opt_func_info(func_name="arctan2|cos|sin", signature="float64")
    return tuple(next(iter(info[f].values()))["current"] for f in ("arctan2", "cos", "sin"))


def _golden_rollout() -> dict:
    return GOLDEN_ROLLOUT_AVX2 if _numpy_loops() == AVX2_LOOPS else GOLDEN_ROLLOUT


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


def _trace(mode, layout, evader, steps=500):
    env = pursuit_evasion_v0.parallel_env(
        mode=mode, obstacles=layout, evader=evader, max_steps=120, **_team(mode)
    )
    h = hashlib.sha256()
    rng = np.random.default_rng(7)
    seed = 0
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
    return h.hexdigest()[:16]


def _rollout_hash(mode, evader):
    kw = _team(mode) if mode == "train" else dict(n_pursuers=3, start="fig6", start_jitter=5.0)
    recs = run_episodes(
        dict(mode=mode, evader=evader, max_steps=150, **kw), load_policy("scripted"), [0, 1, 2]
    )
    h = hashlib.sha256()
    for r in recs:
        items = (r.returns, r.captures, r.collided_with, r.terminated, r.truncated)
        head = f"{r.length}{r.outcome}{r.success}{r.time_to_capture}{r.min_separation!r}"
        h.update((head + "".join(str(sorted(d.items())) for d in items)).encode())
        for a in r.agent_ids:
            for d in (r.positions, r.observations, r.actions, r.rewards):
                h.update(d[a].tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize(("mode", "layout", "evader"), list(GOLDEN))
def test_env_streams_are_the_single_episode_env_of_before_to_the_bit(mode, layout, evader):
    assert _trace(mode, layout, evader) == GOLDEN[(mode, layout, evader)]


@pytest.mark.parametrize(("mode", "evader"), list(GOLDEN_ROLLOUT))
def test_run_episodes_records_are_those_of_before_to_the_bit(mode, evader):
    assert _rollout_hash(mode, evader) == _golden_rollout()[(mode, evader)]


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
