"""Model against measurement: compare, diagnose the missing effect, add effects and watch the error fall.

The engine knows nothing of the FEM. A *model* is any object with

    effects: a sequence of `models.effects.Effect` (the candidates it can switch on),
    observations: an `Observations` (measured values, their one-sigma uncertainty, and labels),
    predict(values: dict) -> (n,) predictions, values keyed "effect.param" (missing = the model's baseline),

and optionally `systematic` ((n,) the model's own error, or (draws, n) equally likely draws of it, which
widen the fitted intervals: the parameters' shift under one known error vector is a bias, of either sign
as far as the interval knows, and is added to the 95 % half-width linearly (in quadrature an interval
centred on the biased value covers 0.88 / 0.79 / 0.64 at a bias of 1 / 2 / 5 sigma); the shifts of draws
are a spread, whose RMS is one sigma and enters in quadrature as 1.96 of it), `probes()`,
`predict_probe(values, probe)`, `describe_probe(probe)` for the
extra measurements that could separate two effects. The docking markers are one such model
(`models.docking_calibration.DockingMarkerModel`), the gait's slip series another
(`sim_env.slip_calibration.GaitSlipModel`).

Statistics: residuals are weighted by the observations' sigma, chi2 = sum(((y - f) / sigma)^2), or, where values
share noise (`Observations.shared`: one reference reading in all of a marker's displacements), whitened with
their covariance.
Effects are ranked by BIC = chi2 + k ln n (k fitted parameters). An effect is claimed only if its
chi2 drop passes a likelihood-ratio test at the family-wise level `ALPHA` (Bonferroni over the
candidates) and what is left is consistent with the noise (chi2 goodness of fit at `FIT_ALPHA`).
Two claims whose BIC differ by less than `TIE_BIC` cannot be told apart by these data.

Few model evaluations: one finite-difference column per parameter at the baseline (cached and reused
for the linearised fits of every candidate and pair, the intervals and "which sites it moves"), then
`scipy.optimize.least_squares` with bounds on the real model for the leading candidates, its Jacobian
kept up to date by Broyden updates instead of new finite differences. A parameter whose response is
not monotone (`Param.scan`) is also scanned across its bounds, and its one-parameter fit starts from
the best scanned point (bounded Brent between its neighbours) as well as from the linearised one.
The baseline, the columns and the scans do not depend on each other: `diagnose` and `ladder` evaluate
them first, in `workers` processes (the model must pickle), and then refine the leading candidates'
fits in parallel too (`fit_many`).
"""

from __future__ import annotations

import concurrent.futures
import itertools
import multiprocessing
import os
import pickle
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

ALPHA = 0.01  # family-wise false-claim rate of the likelihood-ratio test
FIT_ALPHA = 1e-3  # a fit whose chi2 goodness-of-fit p-value is below this leaves residual unexplained
TIE_BIC = 2.0  # BIC difference below which two explanations are indistinguishable
REFINE = 4  # candidates refined on the real model after the linearised ranking
MAX_NFEV = 8  # model evaluations per refined fit
LEAD_BIC = 10.0  # only candidates whose linearised BIC is within this of the best are refined
BROYDEN_MIN = 0.1  # secant updates of the Jacobian need a step of at least this many parameter steps
Z95 = 1.959964  # two-sided 95% normal quantile


