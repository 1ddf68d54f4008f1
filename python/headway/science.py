"""The science functions of the command line, on numpy arrays.

Each calls the workspace function the ``headway`` command line runs
(``docs/science.md``): arguments broadcast against each other, results keep
their shape.
"""

from __future__ import annotations

import json

import numpy as np

from . import _headway


def _columns(*arrays):
    b = np.broadcast_arrays(*[np.asarray(a, dtype=np.float64) for a in arrays])
    shape = b[0].shape
    return shape, [np.ascontiguousarray(x).reshape(-1) for x in b]


def idm_accel(speed, rel_speed, gap, time_gap, idm_set="spec"):
    """IDM's acceleration (m/s², §5) at speed v, relative speed Δv = v_leader - v,
    gap S and time gap T; ``idm_set`` ``"spec"`` or ``"treiber2000"``."""
    shape, cols = _columns(speed, rel_speed, gap, time_gap)
    return _headway.idm_accel(*cols, idm_set=idm_set).reshape(shape)


def fuel_rate(speed, accel):
    """VT-CPFM-1's fuel rate (L/s, §7) at speed v (m/s) and acceleration a (m/s²)."""
    shape, cols = _columns(speed, accel)
    return _headway.fuel_rate(*cols).reshape(shape)


def reward_terms(gap, speed, leader_speed, time_gap, accel, prev_accel, config=None):
    """Every reward term of §2 (dict of arrays: ``ttc_s``, ``f_ttc``, ``f_eff``,
    ``f_jerk``, ``f_speed``, ``f_fuel``, ``f_cth``, ``f_gap``, ``total``,
    ``collision``) with the reward of ``config`` (a TD3 TOML; None: the defaults)."""
    shape, cols = _columns(gap, speed, leader_speed, time_gap, accel, prev_accel)
    d = _headway.reward_terms(*cols, config=None if config is None else str(config))
    return {k: v.reshape(shape) for k, v in d.items()}


def ou_leader(seed, duration_s=900.0):
    """The seeded Ornstein-Uhlenbeck leader of §4 (as ``headway simulate --leader ou``
    and ``headway fd``): ``(speed, accel)`` arrays at 0.1 s."""
    return _headway.ou_leader(int(seed), float(duration_s))


def simulate_platoon(leader, models, time_gaps, seed, followers=None, dt=0.1, idm_set="spec"):
    """A platoon behind ``leader`` (§1, §5), as ``headway simulate``.

    ``leader``: a speed array (its acceleration taken as the backward
    difference, as for an NGSIM leader) or a ``(speed, accel)`` pair such as
    :func:`ou_leader` returns. ``models``: one ``--policy`` spec (``"idm"``,
    ``"cth"``, an actor.json, an .onnx or a .hwp) for every follower, or one
    per follower. ``time_gaps``: one T (s) or one per follower. ``seed``:
    the initial gaps. Returns ``x_m``, ``v_mps``, ``a_mps2`` as
    ``(1 + followers, steps)`` arrays (row 0 the leader), ``length_m``,
    ``dt`` and ``collisions`` (list of dicts).
    """
    if isinstance(leader, tuple):
        speed, accel = (np.asarray(x, dtype=np.float64) for x in leader)
    else:
        speed = np.asarray(leader, dtype=np.float64)
        accel = np.zeros_like(speed)
        accel[1:] = np.diff(speed) / dt
    models = [models] if isinstance(models, str) else [str(m) for m in models]
    n = followers
    if n is None:
        n = len(models) if len(models) > 1 else np.size(time_gaps)
    gaps = np.broadcast_to(np.asarray(time_gaps, dtype=np.float64), (n,))
    if len(models) == 1:
        unique, slot = models, [0] * n
    elif len(models) == n:
        unique = sorted(set(models))
        slot = [unique.index(m) for m in models]
    else:
        raise ValueError(f"models: one spec or one per follower ({n}), got {len(models)}")
    out = _headway.simulate_platoon(
        speed.tolist(), accel.tolist(), unique, slot, gaps.tolist(), int(seed), dt=dt, idm_set=idm_set
    )
    out["collisions"] = json.loads(out.pop("collisions_json"))
    return out


def edie_fd(trajectories, seed, config=None):
    """Edie's fundamental diagram on parallelograms (§6), as ``headway fd``.

    ``trajectories``: what :func:`simulate_platoon` returns (``x_m``,
    ``v_mps``, ``a_mps2``, ``length_m``, ``dt``); ``seed``: the candidates'
    shuffle; ``config``: a dict of ``FdConfig`` fields (None: the defaults).
    Returns a dict with ``points`` (``speed_kmh``, ``density_veh_km``,
    ``flow_veh_h``, ``parallelograms``), ``capacity_veh_h``,
    ``optimal_density_veh_km``, ``triangular_fit`` and the per-speed report.
    """
    t = trajectories
    text = _headway.edie_fd(
        np.ascontiguousarray(t["x_m"], dtype=np.float64),
        np.ascontiguousarray(t["v_mps"], dtype=np.float64),
        np.ascontiguousarray(t["a_mps2"], dtype=np.float64),
        np.ascontiguousarray(t["length_m"], dtype=np.float64),
        float(t.get("dt", 0.1)),
        int(seed),
        config=None if config is None else json.dumps(config),
        t0=float(t.get("t0", 0.0)),
    )
    return json.loads(text)
