"""The worlds and configurations tests and benchmarks share, each written once."""

from __future__ import annotations

from neuroplan.clients.scenarios import seed_scenario

_SEED = seed_scenario(False)
SEED_START = list(_SEED.start)  # radians
SEED_GOAL = list(_SEED.goal)  # radians: [170, -45, 80] degrees

# A 5 cm sphere beside the PUMA's reach from the seed path: a change that stales nothing.
SMALL_SPHERE = {"shape": "sphere", "center": [0.6, -0.6, 1.3], "radius": 0.05}

# A thin wall across the seed path: a change that stales most of a converged field.
WALL = {
    "shape": "box",
    "center": [0.12, 0.32, 0.45],
    "half_extents": [0.15, 0.02, 0.2],
    "quat": [0, 0, 0, 1],
}