@dataclass(frozen=True, eq=False)
class Observations:
    """Measured values with their uncertainty and labels; the layout of a model's predictions.

    values, sigma: (n,) in the model's unit (mm for markers); sigma is one sigma, > 0.
    site: (n,) where (a marker id); condition: (n,) when (a load level); component: (n,) which
    coordinate. Errors are vector norms over the components of one (site, condition).
    """

    values: np.ndarray
    sigma: np.ndarray
    site: np.ndarray
    condition: np.ndarray
    component: np.ndarray
    auxiliary: np.ndarray | None = None
    """(n,) bool, True for values that enter the fit but not the error metrics (a scale bar beside the
    specimen: it measures the camera, it is not a marker); None = none."""
    shared: np.ndarray | None = None
    """(n,) the variance (unit^2) of a value's noise that it shares with every other value of its `site` and
    `component`: a displacement is measured minus one reference reading, so the displacements of one
    marker coordinate at every level share that reading's noise. None: every value's noise independent.
    The fit's chi2 then whitens each such group with its covariance, diag(sigma^2) plus the shared
    variance off the diagonal; the error metrics (mm) stay on the values themselves."""

    def __post_init__(self):
        n = len(self.values)
        if self.auxiliary is None:
            object.__setattr__(self, "auxiliary", np.zeros(n, bool))
        for name in ("sigma", "site", "condition", "component", "auxiliary"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"Observations.{name} has {len(getattr(self, name))} entries; need {n}")
        for name, ok, valid in (("values", np.isfinite(np.asarray(self.values, float)), "finite numbers"),
                                ("sigma", np.isfinite(self.sigma) & (np.asarray(self.sigma) > 0), "(0, inf)")):
            if not ok.all():
                i = int(np.flatnonzero(~ok)[0])
                raise ValueError(f"Observations.{name}[{i}] = {getattr(self, name)[i]} is invalid "
                                 f"({self.site[i]}, {self.condition[i]}, {self.component[i]}); valid: {valid}")
        if np.all(self.auxiliary):
            raise ValueError("Observations: every value is auxiliary; the error metrics need at least one")
        if self.shared is not None:
            shared = np.asarray(self.shared, float)
            if len(shared) != n:
                raise ValueError(f"Observations.shared has {len(shared)} entries; need {n}")
            bad = ~(np.isfinite(shared) & (shared >= 0) & (shared < np.asarray(self.sigma) ** 2))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"Observations.shared[{i}] = {shared[i]} is invalid; valid range: [0, sigma^2 = "
                                 f"{self.sigma[i] ** 2}) (a part of the value's own variance)")
        object.__setattr__(self, "_whitener", None)

    def white(self, r: np.ndarray) -> np.ndarray:
        """Residuals (n,) or columns (n, k) in units of their noise, decorrelated: chi2 = sum(white(r)^2)."""
        r = np.asarray(r, float)
        if self.shared is None:
            return r / (self.sigma if r.ndim == 1 else self.sigma[:, None])
        if self._whitener is None:
            object.__setattr__(self, "_whitener", self._whitening())
        return self._whitener @ r

    def _whitening(self) -> np.ndarray:
        # Per group of one (site, component): covariance diag(sigma^2) + sqrt(c_i c_j) off the diagonal, whitened
        # by the inverse of its Cholesky factor.
        n, sigma, shared = len(self.values), np.asarray(self.sigma, float), np.asarray(self.shared, float)
        out = np.zeros((n, n))
        groups: dict[tuple, list[int]] = {}
        for i, key in enumerate(zip(self.site.tolist(), self.component.tolist())):
            groups.setdefault(key, []).append(i)
        for idx in groups.values():
            c = np.sqrt(np.outer(shared[idx], shared[idx]))
            cov = c + np.diag(sigma[idx] ** 2 - shared[idx])
            out[np.ix_(idx, idx)] = np.linalg.inv(np.linalg.cholesky(cov))
        return out

    @property
    def points(self) -> list[tuple[str, str]]:
        """The scored (site, condition) pairs in order of first appearance (auxiliary values left out)."""
        keep = ~self.auxiliary
        return list(dict.fromkeys(zip(self.site[keep].tolist(), self.condition[keep].tolist())))

    def vectors(self, r: np.ndarray) -> np.ndarray:
        """Norm of r over the components of each scored (site, condition): (points,)."""
        keep = ~self.auxiliary
        key = list(zip(self.site[keep].tolist(), self.condition[keep].tolist()))
        idx = {p: i for i, p in enumerate(self.points)}
        out = np.zeros(len(idx))
        np.add.at(out, [idx[k] for k in key], np.asarray(r, float)[keep] ** 2)
        return np.sqrt(out)

    def noise_floor(self) -> float:
        """Expected mean error from the noise alone: the mean of |e| per point, e of k independent components
        of one sigma each (their RMS): the chi distribution's mean, sigma sqrt(2) Gamma((k+1)/2) / Gamma(k/2),
        sigma sqrt(pi/2) for a marker's two components, sigma sqrt(2/pi) for a slip's one."""
        from scipy.special import gammaln

        k = self.vectors(np.ones(len(self.sigma))) ** 2
        s = self.vectors(self.sigma) / np.sqrt(k)
        return float(np.mean(s * np.sqrt(2.0) * np.exp(gammaln((k + 1) / 2) - gammaln(k / 2))))


