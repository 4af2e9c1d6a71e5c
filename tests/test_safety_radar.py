"""The teammate-aware safety filter (mmots.safety.radar): the barrier holds, exact kinematics, minimal change,
decentralised, the infos it needs refused where they are not served, the shipped ``default`` flight."""

from __future__ import annotations

import numpy as np
import pytest

from mmots.envs import ArenaConfig
from mmots.envs.batched import INFO_KEYS, BatchedArena
from mmots.policy import ConstantPolicy, FunctionPolicy, Policy, RandomPolicy, check_infos
from mmots.registry import load_policy
from mmots.rollout import run_episodes
from mmots.safety import RadarFilterConfig, RadarFiltered

SCENE = dict(mode="game", n_pursuers=2, obstacles="empty", evader="static", max_steps=80)
FULL_AHEAD = (1.0, 0.0)
HEAD_ON = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [40.0, 0.0, np.pi], "evader_0": [0.0, 150.0, 0.0]}


def _fly(policy, start, seeds=(0,), **arena):
    return run_episodes({**SCENE, **arena}, policy, list(seeds), options={"start": start})


def _min_pair_distance(rec, names):
    best = np.inf
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            p, q = rec.positions[names[a]], rec.positions[names[b]]
            n = min(len(p), len(q))
            best = min(best, float(np.hypot(*(p[:n] - q[:n]).T).min()))
    return best


def test_head_on_pursuers_keep_the_safe_distance_behind_the_filter():
    assert _fly(ConstantPolicy(FULL_AHEAD), HEAD_ON)[0].collided["pursuer_0"]  # the scene is a collision bare
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD))
    rec = _fly(filt, HEAD_ON)[0]
    assert not any(rec.collided.values())
    cfg = ArenaConfig()
    assert _min_pair_distance(rec, ["pursuer_0", "pursuer_1"]) >= cfg.safe_distance + cfg.uav_radius
    assert filt.interventions > 0 and filt.infeasible == 0


def test_random_crowded_teams_never_collide_with_each_other():
    # four pursuers 14 m apart flying uniform random actions: the hardest teammates a filter can have
    start = {f"pursuer_{i}": [14.0 * i, 0.0, 1.3 * i] for i in range(4)}
    start["evader_0"] = [0.0, 180.0, 0.0]
    bare = _fly(RandomPolicy(), start, seeds=range(8), n_pursuers=4, max_steps=120)
    assert sum(r.collided_with[a] == "uav" for r in bare for a in r.pursuers) > 0
    filt = RadarFiltered(RandomPolicy())
    recs = _fly(filt, start, seeds=range(8), n_pursuers=4, max_steps=120)
    assert not any(r.collided[a] for r in recs for a in r.pursuers)
    assert filt.infeasible == 0 and filt.interventions > 0


def test_full_speed_at_a_wall_stops_in_time():
    start = {
        "pursuer_0": [280.0, 0.0, 0.0],
        "pursuer_1": [-250.0, 100.0, np.pi / 2],
        "evader_0": [-250, -150, 0],
    }
    assert _fly(ConstantPolicy(FULL_AHEAD), start)[0].collided_with["pursuer_0"] == "wall"
    rec = _fly(RadarFiltered(ConstantPolicy(FULL_AHEAD)), start)[0]
    assert not any(rec.collided.values())


