"""``headway train``'s environment as gymnasium environments.

Both take the same arguments as the trainer's environment is built from:
``config`` (a TD3 TOML such as ``configs/td3-prior.toml``; ``None``: the
defaults), ``leaders`` (``"train"``: the NGSIM training events plus the
config's OU windows and steady phases, as ``headway train``; ``"ngsim"``;
``"ou"``; or the path of an events CSV), ``time_gap`` (``None``: drawn from
the config's time gaps per episode, as in training; a number: fixed),
``seed``, ``data`` (the folder holding ``ngsim-i80/``; ``None``:
``$HEADWAY_DATA``, else the repository's ``data/``) and ``split_seed``.
"""

from __future__ import annotations

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _headway


def _core_kwargs(config, leaders, time_gap, seed, data, split_seed):
    return dict(
        config=None if config is None else str(config),
        leaders=str(leaders),
        time_gap=time_gap,
        seed=int(seed),
        data=None if data is None else str(data),
        split_seed=int(split_seed),
    )


def _spaces(core):
    low, high = core.action_range
    obs = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
    act = spaces.Box(np.float32(low), np.float32(high), shape=(1,), dtype=np.float32)
    return obs, act


class CarFollowingEnv(gym.Env):
    """One car-following episode at a time.

    Observation: ``(v, Δv, S, T)`` normalised as the policy sees it
    (``(s - obs_offset) / obs_scale``), float32. Action: the acceleration in
    m/s², clipped to the action range. Reward, termination (collision) and
    truncation (end of the leader's event) are those of ``headway train``;
    ``info`` holds every reward term (``f_ttc``, ``f_eff``, ``f_jerk``,
    ``f_speed``, ``f_fuel``, ``f_cth``, ``f_gap``, ``ttc_s``, ``reward``,
    ``collision``) and the step's ``accel_mps2``, ``jerk_mps3``, ``fuel_l``
    and ``distance_m``.

    >>> env = CarFollowingEnv(leaders="ou", time_gap=1.5, seed=1)
    >>> obs, info = env.reset(seed=1)
    >>> obs.shape, info["time_gap_s"]
    ((4,), 1.5)
    """

    metadata = {"render_modes": []}

    def __init__(self, config=None, leaders="train", time_gap=None, seed=0, data=None, split_seed=1):
        self._core = _headway.Env(**_core_kwargs(config, leaders, time_gap, seed, data, split_seed))
        self.observation_space, self.action_space = _spaces(self._core)
        self.dt = self._core.dt

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._core.reset(seed)

    def step(self, action):
        accel = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        return self._core.step(accel)

    def raw_obs(self):
        """The current ``(v, Δv, S, T)`` in SI units (m/s, m/s, m, s)."""
        return np.asarray(self._core.raw_obs())

    @property
    def obs_normalisation(self):
        """``(obs_offset, obs_scale)``: the observation is ``(s - offset) / scale``."""
        offset, scale = self._core.obs_normalisation
        return np.asarray(offset, np.float32), np.asarray(scale, np.float32)


class VecCarFollowingEnv(VectorEnv):
    """``num_envs`` environments stepped in Rust in one call.

    Arrays in and out (observations ``(n, 4)`` float32, actions ``(n,)`` or
    ``(n, 1)`` in m/s²), each environment on its own random stream of
    ``seed``. An episode that ends is reset in the same step: its row of
    the observations is the next episode's first, and ``info["final_obs"]``
    holds the last observation where ``info["_final_obs"]`` is true
    (gymnasium's ``AutoresetMode.SAME_STEP``).

    >>> venv = VecCarFollowingEnv(8, leaders="ou", seed=3)
    >>> obs, info = venv.reset(seed=3)
    >>> obs.shape
    (8, 4)
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs, config=None, leaders="train", time_gap=None, seed=0, data=None, split_seed=1):
        self._core = _headway.VecEnv(int(num_envs), **_core_kwargs(config, leaders, time_gap, seed, data, split_seed))
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self._core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed=None, options=None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError("seed must be one integer (environment i runs stream i of it)")
        self._np_random_seed = seed
        return self._core.reset(None if seed is None else int(seed))

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(-1)
        return self._core.step(a)
