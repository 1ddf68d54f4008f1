"""headway: a TD3 car-following controller on NGSIM I-80, from Python.

- :class:`CarFollowingEnv` and :class:`VecCarFollowingEnv`: ``headway train``'s
  environment as a gymnasium environment, one or many stepped in Rust;
- :func:`idm_accel`, :func:`simulate_platoon`, :func:`edie_fd`,
  :func:`fuel_rate`, :func:`reward_terms`, :func:`ou_leader`: the science
  functions of the command line on numpy arrays;
- :func:`export_onnx_actor` and :class:`Firmware`: an actor trained in any
  framework, exported to ONNX, to the firmware's fixed-point blob, and the
  firmware controller run in process.

Every function runs the workspace's Rust code, the same the ``headway``
command line runs.
"""

import gymnasium

from ._headway import Firmware, __version__
from .ecu import export_onnx_actor
from .envs import CarFollowingEnv, VecCarFollowingEnv
from .science import edie_fd, fuel_rate, idm_accel, ou_leader, reward_terms, simulate_platoon

gymnasium.register(
    id="headway/CarFollowing-v0",
    entry_point="headway.envs:CarFollowingEnv",
    vector_entry_point="headway.envs:VecCarFollowingEnv",
)

__all__ = [
    "CarFollowingEnv",
    "VecCarFollowingEnv",
    "Firmware",
    "export_onnx_actor",
    "edie_fd",
    "fuel_rate",
    "idm_accel",
    "ou_leader",
    "reward_terms",
    "simulate_platoon",
    "__version__",
]