def error_summary(obs: Observations, pred: np.ndarray) -> dict:
    """Mean (the paper's metric: mean marker displacement error), RMS and max error, and where it concentrates."""
    r = obs.values - pred
    e = obs.vectors(r)
    pts = obs.points
    sites = list(dict.fromkeys(s for s, _ in pts))
    conds = list(dict.fromkeys(c for _, c in pts))
    per_site = {s: float(np.mean([e[i] for i, p in enumerate(pts) if p[0] == s])) for s in sites}
    per_cond = {c: float(np.mean([e[i] for i, p in enumerate(pts) if p[1] == c])) for c in conds}
    share = e**2 / max(np.sum(e**2), np.finfo(float).tiny)
    order = np.argsort(-share)
    k = int(np.searchsorted(np.cumsum(share[order]), 0.8) + 1)
    return {"mean_error_mm": float(np.mean(e)), "rms_error_mm": float(np.sqrt(np.mean(e**2))),
            "max_error_mm": float(np.max(e)), "noise_floor_mm": obs.noise_floor(),
            "chi2": float(np.sum(obs.white(r) ** 2)), "n": len(r),
            "per_site_mm": per_site, "per_condition_mm": per_cond,
            "concentrated_at": [{"site": pts[i][0], "condition": pts[i][1], "error_mm": float(e[i]),
                                 "share": float(share[i])} for i in order[:k]]}


def _key(values: dict) -> tuple:
    return tuple(sorted((k, float(v)) for k, v in values.items()))


def _fit_in_worker(cal: "Calibration", names: tuple):
    """One refined fit in a worker process: (fit, the model evaluations it took, what failed)."""
    before = cal.evaluations
    fit = cal.fit(names)
    return fit, cal.evaluations - before, cal.failed


def _evaluate(model, values: dict):
    """One prediction in a worker process: the array, or the failure's message (a model's own exception
    class need not pickle)."""
    try:
        return np.asarray(model.predict(values), float)
    except RuntimeError as exc:
        return str(exc)


@dataclass(frozen=True, eq=False)
class Fit:
    """One fitted set of effects."""

    effects: tuple[str, ...]
    keys: tuple[str, ...]
    values: np.ndarray
    ci95: np.ndarray
    """(k, 2) 95% confidence interval of each value (chi2-scaled when the fit is worse than the noise)."""
    chi2: float
    k: int
    n: int
    pred: np.ndarray
    refined: bool
    """True when fitted on the model itself, False for the linearised fit on the baseline sensitivities."""
    nfev: int = 0

    @property
    def bic(self) -> float:
        return self.chi2 + self.k * np.log(self.n)

    @property
    def fit_p(self) -> float:
        """Goodness of fit: P(chi2 >= observed) for n - k degrees of freedom."""
        return float(stats.chi2.sf(self.chi2, max(self.n - self.k, 1)))

    def value_dict(self) -> dict[str, float]:
        return dict(zip(self.keys, self.values.tolist()))


