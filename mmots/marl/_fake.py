"""A tiny stand-in for ``pursuit_evasion_v0`` with the same agents and spaces (for fast tests only).

Point-mass pursuers on a 200 m x 200 m square chase static evaders (pursuer i -> evader i); rewards
follow the paper's precedence (leaving the square = collision -500 and the episode ends for everyone,
capture +80 and the evader respawns, else +2/-2 by distance change). Deterministic from the reset seed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class _Cfg:
    def __init__(self, max_steps: int):
        self.max_steps = max_steps


class FakePursuitEnv(ParallelEnv):
    metadata = {"name": "fake_pursuit_v0", "render_modes": []}

    def __init__(self, n_pursuers: int = 2, max_steps: int = 50, half: float = 100.0):
        self.n_pursuers = n_pursuers
        self.possible_agents = [f"pursuer_{i}" for i in range(n_pursuers)] + [
            f"evader_{i}" for i in range(n_pursuers)
        ]
        self.agents: list[str] = []
        self.config = _Cfg(max_steps)
        self.half = half
        low = np.zeros(28, dtype=np.float32)
        high = np.full(28, 50.0, dtype=np.float32)
        high[24] = 2 * math.sqrt(2) * half
        low[26:], high[26:] = -math.pi, math.pi
        self._obs_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._act_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents
        }
        self.np_random = np.random.default_rng(0)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_spaces[agent]

    def _target(self, a: str) -> int:
        i = int(a.split("_")[1])
        return self.n_pursuers + i if a.startswith("pursuer") else i

    def _obs(self, a: str) -> np.ndarray:
        k = self.possible_agents.index(a)
        p, t = self.pos[k], self.pos[self._target(a)]
        d = float(np.linalg.norm(t - p))
        wall = float(min(self.half - abs(p[0]), self.half - abs(p[1])))
        lid = np.full(24, min(50.0, max(wall, 0.0)), dtype=np.float32)
        bearing = math.atan2(t[1] - p[1], t[0] - p[0]) - self.head[k]
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        head = (self.head[k] + math.pi) % (2 * math.pi) - math.pi
        return np.concatenate([lid, [d, lid.min(), head, bearing]]).astype(np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        n = len(self.possible_agents)
        self.pos = self.np_random.uniform(-0.5 * self.half, 0.5 * self.half, size=(n, 2))
        self.head = self.np_random.uniform(-math.pi, math.pi, size=n)
        self.t = 0
        self.captures = dict.fromkeys(self.possible_agents, 0)
        obs = {a: self._obs(a) for a in self.agents}
        return obs, {a: {"captured": False, "collided": False} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        self.t += 1
        before = {
            a: float(np.linalg.norm(self.pos[self._target(a)] - self.pos[i]))
            for i, a in enumerate(self.possible_agents)
            if a.startswith("pursuer")
        }
        for i, a in enumerate(self.possible_agents):
            if a.startswith("pursuer"):
                act = np.clip(np.asarray(actions[a], dtype=np.float64).reshape(2), -1, 1)
                self.head[i] += 0.5 * act[1]
                speed = 3.0 * (act[0] + 1.0)
                self.pos[i] += speed * np.array([math.cos(self.head[i]), math.sin(self.head[i])])
        rewards, infos = {}, {}
        collided_any = False
        for i, a in enumerate(self.possible_agents):
            info = {"captured": False, "collided": False}
            if a.startswith("pursuer"):
                out = bool(np.any(np.abs(self.pos[i]) > self.half))
                d = float(np.linalg.norm(self.pos[self._target(a)] - self.pos[i]))
                if out:
                    r, info["collided"], collided_any = -500.0, True, True
                elif d <= 8.0:
                    r, info["captured"] = 80.0, True
                    self.captures[a] += 1
                    ang = self.np_random.uniform(-math.pi, math.pi)
                    self.pos[self._target(a)] = self.pos[i] + 30.0 * np.array([math.cos(ang), math.sin(ang)])
                    self.pos[self._target(a)] = np.clip(
                        self.pos[self._target(a)], -0.9 * self.half, 0.9 * self.half
                    )
                else:
                    r = 2.0 if d < before[a] else (-2.0 if d > before[a] else 0.0)
            else:
                r = 0.0
            info["captures"] = self.captures[a]
            rewards[a], infos[a] = r, info
        obs = {a: self._obs(a) for a in self.agents}
        terms = dict.fromkeys(self.agents, collided_any)
        truncs = dict.fromkeys(self.agents, self.t >= self.config.max_steps and not collided_any)
        if collided_any or self.t >= self.config.max_steps:
            self.agents = []
        return obs, rewards, terms, truncs, infos