def test_the_prediction_is_the_arenas_own_kinematics():
    # one step of a known action from a moving state: the filter's displacement equals the arena's
    cfg = ArenaConfig(**SCENE)
    arena = BatchedArena(cfg, 1)
    arena.reset(0, seed=0, options={"start": HEAD_ON})
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD), RadarFilterConfig.from_arena(cfg))
    for u in ([1.0, 0.0], [0.3, -0.7], [1.0, 1.0]):
        info = arena.infos(0, [0])["pursuer_0"]
        state = filt._state([info], 1)
        cons = filt._constraints(arena.last_obs[0, :1].astype(np.float64), state)
        before = arena.pos[0, 0].copy()
        cand = np.array([[u]])
        # c(u) for a constraint with normal (1, 0) and rhs 0 is delta_x + b(v) - b(v')
        probe = type(cons)(
            np.array([[[1.0, 0.0]]]),
            np.zeros((1, 1)),
            np.ones((1, 1), dtype=bool),
            np.zeros((1, 1), dtype=bool),
        )
        slack = filt._slack(state, probe, cand)[0, 0]
        acts = np.zeros((1, arena.m, 2), dtype=np.float32)
        acts[0, 0] = u
        arena.step(acts)
        dx = arena.pos[0, 0, 0] - before[0]
        b = filt.config.braking_m
        expected = dx + b(np.array(state["v"]))[0] - b(np.array([arena.speed[0, 0]]))[0]
        assert slack == pytest.approx(expected, abs=1e-6)  # the env flies the action rounded to float32
        assert cons.valid.shape[1] == 1 + 24  # one teammate, then the beams


def test_an_admissible_action_is_returned_bit_exactly():
    rec_actions = []

    def probe(obs, infos=None):
        a = np.tile(np.float32([0.123456789, -0.987654321]), (len(obs), 1))
        rec_actions.append(a.copy())
        return a

    filt = RadarFiltered(FunctionPolicy(probe))
    far = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [0.0, -150.0, 0.0], "evader_0": [100.0, 100.0, 0.0]}
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    arena.reset(0, seed=0, options={"start": far})
    infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
    out = filt.act(arena.last_obs[0, :2], infos)
    assert out.dtype == np.float32 and np.array_equal(out, rec_actions[-1])
    assert filt.interventions == 0


def test_a_repaired_action_is_admissible_and_closer_than_braking():
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD))
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    near = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [8.0, 0.0, np.pi], "evader_0": [0.0, 150.0, 0.0]}
    arena.reset(0, seed=0, options={"start": near})
    infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
    obs = arena.last_obs[0, :2]
    out = filt.act(obs, infos)
    assert not np.allclose(out, FULL_AHEAD)
    state = filt._state(infos, 2)
    slack = filt._slack(
        state, filt._constraints(obs.astype(np.float64), state), out.astype(np.float64)[:, None]
    )
    assert (slack >= 0).all()
    assert np.all(np.abs(out) <= 1.0)


def test_batched_equals_slot_by_slot():
    arena = BatchedArena(ArenaConfig(**{**SCENE, "n_pursuers": 3}), 1)
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [9.0, 0.0, np.pi], "pursuer_2": [4.0, 8.0, -1.5]}
    start["evader_0"] = [0.0, 150.0, 0.0]
    arena.reset(0, seed=0, options={"start": start})
    names = ["pursuer_0", "pursuer_1", "pursuer_2"]
    infos = [arena.infos(0, [0, 1, 2])[a] for a in names]
    obs = arena.last_obs[0, :3]
    rng = np.random.default_rng(0)
    proposed = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
    filt = RadarFiltered(ConstantPolicy())
    together = filt.filter(obs, proposed, infos)
    alone = np.concatenate(
        [filt.filter(obs[k : k + 1], proposed[k : k + 1], infos[k : k + 1]) for k in range(3)]
    )
    assert np.array_equal(together, alone)


def test_a_start_inside_the_barrier_is_counted_infeasible_and_stays_bounded():
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD))
    close = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [6.45, 0.0, np.pi], "evader_0": [0.0, 150.0, 0.0]}
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    arena.reset(0, seed=0, options={"start": close})
    infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
    out = filt.act(arena.last_obs[0, :2], infos)
    assert filt.infeasible == 2
    assert np.isfinite(out).all() and np.all(np.abs(out) <= 1.0)


def test_missing_teammate_states_are_refused_naming_the_key():
    filt = RadarFiltered(ConstantPolicy())
    obs = np.zeros((1, 28), dtype=np.float32)
    info = {"position": [0.0, 0.0], "heading": 0.0, "speed": 0.0, "yaw_rate": 0.0}
    with pytest.raises(ValueError, match="'teammates'"):
        filt.act(obs, [info])
    with pytest.raises(ValueError, match="infos"):
        filt.act(obs, None)


