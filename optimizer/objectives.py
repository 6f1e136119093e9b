"""Objectives: a synthetic suite with known optima, and the registry the CLI uses.

An objective is any picklable callable `f(x) -> float` on the design vector
(mm). It may instead return a mapping with `"objective"` (the value) and
`"status"` (`"ok"` or a failure reason), which is how the docking model reports
a simulation that did not converge. The optimizer only ever sees callables.

The synthetic functions share the paper's constraint structure: they are
defined on the null space of the sums (`x = x_opt + N z`, `N` orthonormal), so
on the feasible set they are exactly the textbook function of `z`, with the
global minimum 0 at the known feasible point `x_opt`.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import time
from dataclasses import dataclass, field

import numpy as np

from optimizer.constraints import Constraints, paper_constraints

POSITIONS = ("upper", "lower")

# Known optimum inside the paper's feasible set (heights sum 15, widths 25,
# all inside [3.5, 8] and [3.5, 11]); not the uniform X0, so X0 is not optimal.
PAPER_OPTIMUM = (4.2, 6.3, 4.5, 6.1, 3.9, 5.8, 4.6, 4.6)


@dataclass(frozen=True)
class Synthetic:
    """A test function of the null-space coordinates `z = N^T (x - x_opt)` (mm).

    kind: `"quadratic"` `sum z^2` (mm^2); `"rastrigin"` `sum z^2 + 10 (1 - cos(2 pi z / period))`,
    local minima about every `period` mm; `"rosenbrock"` with `u = 1 + z / scale`,
    `sum 100 (u[k+1] - u[k]^2)^2 + (1 - u[k])^2`, a narrow curved valley.
    Every kind has its unique global minimum 0 at `x_opt`.
    """

    kind: str
    constraints: Constraints = field(default_factory=paper_constraints)
    x_opt: tuple[float, ...] = PAPER_OPTIMUM
    period: float = 1.0
    """Rastrigin period (mm)."""
    scale: float = 1.0
    """Rosenbrock length scale (mm)."""
    sleep: float = 0.0
    """Seconds each evaluation sleeps (to test parallelism, kills and resume)."""
    _basis: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in SYNTHETIC_KINDS:
            raise ValueError(f"kind = {self.kind!r} is not one of {SYNTHETIC_KINDS}")
        if not self.constraints.contains(np.array(self.x_opt)):
            raise ValueError(f"x_opt = {self.x_opt} is outside the feasible set {self.constraints.describe()}")
        if not self.sleep >= 0:
            raise ValueError(f"sleep = {self.sleep} is outside the valid range [0, inf)")
        object.__setattr__(self, "_basis", self.constraints.null_basis())

    def __call__(self, x: np.ndarray) -> float:
        if self.sleep:
            time.sleep(self.sleep)
        z = self._basis.T @ (np.asarray(x, dtype=float) - np.array(self.x_opt))
        if self.kind == "quadratic":
            return float(np.sum(z ** 2))
        if self.kind == "rastrigin":
            return float(np.sum(z ** 2 + 10.0 * (1.0 - np.cos(2.0 * np.pi * z / self.period))))
        u = 1.0 + z / self.scale
        return float(np.sum(100.0 * (u[1:] - u[:-1] ** 2) ** 2 + (1.0 - u[:-1]) ** 2))


SYNTHETIC_KINDS = ("quadratic", "rastrigin", "rosenbrock")

OBJECTIVES = SYNTHETIC_KINDS + ("docking",)
"""Names accepted by `make_objective` and `puzzlebot optimize --objective`."""

DOCKING_MISSING = "the docking objective needs models.docking, which is not available yet"


def make_objective(name: str, position: str = "upper", constraints: Constraints | None = None,
                   sleep: float = 0.0, docking_options: dict | None = None, timeout: float | None = None):
    """The objective callable registered under `name`.

    `position` ("upper" or "lower") selects the docking position; the synthetic
    functions do not depend on it. Their optimum is `PAPER_OPTIMUM`, or, when
    `constraints` exclude it, its projection pulled 20 % toward X0. `docking` imports `models.docking` only
    here, and expects a module-level
    `models.docking.evaluate(x: np.ndarray, position: str) -> float | dict`
    (a dict with `"objective"` and `"status"`); `docking_options` are passed to it as keywords (the
    model's `params`, `samples`). `timeout` (s), the evaluations' timeout, is passed to it as `max_seconds`
    when it takes one, so that a solve the timeout gives up on stops too instead of running on in its
    thread (`optimizer.evaluation.evaluate_one`).
    """
    if name not in OBJECTIVES:
        raise ValueError(f"objective = {name!r} is not one of {OBJECTIVES}")
    if position not in POSITIONS:
        raise ValueError(f"position = {position!r} is not one of {POSITIONS}")
    constraints = constraints or paper_constraints()
    if name == "docking":
        try:
            docking = importlib.import_module("models.docking")
        except ImportError as exc:
            raise ValueError(DOCKING_MISSING) from exc
        options = dict(docking_options or {})
        if timeout is not None and "max_seconds" in inspect.signature(docking.evaluate).parameters:
            options["max_seconds"] = timeout
        return functools.partial(docking.evaluate, position=position, **options)
    x_opt = np.array(PAPER_OPTIMUM)
    if not constraints.contains(x_opt):
        # Other bounds: the projection of the default optimum, pulled 20 % toward X0 to be inside.
        x0 = constraints.x0()
        x_opt = constraints.repair(x0 + 0.8 * (constraints.project(x_opt) - x0))
    return Synthetic(name, constraints=constraints, x_opt=tuple(x_opt.tolist()), sleep=sleep)


def docking_available() -> bool:
    """Whether `models.docking` can be imported (for the benchmark)."""
    try:
        importlib.import_module("models.docking")
    except ImportError:
        return False
    return True