class Calibration:
    """The engine for one model: cached baseline, sensitivities, fits, diagnose and ladder."""

    def __init__(self, model, workers: int | None = None):
        """workers: processes for the independent evaluations (baseline, columns, scans) and the leading
        candidates' fits; None: the CPUs this process may use; 1: all in this process."""
        if workers is not None and workers < 1:
            raise ValueError(f"workers = {workers} is outside the valid range [1, inf) (or None: the CPUs)")
        self.model = model
        self.workers = len(os.sched_getaffinity(0)) if workers is None else workers
        self._known: dict = {}
        self._picklable: bool | None = None  # whether the model can go to a worker (checked once)
        self.obs: Observations = model.observations
        self.effects = {e.name: e for e in model.effects}
        self.params = {f"{e.name}.{p.name}": p for e in model.effects for p in e.params}
        self._f0 = None
        self._cols: dict[str, np.ndarray] = {}
        self._scans: dict[str, tuple] = {}
        self.evaluations = 0
        self.failed: set[str] = set()
        """Parameters or candidates whose model evaluations failed (reported by diagnose)."""

    # -- evaluations -------------------------------------------------------------------------------
    def predict(self, values: dict) -> np.ndarray:
        known = self._known.pop(_key(values), None)
        if known is None:
            self.evaluations += 1
            known = np.asarray(self.model.predict(values), float)
        if isinstance(known, str):
            raise RuntimeError(known)
        if not np.isfinite(known).all():  # a solve that diverged without saying so: a failed evaluation
            raise RuntimeError(f"the model's prediction at {values} has {int(np.sum(~np.isfinite(known)))} "
                               "values that are not finite")
        return known

    def prefetch(self, points: list[dict]) -> None:
        """Evaluate the model at `points` in `self.workers` processes; `predict` then takes them from here
        (once each). With one worker, one point, or a model that does not pickle, nothing is done ahead."""
        points = list({_key(v): v for v in points}.values())
        if not self._parallel(len(points)):
            return
        with self._pool(len(points)) as pool:
            for v, out in zip(points, pool.map(_evaluate, [self.model] * len(points), points)):
                self.evaluations += 1
                self._known[_key(v)] = out

    def fit_many(self, groups) -> list["Fit"]:
        """`fit` of each group of effect names (refined on the model), in `self.workers` processes when
        there are several: the fits of different candidates share nothing but the cached columns."""
        groups = [tuple(g) for g in groups]
        if not self._parallel(len(groups)):
            return [self.fit(g) for g in groups]
        with self._pool(len(groups)) as pool:
            done = list(pool.map(_fit_in_worker, [self] * len(groups), groups))
        for _, evaluations, failed in done:
            self.evaluations += evaluations
            self.failed |= failed
        return [f for f, _, _ in done]

    def _parallel(self, jobs: int) -> bool:
        if self.workers < 2 or jobs < 2:
            return False
        if self._picklable is None:
            try:
                pickle.dumps(self.model)
                self._picklable = True
            except (pickle.PicklingError, AttributeError, TypeError):  # e.g. a class defined in a function
                self._picklable = False
        return self._picklable

    def _pool(self, jobs: int):
        return concurrent.futures.ProcessPoolExecutor(min(self.workers, jobs),
                                                      mp_context=multiprocessing.get_context("fork"))

    def _independent(self) -> list[dict]:
        """The evaluations that need no other: baseline, each column's step, each scan's points."""
        pts = [{}] + [{k: self._column_point(k)} for k in self.params if k not in self._cols]
        for k, p in self.params.items():
            if p.scan and k not in self._scans:
                pts += [{k: x} for x in self._scan_points(k)]
        return pts if self._f0 is None else pts[1:]

    def _column_point(self, key: str) -> float:
        p = self.params[key]
        lo, hi = p.bounds
        return p.off + ((hi - p.off) if p.discrete else (p.step if p.off + p.step <= hi else -p.step))

    def _scan_points(self, key: str) -> list[float]:
        p = self.params[key]
        return [float(x) for x in np.linspace(*p.bounds, p.scan) if abs(x - p.off) >= 1e-9 * max(1.0, abs(p.off))]

    @property
    def f0(self) -> np.ndarray:
        """Prediction of the baseline model (no candidate effect switched on)."""
        if self._f0 is None:
            self._f0 = self.predict({})
        return self._f0

    def column(self, key: str) -> np.ndarray:
        """d prediction / d parameter at the baseline, one-sided finite difference with the parameter's step."""
        if key not in self._cols:
            x = self._column_point(key)
            h = x - self.params[key].off
            try:
                self._cols[key] = (self.predict({key: x}) - self.f0) / h
            except RuntimeError:  # no solution one step away: no sensitivity known (infinite interval)
                self.failed.add(key)
                self._cols[key] = np.zeros_like(self.f0)
        return self._cols[key]

    def scan(self, key: str) -> tuple[np.ndarray, list]:
        """The model across a parameter's bounds at `Param.scan` points (cached): (points, predictions).

        Points whose solve fails are left out; the baseline (the `off` value) is always one of them.
        """
        if key not in self._scans:
            p = self.params[key]
            xs, fs = [p.off], [self.f0]
            for x in self._scan_points(key):
                try:
                    fs.append(self.predict({key: x}))
                    xs.append(x)
                except RuntimeError:  # no mechanism there (e.g. no shell left): that part of the bounds is out
                    pass
            order = np.argsort(xs)
            self._scans[key] = (np.asarray(xs)[order], [fs[i] for i in order])
        return self._scans[key]

    def _scanned_start(self, key: str):
        """The best scanned point of a one-parameter fit: (x, prediction, slope there from its neighbours,
        (left, right) neighbours)."""
        xs, fs = self.scan(key)
        c2 = [self.chi2(f) for f in fs]
        b = int(np.argmin(c2))
        lo, hi = max(b - 1, 0), min(b + 1, len(xs) - 1)
        return xs[b], fs[b], (fs[hi] - fs[lo]) / (xs[hi] - xs[lo]), (xs[lo], xs[hi])

    def _bracketed(self, key: str, start) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Minimise chi2 over one scanned parameter between the best scanned point's neighbours (bounded
        Brent: the response may turn within a scan step, where a gradient step would stall) -> (x, pred,
        slope there from the nearest evaluated points on either side, evaluations)."""
        x0, f0, _, (lo, hi) = start
        seen = {float(x0): f0}
        xs, fs = self.scan(key)
        seen.update({float(a): f for a, f in zip(xs, fs) if lo <= a <= hi})

        def chi2_at(x):
            try:
                seen[float(x)] = self.predict({key: float(x)})
            except RuntimeError:  # no solution there: worse than anything seen (finite, for the parabolic steps)
                return 1e30
            return self.chi2(seen[float(x)])

        res = optimize.minimize_scalar(chi2_at, bounds=(lo, hi), method="bounded",
                                       options={"xatol": 0.05 * self.params[key].step, "maxiter": MAX_NFEV})
        best = min(seen, key=lambda a: self.chi2(seen[a]))
        # Neighbours closer than a quarter step would measure the remeshing, not the slope.
        left = [a for a in seen if a < best - 0.25 * self.params[key].step]
        right = [a for a in seen if a > best + 0.25 * self.params[key].step]
        a = max(left) if left else best
        b = min(right) if right else best
        slope = (seen[b] - seen[a]) / (b - a) if b > a else np.zeros_like(f0)
        return np.array([best]), seen[best], slope[:, None], int(res.nfev)

    def chi2(self, pred) -> float:
        return float(np.sum(self.obs.white(self.obs.values - pred) ** 2))

    # -- fits --------------------------------------------------------------------------------------
    def none(self) -> Fit:
        """The baseline as a fit with no parameters."""
        return Fit((), (), np.zeros(0), np.zeros((0, 2)), self.chi2(self.f0), 0, len(self.f0), self.f0, True)

    def fit(self, names, refine: bool = True) -> Fit:
        """Fit the parameters of the named effects together: linearised, then (refine) on the model."""
        names = tuple(names)
        self._check_names(names)
        keys = [k for n in names for k in self.effects[n].keys()]
        disc = [k for k in keys if self.params[k].discrete]
        best = None
        for on in itertools.product(*[(False, True) for _ in disc]):
            fixed = {k: (self.params[k].bounds[1] if o else self.params[k].off) for k, o in zip(disc, on)}
            if disc and not any(on):
                continue  # a switch that is named is switched on
            f = self._fit_continuous(names, keys, fixed, refine)
            if best is None or f.chi2 < best.chi2:
                best = f
        return best

    def _fit_continuous(self, names, keys, fixed, refine) -> Fit:
        free = [k for k in keys if k not in fixed]
        white = self.obs.white
        base = self.f0 + sum((self.column(k) * (v - self.params[k].off) for k, v in fixed.items()),
                             np.zeros_like(self.f0))
        off = np.array([self.params[k].off for k in free])
        lo = np.array([self.params[k].bounds[0] for k in free])
        hi = np.array([self.params[k].bounds[1] for k in free])
        J = np.column_stack([self.column(k) for k in free]) if free else np.zeros((len(base), 0))
        if free:
            lin = optimize.lsq_linear(white(J), white(self.obs.values - base), bounds=(lo - off, hi - off))
            x = off + lin.x
            pred = base + J @ lin.x
        else:
            x, pred = off, base
        # A response that is not monotone: also try the best point of a scan across the bounds.
        start = self._scanned_start(free[0]) if len(free) == 1 and not fixed and self.params[free[0]].scan else None
        if start is not None and not refine and self.chi2(start[1]) < self.chi2(pred):
            x, pred, J = np.array([start[0]]), start[1], start[2][:, None]
        nfev = 0
        if refine:
            # Exact value of the switches and the linearised point on the model, then least squares from there.
            vals = lambda xx: {**fixed, **dict(zip(free, xx.tolist()))}  # noqa: E731
            state = {"x": None, "f": None, "J": J.copy(), "best": None}

            scale = np.array([self.params[k].step for k in free])

            def fun(xx):
                nonlocal nfev
                nfev += 1
                try:
                    f = self.predict(vals(xx))
                except RuntimeError:  # a solve the model cannot carry: steer away, and learn no slope from it
                    return white(self.obs.values - self.f0) + 1e3
                if state["x"] is not None:
                    dx = xx - state["x"]
                    # Secants shorter than a tenth of the steps would measure the remeshing noise, not the slope.
                    if np.linalg.norm(dx / scale) > BROYDEN_MIN:
                        state["J"] += np.outer(f - state["f"] - state["J"] @ dx, dx) / (dx @ dx)
                state["x"], state["f"] = xx.copy(), f
                c2 = self.chi2(f)
                if state["best"] is None or c2 < state["best"][0]:
                    state["best"] = (c2, xx.copy(), f)
                return white(self.obs.values - f)

            if free:
                optimize.least_squares(fun, np.clip(x, lo, hi), jac=lambda xx: -white(state["J"]),
                                       bounds=(lo, hi), x_scale=scale, max_nfev=MAX_NFEV, method="trf")
                if state["best"] is None:  # every point tried failed: the effect cannot be evaluated here
                    return self._failed(names, keys)
                _, x, pred = state["best"]
                J = state["J"]
                if start is not None:  # the local fit, or the bracketed one around the best scanned point
                    xb, fb, jb, nb = self._bracketed(free[0], start)
                    nfev += nb
                    if self.chi2(fb) < self.chi2(pred):
                        x, pred, J = xb, fb, jb
            else:
                nfev = 1
                try:
                    pred = self.predict(vals(x))
                except RuntimeError:
                    return self._failed(names, keys)
        chi2 = self.chi2(pred)
        n, k = len(pred), len(keys)
        ci = np.zeros((len(keys), 2))
        values = np.array([fixed.get(key, np.nan) for key in keys])
        for i, key in enumerate(keys):
            if key in fixed:
                ci[i] = fixed[key]
        if free:
            jw = white(J)
            cov = np.linalg.pinv(jw.T @ jw) * max(1.0, chi2 / max(n - k, 1))
            half = Z95 * np.sqrt(np.maximum(np.diag(cov), 0))
            sysv = getattr(self.model, "systematic", None)
            if sysv is not None:
                # The model's own systematic error moves the fitted values by J+ (its weighted vector): one
                # vector is a bias, added linearly; rows of a 2D one are equally likely draws of it, whose
                # shifts' RMS is a standard deviation, added in quadrature.
                sysv = np.asarray(sysv)
                shifts = np.linalg.pinv(jw) @ white(np.atleast_2d(sysv).T)
                if sysv.ndim == 1:
                    half = half + np.abs(shifts[:, 0])
                else:
                    half = np.hypot(half, Z95 * np.sqrt(np.mean(shifts**2, axis=1)))
            half[np.all(jw == 0, axis=0)] = np.inf
            for j, key in enumerate(free):
                i = keys.index(key)
                values[i] = x[j]
                ci[i] = (x[j] - half[j], x[j] + half[j])
        return Fit(names, tuple(keys), values, ci, chi2, k, n, pred, refine, nfev)

    def _check_names(self, names) -> None:
        unknown = [n for n in names if n not in self.effects]
        if unknown:
            raise ValueError(f"effect {unknown[0]!r} is not one of this model's; valid: {', '.join(self.effects)}")

    def _failed(self, names, keys) -> Fit:
        """A candidate whose model evaluations all failed: ranked last, never claimed."""
        self.failed.add("+".join(names))
        nan = np.full(len(keys), np.nan)
        return Fit(tuple(names), tuple(keys), nan, np.column_stack([nan, nan]), np.inf, len(keys), len(self.f0),
                   self.f0, True)

    # -- reporting ---------------------------------------------------------------------------------
    def moves(self, fit: Fit) -> list[dict]:
        """Sites the fitted effect's sensitivity moves most (share of the predicted change, >= 80% total)."""
        change = np.zeros_like(self.f0)
        for key, v in zip(fit.keys, fit.values):
            p = self.params[key]
            dv = v - p.off if abs(v - p.off) > 0 else p.step
            change += self.column(key) * dv
        pts = self.obs.points
        e = self.obs.vectors(change)
        by_site: dict[str, float] = {}
        for (s, _), v in zip(pts, e):
            by_site[s] = by_site.get(s, 0.0) + v**2
        total = max(sum(by_site.values()), np.finfo(float).tiny)
        out, acc = [], 0.0
        for s, v in sorted(by_site.items(), key=lambda t: -t[1]):
            out.append({"site": s, "share": v / total, "moved_mm": float(np.sqrt(v / len(set(c for _, c in pts))))})
            acc += v / total
            if acc >= 0.8:
                break
        return out

    def significant(self, fit: Fit, against: Fit, tests: int) -> bool:
        """Likelihood-ratio test of `fit` against the nested `against`, Bonferroni over `tests` candidates."""
        dk = max(fit.k - against.k, 1)
        return against.chi2 - fit.chi2 > stats.chi2.isf(ALPHA / max(tests, 1), dk)

    def fit_report(self, fit: Fit, against: Fit) -> dict:
        err = error_summary(self.obs, fit.pred)
        return {"effect": "+".join(fit.effects) or None, "effects": list(fit.effects),
                "params": {k: {"value": float(v), "ci95": [float(a), float(b)], "unit": self.params[k].unit}
                           for k, v, (a, b) in zip(fit.keys, fit.values, fit.ci95)},
                "error_after_mm": err["mean_error_mm"], "rms_after_mm": err["rms_error_mm"],
                "score": float(fit.bic), "delta_bic": float(fit.bic - against.bic), "chi2": fit.chi2,
                "fit_p": fit.fit_p, "residual_explained": 1.0 - fit.chi2 / max(against.chi2, np.finfo(float).tiny),
                "refined": fit.refined, "kind": sorted({self.effects[n].kind for n in fit.effects}),
                "moves": self.moves(fit) if fit.k else []}

    def separation(self, a: Fit, b: Fit) -> dict | None:
        """The extra measurement (from the model's probes) where the two fitted explanations differ most."""
        if not hasattr(self.model, "probes"):
            return None
        sigma = float(np.sqrt(np.mean(self.obs.sigma**2)))
        best = None
        for probe in self.model.probes():
            try:
                d = self.model.predict_probe(a.value_dict(), probe) - self.model.predict_probe(b.value_dict(), probe)
            except (RuntimeError, ValueError):
                continue
            score = float(np.max(np.abs(d)) / sigma)
            if best is None or score > best["separation_sigma"]:
                best = {"measurement": self.model.describe_probe(probe), "probe": probe,
                        "difference_mm": float(np.max(np.abs(d))), "separation_sigma": score}
        return best

    # -- the loop ----------------------------------------------------------------------------------
    def diagnose(self, pairs: bool = True) -> dict:
        """Fit every candidate (and pairs), rank them, and say which one explains the residual, if any."""
        self.prefetch(self._independent())
        none = self.none()
        names = list(self.effects)
        lin = {n: self.fit([n], refine=False) for n in names}
        order = sorted(names, key=lambda n: lin[n].bic)
        lead = [n for n in order[:REFINE] if lin[n].bic <= lin[order[0]].bic + LEAD_BIC]
        refined = dict(zip(lead, self.fit_many([[n] for n in lead])))
        fits = {n: refined.get(n, lin[n]) for n in names}
        singles = sorted(fits.values(), key=lambda f: f.bic)
        tests = len(names)
        pair_fits = []
        if pairs:
            plin = [self.fit(p, refine=False) for p in itertools.combinations(names, 2)]
            plin.sort(key=lambda f: f.bic)
            if plin and plin[0].bic < singles[0].bic:
                plin[0] = self.fit(plin[0].effects)
            pair_fits = sorted(plin, key=lambda f: f.bic)
            tests += len(plin)
        best = singles[0]
        verdict, status = None, "consistent with the noise"
        claim = best if self.significant(best, none, tests) else None
        if pair_fits and self.significant(pair_fits[0], claim or none, tests) \
                and (claim is None or pair_fits[0].bic < claim.bic):
            claim = pair_fits[0]
        if claim is None:
            if none.fit_p < FIT_ALPHA:
                status = "no candidate explains the residual"
        elif claim.fit_p < FIT_ALPHA:
            status = (f"no candidate explains the residual: {'+'.join(claim.effects)} takes "
                      f"{100 * (1 - claim.chi2 / none.chi2):.0f}% of it, the rest is unexplained")
        else:
            verdict = "+".join(claim.effects)
            status = f"explained by {verdict}"
        ties = []
        if claim is not None:
            for other in singles + pair_fits[:3]:
                a, b = set(other.effects), set(claim.effects)
                if a <= b or b <= a:
                    continue  # nested: the same explanation with or without an extra effect
                if abs(other.bic - claim.bic) < TIE_BIC and self.significant(other, none, tests):
                    ties.append((claim, other))
        indist = []
        for a, b in ties:
            indist.append({"pair": ["+".join(a.effects), "+".join(b.effects)], "separate_by": self.separation(a, b)})
        if indist and verdict is not None:
            status = f"{verdict} and {indist[0]['pair'][1]} explain the data equally well; they cannot be told apart"
        return {"verdict": verdict if not indist else None, "status": status,
                "claimed": None if claim is None else list(claim.effects),
                "baseline": {**error_summary(self.obs, none.pred), "score": none.bic, "fit_p": none.fit_p},
                "ranking": [self.fit_report(f, none) for f in singles],
                "pairs": [self.fit_report(f, none) for f in pair_fits[:5]],
                "indistinguishable": [d["pair"] for d in indist], "separations": indist,
                "left": error_summary(self.obs, (claim or none).pred),
                "failed": sorted(self.failed), "model_evaluations": self.evaluations}

    def ladder(self, order=None, max_steps: int = 4) -> dict:
        """Add effects in turn (the given order, or the best next) and report the error after each.

        Without an order, each step weighs adding one effect against adding two at once (two effects that
        only together explain the data, e.g. one that cancels part of the other); a pair is entered as two
        rungs, the stronger one first. A step whose alternative is within TIE_BIC names it.
        """
        self._check_names(order or ())  # before any evaluation
        self.prefetch(self._independent())
        steps = [{"added": None, "effects": [], **self._step(self.none())}]
        chosen, current = [], self.none()
        names = list(self.effects)
        for i in range(len(order) if order else max_steps):
            if order:
                nxt = self.fit(chosen + [order[i]])
                steps.append({"added": order[i], "effects": list(nxt.effects), **self._step(nxt)})
                chosen, current = list(nxt.effects), nxt
                continue
            rest = [n for n in names if n not in chosen]
            if not rest:
                break
            lin1 = {n: self.fit(chosen + [n], refine=False) for n in rest}
            lin2 = sorted((self.fit(chosen + list(p), refine=False) for p in itertools.combinations(rest, 2)),
                          key=lambda f: f.bic)
            tests = len(rest) + len(lin2)
            best1 = sorted(lin1.values(), key=lambda f: f.bic)[:2]
            refined = self.fit_many([f.effects for f in best1] + [f.effects for f in lin2[:2]])
            ones, twos = refined[:len(best1)], refined[len(best1):]
            one = min(ones, key=lambda f: f.bic)
            nxt = one
            if twos:
                two = min(twos, key=lambda f: f.bic)
                if two.bic < one.bic and self.significant(two, one, tests):
                    nxt = two
            if not self.significant(nxt, current, tests):
                break
            added = sorted((n for n in nxt.effects if n not in chosen), key=lambda n: lin1[n].bic)
            ties = ["+".join(n for n in f.effects if n not in chosen) for f in ones + twos
                    if f is not nxt and abs(f.bic - nxt.bic) < TIE_BIC
                    and not (set(f.effects) <= set(nxt.effects) or set(nxt.effects) <= set(f.effects))]
            if len(added) == 2:
                first = self.fit(chosen + added[:1])
                steps.append({"added": added[0], "effects": list(first.effects), **self._step(first)})
            steps.append({"added": added[-1], "effects": list(nxt.effects), "indistinguishable_from": ties,
                          **self._step(nxt)})
            chosen, current = list(nxt.effects), nxt
            if nxt.fit_p >= FIT_ALPHA and not self.significant_remaining(nxt, names, chosen):
                break
        return {"steps": steps, "effects": chosen, "model_evaluations": self.evaluations}

    def significant_remaining(self, fit: Fit, names, chosen) -> bool:
        rest = [n for n in names if n not in chosen]
        return any(self.significant(self.fit(chosen + [n], refine=False), fit, len(rest)) for n in rest)

    def _step(self, fit: Fit) -> dict:
        err = error_summary(self.obs, fit.pred)
        return {"mean_error_mm": err["mean_error_mm"], "rms_error_mm": err["rms_error_mm"],
                "max_error_mm": err["max_error_mm"], "noise_floor_mm": err["noise_floor_mm"],
                "score": float(fit.bic), "fit_p": fit.fit_p,
                "params": {k: float(v) for k, v in zip(fit.keys, fit.values)}}