def test_an_environment_that_cannot_serve_the_radar_refuses_the_policy_at_construction():
    filt = RadarFiltered(ConstantPolicy())
    with pytest.raises(ValueError, match="'teammates'.*my view"):
        check_infos(filt, [k for k in INFO_KEYS if k != "teammates"], "my view")
    check_infos(filt, INFO_KEYS, "the arena")  # served: no error
    # an evader's info has no teammates: a radar-filtered evader is refused before any step
    with pytest.raises(ValueError, match="'teammates'"):
        run_episodes(SCENE, ConstantPolicy(), [0], evader_policy=RadarFiltered(ConstantPolicy()))


def test_pursuers_info_holds_the_other_living_pursuers():
    arena = BatchedArena(ArenaConfig(**{**SCENE, "n_pursuers": 3}), 1)
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [30.0, 0.0, 1.0], "pursuer_2": [0.0, 40.0, 2.0]}
    start["evader_0"] = [100.0, 150.0, 0.0]
    arena.reset(0, seed=0, options={"start": start})
    infos = arena.infos(0, [0, 1, 2, 3])
    mates = infos["pursuer_1"]["teammates"]
    assert mates.shape == (2, 4)
    assert np.allclose(mates[:, :3], [[0.0, 0.0, 0.0], [0.0, 40.0, 2.0]])
    assert "teammates" not in infos["evader_0"] and "pursuer_positions" in infos["evader_0"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("alpha", 0.0), ("alpha", 1.5), ("grid", 4), ("grid", 1), ("margin_m", -1.0), ("corners", 1)],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        RadarFilterConfig(**{field: value})


def test_config_from_arena_copies_the_kinematics():
    cfg = RadarFilterConfig.from_arena(ArenaConfig(max_accel=4.0, safe_distance=5.0))
    assert cfg.max_accel_mps2 == 4.0 and cfg.safe_distance_m == 5.0
    assert cfg.pair_distance_m == pytest.approx(5.0 + 0.5 + cfg.margin_m)


def test_radar_spec_and_the_default_flight():
    filt = load_policy("radar:scripted")
    assert isinstance(filt, RadarFiltered) and filt.inner.name == "scripted"
    default = load_policy("default")
    assert isinstance(default, RadarFiltered) and default.name == "default"
    # the shipped flight remembers its returns and guards corners (the lever chosen in results/safety/levers.md)
    assert type(default).__name__ == "RadarCornersFiltered" and default.config.memory_steps > 0
    assert default.config.corners and default.config.teammates_first
    assert type(default.inner).__name__ == "TeamPolicy"
    assert str(default.inner.path).endswith("maidt-team-seed0")
    assert str(load_policy("default:2").inner.path).endswith("maidt-team-seed2")
    with pytest.raises(ValueError, match="pipeline seed"):
        load_policy("default:7")


def test_the_default_flight_names_a_missing_model_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("MMOTS_MODELS", str(tmp_path))
    with pytest.raises(ValueError, match="maidt-team-seed0.*MMOTS_MODELS"):
        load_policy("default")


def test_the_filter_is_deterministic_and_a_policy():
    start = {f"pursuer_{i}": [14.0 * i, 0.0, 0.5 * i] for i in range(3)}
    start["evader_0"] = [0.0, 120.0, 0.0]
    a = _fly(RadarFiltered(RandomPolicy()), start, seeds=(3, 4), n_pursuers=3, max_steps=40)
    b = _fly(RadarFiltered(RandomPolicy()), start, seeds=(3, 4), n_pursuers=3, max_steps=40)
    for ra, rb in zip(a, b):
        for k in ra.positions:
            assert np.array_equal(ra.positions[k], rb.positions[k])
    assert isinstance(RadarFiltered(ConstantPolicy()), Policy)


WALL_AHEAD = {
    "pursuer_0": [280.0, 0.0, 0.0],
    "pursuer_1": [-250.0, 100.0, np.pi / 2],
    "evader_0": [-250, -150, 0],
}


