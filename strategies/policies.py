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

from relaysim.agent import observation_parts

#: Circle once the centroid is this near (a fraction of the observation's position scale, the
#: range limit D: 0.02 of 300 km is 6 km).
ORBIT_NEAR = 0.02

#: Turn command per radian of heading error.
GAIN = 2.0


def _parts(obs) -> tuple[dict[str, np.ndarray], int]:
    v = np.asarray(obs, dtype=np.float64)
    energy_on = (v.size - 2) % 5 != 0  # 5 (n+1) + 2 values, + 6 with the energy model
    n_links = (v.size - 2 - 6 * energy_on) // 5
    return observation_parts(v, n_links, energy_on), 3 if energy_on else 1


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
