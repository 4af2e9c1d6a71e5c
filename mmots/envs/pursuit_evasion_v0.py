"""Multi-UAV pursuit-evasion (``pursuit_evasion_v0``): the MMOTS arena as a PettingZoo ``ParallelEnv``.

```python
from mmots.envs import pursuit_evasion_v0
env = pursuit_evasion_v0.parallel_env(n_pursuers=3, mode="game", capture_distance=8.0)
observations, infos = env.reset(seed=0)
while env.agents:
    actions = {a: env.action_space(a).sample() for a in env.agents if a.startswith("pursuer")}
    observations, rewards, terminations, truncations, infos = env.step(actions)
```

| | |
|---|---|
| API | PettingZoo parallel (``parallel_env``); AEC through ``env`` |
| agents | ``pursuer_0 .. pursuer_{n-1}``, ``evader_0 .. evader_{m-1}`` |
| action space | ``Box(-1, 1, (2,), float32)``: ``[a, s]`` as fractions of a_max = 5 m/s^2 (along the heading) and varsigma_max = 3 rad/s^2 |
| observation space | ``Box(float32, (28,))`` in physical units, below |
| site | 610 m (x) by 430 m (y), origin at the centre, walled |
| step | dt = 0.5 s, 6 physics substeps; truncation at ``max_steps`` = 3000 |

**Observation** (the paper's eq. 5), ``float32 [28]``:
``[0:24]`` lidar distances (m, 0 .. ``lidar_range`` = 50): beam k at heading + k * 15 deg, counter-clockwise,
k = 0 straight ahead, from the centroid to the first hit on an obstacle, a wall or another UAV;
``[24]`` distance to the target, centroid to centroid (m); ``[25]`` the smallest lidar reading (m);
``[26]`` heading psi (rad, wrapped to [-pi, pi]); ``[27]`` bearing of the target relative to the heading
(rad, [-pi, pi], counter-clockwise positive). Learners normalise for themselves.

**Targets.** A pursuer's target is its own evader (``paired_targets``, the default in train mode when there
are as many evaders as pursuers: pursuer i chases evader i) or else the nearest evader; an evader's target is
the nearest pursuer.

**Motion.** Unicycle kinematics with the paper's limits, enforced on every substep: speed in [0, 6] m/s
along the heading (no side-slip), yaw rate within +-1.5 rad/s, quadratic air drag; see ``mmots.envs.arena``.
Out-of-range actions are clipped; a wrong shape, NaN/inf or an unknown agent id raises ``ValueError``.

**Rewards** (eqs. 22 and 23), with this precedence on each step for a pursuer: a collision -500; else a
capture +80; else +2 when the distance to its target shrank, -2 when it grew, 0 otherwise (the distance
before the step is measured to the target it has now, so a change of target or a respawn gives no spurious
shaping). An evader gets -500 when it collides or is captured, else 0.

**Collisions and captures.** A UAV collides when its clearance (the exact distance from its centroid to the
nearest obstacle or wall surface, or to the body of another UAV of its own side) falls below
``safe_distance`` (l_min = 6 m). Pursuer-evader closeness is never a collision: the pursuer's goal is to close
in, and a capture happens when a pursuer is within ``capture_distance`` (l_max = 8 m) of its target, centroid
to centroid. A pursuer that collides on the same step cannot capture.

**Modes.**
``"train"`` (stage 1, the paper's 2 v 2): evaders are ``static`` by default; on capture the evader respawns at a
random clear point 20-60 m from its pursuer (with ``hidden_target_fraction``, that often a point behind an
obstacle as the pursuer sees it) and the episode goes on; any collision ends the episode for every
agent (all ``terminations`` True).
``"game"`` (stage 2 and evaluation): n pursuers against one evader (``avoid`` by default); the first capture
terminates every agent (success); a crashed pursuer is terminated and leaves the game while the others go on;
the episode ends when every pursuer has crashed, when the evader collides, or at ``max_steps`` (truncation).

**Evaders.** Every UAV is a PettingZoo agent. Pursuer actions are required in ``step``; an evader whose action
is left out is flown by the ``evader`` behaviour (``static``, ``avoid``, ``flee``, or any Policy/callable, see
``mmots.envs.behaviours``), which draws its randomness from the environment's ``np_random``.

**Infos.** ``infos[agent]``: ``position`` (m, ``float64 [2]``), ``heading`` (rad), ``speed`` (m/s),
``yaw_rate`` (rad/s), ``clearance`` (m), ``target`` (agent id), ``target_distance`` (m), ``captured`` and
``collided`` (events of this step), ``collided_with`` (what a colliding UAV came within ``safe_distance`` of:
``"uav"``, ``"wall"`` or ``"obstacle"``, the nearest one; ``""`` without a collision), ``captures`` (count so
far), ``action`` (the clipped action applied this step), ``role``; evaders also get ``pursuer_positions`` (``[k, 2]``, the living pursuers: the paper's radar).
Pursuers get ``teammates`` (``float64 [k, 4]``: ``x``, ``y`` (m), heading (rad) and speed (m/s) of the other
living pursuers): the paper's "with the help of radar, UAVs know the specific locations of each other". No
observation holds it (eq. 5 does not); safety layers may read it (``mmots.safety.radar``). ``INFO_KEYS`` lists
every key a pursuer's info holds.

**Arguments.** The fields of :class:`mmots.envs.ArenaConfig` as keyword arguments (or ``config=``). Start states:
``reset(seed, options={"start": {agent: [x, y, heading], ...}})`` places agents exactly (every agent must be
given); otherwise ``start="random"`` draws clear starts from the seed (pursuers at least 2 * l_min apart; in
train mode evader i 20-60 m from pursuer i, in game mode the evader at least 40 m from every pursuer) and
``start="fig6"`` uses the paper's Fig. 6 positions (pursuers (280, 80), (250, 80), (190, 80), (220, 84), evader
(235, 160), all facing +y) with ``start_jitter`` metres of uniform jitter per coordinate, drawn as the evaluation
protocol draws it (``mmots.envs.starts.fig6_starts``: ``reset(seed=s)`` starts where the protocol's episode of
seed ``s`` does). ``options={"obstacles": [...]}`` replaces the layout for that episode.

**Choices where the paper is ambiguous.** The paper's 430 x 610 m site is laid out 610 m along x so that its
Fig. 6 starts fit; its 3-D dynamics are reduced to the fixed-altitude unicycle above; the obstacle layout of its
Gazebo scene is unknown, so a layout is shipped (``obstacle_layouts/default.json``); clearance is computed
exactly instead of from the 15-degree beams; pursuer-evader proximity is a capture, not a collision.

**Implementation.** The env is the one-episode view of :class:`mmots.envs.batched.BatchedArena`, the same
code that :func:`mmots.rollout.run_episodes` steps many episodes with; this class only turns agent dicts
into arrays and back and validates actions.

**Version history.** v0: first release; the ``collided_with`` info key was added later without changing the
dynamics, rewards or observations; the ``start="fig6"`` jitter was later drawn as the evaluation protocol draws
it (a seeded ``fig6`` reset now starts elsewhere than before; explicit starts and ``start="random"`` unchanged);
the ``cluttered`` and ``cluttered_random`` layouts and ``hidden_target_fraction`` (default 0: nothing changes)
were added later.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from mmots.envs.arena import World
from mmots.envs.batched import (
    APPROACH_REWARD,
    CAPTURE_REWARD,
    COLLISION_REWARD,
    INFO_KEYS,  # noqa: F401 - re-exported: the keys of a pursuer's info (see the docstring)
    BatchedArena,
    evader_rewards,
    pursuer_rewards,
)
from mmots.envs.config import ArenaConfig, make_config
from mmots.policy import Policy

__all__ = [
    "APPROACH_REWARD",
    "CAPTURE_REWARD",
    "COLLISION_REWARD",
    "PursuitEvasionEnv",
    "env",
    "evader_rewards",
    "parallel_env",
    "pursuer_rewards",
    "raw_env",
]


class PursuitEvasionEnv(ParallelEnv):
    """The pursuit-evasion arena (see the module docstring for the full description)."""

    metadata = {
        "name": "pursuit_evasion_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 2,
        "is_parallelizable": True,
    }

    def __init__(self, config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any):
        self.config = cfg = make_config(config, **kwargs)
        self.arena = BatchedArena(cfg, 1)
        self.render_mode = cfg.render_mode
        self.n_p, self.n_e = cfg.n_pursuers, cfg.n_evaders
        self.possible_agents = cfg.agents
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_space = spaces.Box(self.arena.obs_low32, self.arena.obs_high32, dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._set_agents([])
        self._last_obs: dict[str, np.ndarray] = {}
        self._last_infos: dict[str, dict[str, Any]] = {}

    # -- the episode's state, held by the arena ---------------------------------------------------------
    @property
    def np_random(self) -> np.random.Generator:
        return self.arena.rngs[0]

    @np_random.setter
    def np_random(self, rng: np.random.Generator) -> None:
        self.arena.rngs[0] = rng

    @property
    def _np_random_seed(self) -> int | None:
        return self.arena.rng_seeds[0]

    @property
    def world(self) -> World | None:
        return self.arena.worlds[0]

    @property
    def obstacles(self) -> tuple[dict[str, Any], ...]:
        return self.arena.obstacles[0]

    @property
    def evader_policy(self) -> Policy:
        return self.arena.evaders[0]

    @property
    def num_steps(self) -> int:
        return int(self.arena.num_steps[0])

    @property
    def captures(self) -> np.ndarray:
        return self.arena.captures[0]

    # -- spaces (the same object on every call) -------------------------------------------------------
    @functools.cache  # noqa: B019 - one entry per agent, lives as long as the env
    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    # -- reset ---------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):
        self.arena.reset(0, seed, options)
        self._set_agents(list(self.possible_agents))
        obs, infos = self._views(range(len(self.possible_agents)))
        if self.render_mode == "rgb_array":
            self._trail: list[np.ndarray] = [self.arena.pos[0].copy()]
        return obs, infos

    # -- step ----------------------------------------------------------------------------------------
    def _refuse_action_types(self, rows: list[int], vals: list[Any]) -> None:
        """Raise for the first action that is not real numbers (strings, complex); ragged ones pass on.

        Booleans are numbers to numpy (0/1) and are accepted as such, alone or mixed with floats alike.
        """
        for r, v in zip(rows, vals):
            try:
                kind = np.asarray(v).dtype.kind
            except (ValueError, TypeError):
                continue  # ragged: the shape check names it
            if kind not in "fiubO":
                what = {"U": "strings", "S": "bytes", "c": "complex numbers"}.get(kind, repr(kind))
                raise ValueError(
                    f"actions[{self.possible_agents[r]!r}]: expected real numbers, got {what}: {v!r}"
                )

    def _actions(self, actions: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Validate and clip the step's actions into ``[M, 2]``, with the mask ``[M]`` of the rows given."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions: expected a dict {{agent: action}}, got {type(actions).__name__}")
        index, alive = self._index, self._alive_set
        rows, vals = [], []
        for a, v in actions.items():
            i = index.get(a)
            if i is None:
                raise ValueError(f"actions: unknown agent {a!r}; agents are {self.possible_agents}")
            if a in alive:  # a finished agent's action is ignored (wrappers often pass every agent)
                rows.append(i)
                vals.append(v)
        try:
            arr = np.asarray(vals)
            if arr.dtype.kind not in "fiub":  # strings, complex, ragged lists: named per agent below
                self._refuse_action_types(rows, vals)
            arr = np.asarray(arr, dtype=np.float64).reshape(len(vals), -1)
        except (ValueError, TypeError) as e:
            if str(e).startswith("actions["):
                raise
            arr = np.zeros((0, 0))
        if arr.shape != (len(vals), 2):
            for r, v in zip(rows, vals):
                try:
                    shape: Any = np.shape(v)
                except ValueError:
                    shape = "a ragged sequence"
                if shape != (2,):
                    raise ValueError(
                        f"actions[{self.possible_agents[r]!r}]: expected shape (2,), got {shape}"
                    )
        if not np.isfinite(arr).all():
            bad = int(np.nonzero(~np.isfinite(arr).all(axis=1))[0][0])
            raise ValueError(f"actions[{self.possible_agents[rows[bad]]!r}]: not finite: {arr[bad].tolist()}")
        act = np.zeros((len(self.possible_agents), 2), dtype=np.float32)
        act[rows] = np.minimum(np.maximum(arr, -1.0), 1.0)
        given = np.zeros(len(self.possible_agents), dtype=bool)
        given[rows] = True
        for i in self._alive_pursuer_rows:
            if not given[i]:
                raise ValueError(
                    f"actions: missing action for {self.possible_agents[i]!r} (every living pursuer needs one)"
                )
        return act, given

    def _set_agents(self, agents: list[str]) -> None:
        self.agents = agents
        self._alive_set = set(agents)
        rows = [self._index[a] for a in agents]
        self._alive_pursuer_rows = [i for i in rows if i < self.n_p]
        self._alive_evader_rows = [i for i in rows if i >= self.n_p]

    def step(self, actions: Mapping[str, Any]):
        if self.world is None:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        act, given = self._actions(actions)
        res = self.arena.step(act[None], given[None])
        live = np.nonzero(res.acting[0])[0].tolist()
        obs, infos = self._views(live)
        names = self.possible_agents
        rew_l, term_l, trunc_l = (
            res.rewards[0].tolist(),
            res.terminated[0].tolist(),
            res.truncated[0].tolist(),
        )
        rew = {names[i]: rew_l[i] for i in live}
        terminations = {names[i]: term_l[i] for i in live}
        truncations = {names[i]: trunc_l[i] for i in live}
        self._set_agents([names[i] for i in live if not (term_l[i] or trunc_l[i])])
        if self.render_mode == "rgb_array":
            self._trail.append(self.arena.pos[0].copy())
        return obs, rew, terminations, truncations, infos

    def _views(self, rows: Any) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """The observation and info dicts of UAV ``rows`` as the arena observed them last."""
        rl = list(rows)
        mat = self.arena.last_obs[0, rl]
        obs = {self.possible_agents[i]: mat[k] for k, i in enumerate(rl)}
        infos = self.arena.infos(0, rl)
        self._last_obs, self._last_infos = obs, infos
        return obs, infos

    # -- rendering -----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        from mmots.envs.render import render_frame

        assert self.world is not None
        return render_frame(
            self.config,
            self.obstacles,
            self.world.pos,
            self.world.heading,
            self.world.alive,
            self.n_p,
            np.asarray(self._trail),
        )

    def close(self) -> None:
        self.arena.worlds[0] = None

    def state(self) -> np.ndarray:
        """Global state ``float32 [M, 5]``: x, y (m), heading (rad), speed (m/s), alive (0/1) per UAV."""
        w = self.world
        assert w is not None
        return np.column_stack([w.pos, w.heading, w.speed, w.alive]).astype(np.float32)


def parallel_env(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> PursuitEvasionEnv:
    """The PettingZoo parallel environment; keyword arguments are :class:`ArenaConfig` fields."""
    return PursuitEvasionEnv(config, **kwargs)


def env(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any):
    """The AEC version (``parallel_to_aec``), with PettingZoo's order-enforcing wrapper."""
    aec = parallel_to_aec(parallel_env(config, **kwargs))
    return wrappers.OrderEnforcingWrapper(aec)


raw_env = parallel_env


if __name__ == "__main__":  # a heuristic demo: scripted pursuers against the avoiding evader
    from mmots.envs.behaviours import ScriptedPursuer

    demo = parallel_env(n_pursuers=3, start="fig6", start_jitter=5.0)
    observations, infos = demo.reset(seed=0)
    pilot = ScriptedPursuer()
    pilot.reset([a for a in demo.agents if a.startswith("pursuer")], demo.np_random)
    totals = dict.fromkeys(demo.possible_agents, 0.0)
    while demo.agents:
        pursuers = [f"pursuer_{i}" for i in range(demo.n_p)]
        obs = np.stack([observations.get(a, np.zeros(28, np.float32)) for a in pursuers])
        acts = pilot.act(obs)
        observations, rewards, terminations, truncations, infos = demo.step(
            {a: acts[i] for i, a in enumerate(pursuers) if a in demo.agents}
        )
        for a, r in rewards.items():
            totals[a] += r
    print(f"episode over after {demo.num_steps} steps; returns: {totals}")