def _blind_run(filt, steps=40):
    """Full ahead at a wall 25 m away, the filter shown the true beams at the first step only (as if every
    later return fell between beams): the pursuer's collision cause ('' for none)."""
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    arena.reset(0, seed=0, options={"start": WALL_AHEAD})
    filt.reset(["pursuer_0", "pursuer_1"])
    for step in range(steps):
        obs = arena.last_obs[0, :2].copy()
        if step:
            obs[:, :24] = ArenaConfig().lidar_range
        infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
        acts = np.zeros((1, arena.m, 2), dtype=np.float32)
        acts[0, :2] = filt.act(obs, infos)
        arena.step(acts)
        cause = arena.infos(0, [0, 1])["pursuer_0"]["collided_with"]
        if cause:
            return cause
    return ""


def test_remembered_returns_keep_a_wall_known_after_the_beams_lose_it():
    assert _blind_run(RadarFiltered(ConstantPolicy(FULL_AHEAD))) == "wall"  # today's filter forgets it
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD), RadarFilterConfig(memory_steps=100))
    assert _blind_run(filt) == ""
    assert filt.interventions > 0 and filt.infeasible == 0


def test_memory_is_per_episode_and_its_horizon_follows_from_the_kinematics():
    cfg = RadarFilterConfig(memory_steps=100)
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD), cfg)
    _blind_run(filt, steps=1)
    assert filt._memory is not None and filt._memory[1].any()
    filt.reset(["pursuer_0", "pursuer_1"])
    assert filt._memory is None  # a new episode starts with an empty memory
    # ceil(50 m / (6 m/s * 0.5 s)): the steps a UAV at top speed needs to cross its lidar range
    assert RadarFilterConfig().memory_steps_from_kinematics() == 17
    with pytest.raises(ValueError, match="memory_steps"):
        RadarFilterConfig(memory_steps=-1)


def test_without_memory_the_filter_is_unchanged_and_with_it_admissible_actions_still_pass():
    far = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [0.0, -150.0, 0.0], "evader_0": [100.0, 100.0, 0.0]}
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    arena.reset(0, seed=0, options={"start": far})
    infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
    u = np.tile(np.float32([0.3, -0.2]), (2, 1))
    for memory in (0, 17):
        filt = RadarFiltered(ConstantPolicy((0.3, -0.2)), RadarFilterConfig(memory_steps=memory))
        filt.reset(["pursuer_0", "pursuer_1"])
        assert np.array_equal(filt.act(arena.last_obs[0, :2], infos), u)
        assert filt.interventions == 0


def test_radar_memory_spec_remembers_for_the_kinematic_horizon():
    pol = load_policy("radar-memory:scripted")
    assert isinstance(pol, RadarFiltered) and pol.config.memory_steps == 17
    assert load_policy("radar:scripted").config.memory_steps == 0


def test_memory_adds_no_infeasible_decision_to_a_pursuit_that_had_none():
    from mmots.eval.protocol import Protocol

    proto = Protocol(episodes=6, seed=900, evader="flee", max_steps=150)
    cfg, specs = proto.arena_config(7.0, 3), proto.episode_specs(3)
    for spec in ("radar:scripted", "radar-memory:scripted"):
        pol = load_policy(spec)
        run_episodes(cfg, pol, [s.seed for s in specs], options=[s.options for s in specs], record=False)
        assert pol.interventions > 0 and pol.infeasible == 0, spec


def _diamond_run(policy: Policy, heading_deg: float) -> tuple[str, float]:
    """One pursuer flying at a square's corner that points at it (the corner 40 m ahead, the heading a few
    degrees off it, so the corner lies between two beams): what it collided with, and its closest approach
    to the corner (m)."""
    corner = np.array([40.0, 0.0])
    square = {"type": "polygon", "vertices": [[40.0, 0.0], [50.0, -10.0], [60.0, 0.0], [50.0, 10.0]]}
    start = {"pursuer_0": [0.0, 0.0, np.radians(heading_deg)], "evader_0": [-250.0, 150.0, 0.0]}
    scene = dict(mode="game", n_pursuers=1, obstacles="empty", evader="static", max_steps=60)
    rec = run_episodes(scene, policy, [0], options={"start": start, "obstacles": [square]})[0]
    return rec.collided_with["pursuer_0"], float(np.hypot(*(rec.positions["pursuer_0"] - corner).T).min())


