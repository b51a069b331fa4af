"""Scripted policies: functions from the observation vector to an action, for the ``policy``
strategy (``--policy relaysim_strategies.policies:NAME``) and the Gymnasium environments. They read
only the observation (relaysim.agent), as a learning agent does, so they are the baselines an
agent should beat (docs/rl.md):

- :func:`toward_centroid`: fly to the mean of the nodes' reported positions and circle there;
- :func:`random_turn`: a turn drawn at random, the same for the same observation.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from relaysim.agent import action_size, observation_parts, observation_size

#: Circle once the centroid is this near (a fraction of the observation's position scale, the
#: range limit D: 0.02 of 300 km is 6 km).
ORBIT_NEAR = 0.02

#: Turn command per radian of heading error.
GAIN = 2.0


def _parts(obs) -> tuple[dict[str, np.ndarray], int]:
    """The observation's parts and the action's size, the number of links and whether the energy
    model is on found from the observation's length (relaysim.agent.observation_size)."""
    v = np.asarray(obs, dtype=np.float64)
    for energy_on in (False, True):
        for n_links in range(1, v.size):
            if observation_size(n_links, energy_on) == v.size:
                return observation_parts(v, n_links, energy_on), action_size(energy_on)
    raise ValueError(f"no observation of relaysim's has {v.size} values")


def toward_centroid(obs) -> np.ndarray:
    """Steer to the mean of the reported positions of every node (the ground station counts as
    one of them) and circle there at the full turn: a ten-line rule that knows no channel."""
    parts, size = _parts(obs)
    tx, ty = parts["position"].reshape(-1, 2).mean(axis=0)  # the nodes relative to the relay
    hx, hy = parts["heading"]
    action = np.zeros(size, dtype=np.float32)
    if math.hypot(tx, ty) < ORBIT_NEAR:
        action[0] = 1.0
    else:
        error = math.atan2(hx * ty - hy * tx, hx * tx + hy * ty)  # from the heading to the centroid
        action[0] = float(np.clip(GAIN * error, -1.0, 1.0))
    return action


def random_turn(obs) -> np.ndarray:
    """A turn (and, with the energy model, a speed and climb) uniform in [-1, 1], drawn from a
    generator seeded by the observation's bytes: random, yet the same run gives the same path."""
    _, size = _parts(obs)
    rng = np.random.default_rng(zlib.crc32(np.asarray(obs, dtype=np.float32).tobytes()))
    return rng.uniform(-1.0, 1.0, size).astype(np.float32)
