"""A test-only potential: a flat wall as an IPC-style log barrier (used by test_solver and test_initial_state)."""

import numpy as np
import scipy.sparse as sp


class Wall:
    """Test-only potential: an IPC-style log barrier keeping every node above y = level."""

    def __init__(self, level, dhat, kappa):
        self.level, self.dhat, self.kappa = level, dhat, kappa
        self.updates = 0

    def _d(self, x):
        return x[:, 1] - self.level

    def energy(self, x):
        d = self._d(x)
        if (d <= 0).any():
            return np.inf
        a = d < self.dhat
        return float(self.kappa * np.sum(-(d[a] - self.dhat) ** 2 * np.log(d[a] / self.dhat)))

    def gradient(self, x):
        d = self._d(x)
        g = np.zeros_like(x)
        a = d < self.dhat
        da = d[a]
        g[a, 1] = self.kappa * (-2 * (da - self.dhat) * np.log(da / self.dhat) - (da - self.dhat) ** 2 / da)
        return g

    def hessian(self, x):
        d = self._d(x)
        a = np.flatnonzero(d < self.dhat)
        da = d[a]
        h = self.kappa * (-2 * np.log(da / self.dhat) - 4 * (da - self.dhat) / da + (da - self.dhat) ** 2 / da**2)
        n = 2 * len(x)
        return sp.csr_matrix((h, (2 * a + 1, 2 * a + 1)), shape=(n, n))

    def max_step(self, x, dx):
        d = self._d(x)
        down = dx[:, 1] < 0
        if not down.any():
            return 1.0
        return float(min(1.0, np.min(d[down] / -dx[down, 1])))

    def update(self, x):
        self.updates += 1