@pytest.mark.parametrize("heading_deg", [-4.0, -2.0, 2.0, 4.0])
def test_a_corner_between_the_beams_is_grazed_without_corner_guards_and_kept_clear_with_them(heading_deg):
    base = RadarFilterConfig(memory_steps=RadarFilterConfig().memory_steps_from_kinematics())
    # the beams' returns on the two faces say the corner is farther than it is: memory alone grazes it
    assert _diamond_run(RadarFiltered(ConstantPolicy(FULL_AHEAD), base), heading_deg)[0] == "obstacle"
    guarded = RadarFiltered(ConstantPolicy(FULL_AHEAD), base.replace(corners=True))
    cause, closest = _diamond_run(guarded, heading_deg)
    assert cause == "" and closest >= ArenaConfig().safe_distance
    assert guarded.interventions > 0 and guarded.infeasible == 0


def test_corner_guards_cost_nothing_on_a_flat_wall_and_far_from_obstacles():
    # full speed at a flat wall stops in time, and an admissible action far from everything passes bit-exactly
    start = {
        "pursuer_0": [280.0, 0.0, 0.0],
        "pursuer_1": [-250.0, 100.0, np.pi / 2],
        "evader_0": [-250, -150, 0],
    }
    pol = load_policy("radar-corners:scripted")
    assert pol.config.corners and pol.config.memory_steps == 17
    filt = RadarFiltered(ConstantPolicy(FULL_AHEAD), RadarFilterConfig(corners=True))
    rec = _fly(filt, start)[0]
    assert not any(rec.collided.values()) and filt.infeasible == 0
    far = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [0.0, -150.0, 0.0], "evader_0": [100.0, 100.0, 0.0]}
    arena = BatchedArena(ArenaConfig(**SCENE), 1)
    arena.reset(0, seed=0, options={"start": far})
    infos = [arena.infos(0, [0, 1])[a] for a in ("pursuer_0", "pursuer_1")]
    filt = RadarFiltered(ConstantPolicy((0.3, -0.2)), RadarFilterConfig(corners=True))
    filt.reset(["pursuer_0", "pursuer_1"])
    assert np.array_equal(filt.act(arena.last_obs[0, :2], infos), np.tile(np.float32([0.3, -0.2]), (2, 1)))
    assert filt.interventions == 0


def test_teammates_first_keeps_the_teammate_barrier_when_an_obstacle_leaves_no_admissible_action():
    # a wall return already inside the barrier (no action is admissible) beside a fast teammate: the plain
    # least-bad rule trades the teammate's barrier for the wall's, teammates_first keeps it
    obs = np.full((1, 28), 50.0)
    r = 6.202617719755135
    obs[0, 17], obs[0, 16], obs[0, 18] = r, r / np.cos(np.radians(15)), r / np.cos(np.radians(15))
    obs[0, 24], obs[0, 27] = 200.0, np.pi
    mate = [-0.8152082852171777, 7.16240710798315, 0.7383997707781891, 5.22453223768905]
    infos = [{"position": [0.0, 0.0], "heading": 0.0, "speed": 3.9498580222203183,
              "yaw_rate": -1.1897807397153866, "teammates": [mate]}]  # fmt: skip
    proposed = np.float32([[0.11787045001983643, -0.876084566116333]])
    mate_slack = {}
    for first in (False, True):
        filt = RadarFiltered(ConstantPolicy(FULL_AHEAD), RadarFilterConfig(teammates_first=first))
        filt.reset(["pursuer_0"])
        out = filt.filter(obs, proposed, infos)
        assert filt.infeasible == 1
        state = filt._state(infos, 1)
        cons = filt._constraints(obs, state)
        margins = filt._margins(state, cons, out[None].astype(np.float64))[0, 0]
        mate_slack[first] = float(np.where(cons.mate[0], margins, np.inf).min())
    assert mate_slack[False] < 0.0 <= mate_slack[True]
    assert load_policy("radar-corners:scripted").config.teammates_first
