"""States the policy tests decide on (a helper module of the tests, not a test file)."""
import math

import numpy as np


def random_world_state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A world-frame robot (9,) below its goal and ``n`` humans (n, 5) around it, as the simulator lays them out."""
    robot = np.array([rng.uniform(-2, 2), rng.uniform(-4, 0), rng.uniform(-1, 1), rng.uniform(-1, 1), 0.3,
                      rng.uniform(-2, 2), rng.uniform(2, 4), 1.0, math.pi / 2])
    humans = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-4, 4, n), rng.uniform(-1, 1, n),
                              rng.uniform(-1, 1, n), np.full(n, 0.3)])
    return robot, humans
