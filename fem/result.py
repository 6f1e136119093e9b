"""The outcome of a solve: converged load steps only, and why it stopped if it failed.

Units: mm, N, N mm (energies).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem.mesh import Mesh

# Why a solve failed: `Result.reason` is one of these, or None when it converged.
REASONS = (
    "inverted element",   # every trial state along the step inverted an element
    "no descent",         # even the PSD-projected Newton step does not decrease the energy
    "line search",        # a descent direction along which no sufficient decrease was found
    "iteration limit",    # Newton did not reach the tolerance within the allowed iterations
    "singular matrix",    # the (projected) tangent could not be factorised: a mechanism
    "contact",            # a contact potential allowed no collision-free step
    "time budget",        # the solve used up `SolverOptions.max_seconds`
)


@dataclass(frozen=True, eq=False)
class Result:
    """Displacements of the converged load steps and the solver's account of them.

    mesh: the undeformed mesh.
    times: (k + 1,) pseudo-times t in [0, 1] of the stored states, starting at 0; for a solve from an
        initial state at t0 (`solve(initial=...)`), at t0 with that state, then t0 again with its equilibrium.
        The state at t = 0 is the undeformed body: an equilibrium only if no load acts at t = 0 (a
        "constant" ramp, the default of Gravity and BodyForce, does; its reactions there are those of
        the undeformed body, not of a balanced state).
    displacements: (k + 1, n, 2) node displacements, mm, one per stored state.
    energies: (k + 1,) total potential, N mm (strain energy minus work of dead loads plus the SMA wires'
        potential, F times the distance between their patches' centroids, plus the extra potentials).
    strain_energies: (k + 1,) strain energy alone, N mm.
    reactions: (k + 1, n, 2) nodal reaction forces at constrained DOFs, N (zero elsewhere).
    iterations: (k,) Newton iterations spent to reach each stored state (cut steps included).
    converged: True when every requested load step converged.
    reason: one of `REASONS` when not converged, else None.
    failed_time: pseudo-time at which the solve gave up, or None.
    stats: seconds spent in assembly, linear solves, line search; number of step cuts; solver name.
    """

    mesh: Mesh
    times: np.ndarray
    displacements: np.ndarray
    energies: np.ndarray
    strain_energies: np.ndarray
    reactions: np.ndarray
    iterations: np.ndarray
    converged: bool
    reason: str | None = None
    failed_time: float | None = None
    stats: dict = field(default_factory=dict)

    @property
    def newton_iterations(self) -> int:
        """Total Newton iterations of the solve."""
        return int(self.iterations.sum())

    @property
    def displacement(self) -> np.ndarray:
        """(n, 2) displacement of the last converged state, mm."""
        return self.displacements[-1]

    @property
    def positions(self) -> np.ndarray:
        """(n, 2) node positions of the last converged state, mm."""
        return self.mesh.points + self.displacements[-1]

    def summary(self) -> dict:
        """Plain scalars for logs and JSON."""
        return {"converged": self.converged, "reason": self.reason, "failed_time": self.failed_time,
                "steps": len(self.times) - 1, "newton_iterations": self.newton_iterations,
                "final_time": float(self.times[-1]), "energy": float(self.energies[-1]), **self.stats}
