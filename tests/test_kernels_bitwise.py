"""The compiled helpers that replaced numpy code give numpy's floats to the bit (trajectories depend on it)."""

import numpy as np
import pytest
from numba import njit

from mmots.envs.batched import BatchedArena
from mmots.envs.behaviours import _COS, _SIN, _clip_ratio, _steer_k, _Steering
from mmots.envs.lidar import np_clip, np_sum
from mmots.policy import Policy


@njit(cache=False)
def _clip_all(v, lo, hi):
    out = np.empty_like(v)
    for k in range(v.shape[0]):
        out[k] = np_clip(v[k], lo, hi)
    return out


@njit(cache=False)
def _sum_rows(a):
    out = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        out[k] = np_sum(a[k])
    return out


def _bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def _edge_values(rng, n):
    v = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 3, n)
    v[:8] = [0.0, -0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1.0 - 1e-17]
    return v


def test_np_clip_is_numpys_minimum_of_maximum_signed_zeros_and_nan_included():
    v = _edge_values(np.random.default_rng(0), 2000)
    for lo, hi in ((-1.0, 1.0), (0.0, 50.0), (-0.0, 0.0), (-np.pi, np.pi)):
        ref = np.minimum(np.maximum(v, lo), hi)
        np.testing.assert_array_equal(_bits(_clip_all(v, lo, hi)), _bits(ref))


@pytest.mark.parametrize("n", [8, 9, 15, 16, 23, 24, 31, 64, 128])
def test_np_sum_is_numpys_pairwise_row_sum(n):
    rng = np.random.default_rng(n)
    a = rng.standard_normal((500, n)) * 10.0 ** rng.integers(-8, 8, (500, n))
    np.testing.assert_array_equal(_bits(_sum_rows(a)), _bits(a.sum(axis=1)))


def test_repulsion_and_steering_are_the_numpy_formulas_to_the_bit():
    rng = np.random.default_rng(1)
    radius = 30.0
    lidar = rng.uniform(0.0, 60.0, (400, 24))
    lidar[:5] = [[0.0], [radius], [-0.0], [60.0], [radius * (1 - 1e-16)]]
    ignore = rng.random((400, 24)) < 0.3
    for ign in (None, ignore):
        w = np.minimum(np.maximum((radius - lidar) / radius, 0.0), 1.0) ** 2
        if ign is not None:
            w = np.where(ign, 0.0, w)
        rx, ry = _Steering._repulsion(lidar, radius, ign)
        np.testing.assert_array_equal(_bits(rx), _bits(-(w * _COS).sum(axis=1)))
        np.testing.assert_array_equal(_bits(ry), _bits(-(w * _SIN).sum(axis=1)))
    a, b = _edge_values(rng, 1000), _edge_values(rng, 1000)[::-1].copy()
    ref = np.minimum(np.maximum((a - b) / 1.5, -1.0), 1.0)
    np.testing.assert_array_equal(_bits(_clip_ratio(a, b, 1.5)), _bits(ref))
    target = np.minimum(np.maximum(1.0 * a, -1.5), 1.5)
    ref = np.minimum(np.maximum((target - b) / 1.5, -1.0), 1.0)
    np.testing.assert_array_equal(_bits(_steer_k(a, b, 1.0, 1.5, 1.5)), _bits(ref))


@njit(cache=False)
def _wrap_all(a):
    out = np.empty_like(a)
    for k in range(a.shape[0]):
        out[k] = (a[k] + np.pi) % (2.0 * np.pi) - np.pi
    return out


def test_the_compiled_angle_wrap_is_numpys():
    rng = np.random.default_rng(2)
    a = np.concatenate([rng.uniform(-7.0, 7.0, 20000), -np.pi + rng.uniform(-1e-12, 1e-12, 200)])
    a[:6] = [np.pi, -np.pi, 0.0, -0.0, 3 * np.pi, np.nextafter(-np.pi, 0.0)]
    np.testing.assert_array_equal(_bits(_wrap_all(a)), _bits((a + np.pi) % (2.0 * np.pi) - np.pi))


class _NaNEvader(Policy):
    name = "nan-evader"

    def act(self, obs, infos=None):
        return np.full((len(obs), 2), np.nan)


def test_a_behaviour_returning_nan_is_refused_naming_it():
    arena = BatchedArena(dict(n_pursuers=1, mode="game", evader=_NaNEvader()), 2)
    for e in range(2):
        arena.reset(e, seed=e)
    with pytest.raises(ValueError, match="nan-evader.*non-finite"):
        arena.step(np.zeros((2, arena.m, 2), dtype=np.float32))
