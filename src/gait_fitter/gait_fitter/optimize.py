"""Small derivative-free maximisers: golden section, bounded Nelder-Mead, compass search.

The first two are ask/tell generators (they yield points and are sent their values), so that a search can be
advanced a few evaluations at a time (:mod:`gait_fitter.scheduler`); :func:`golden_max` and
:func:`nelder_mead_max` drive them with a plain function, :func:`drive_gen` with a generator function.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from typing import Any

import numpy as np

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0

#: An ask/tell optimiser: yields points, is sent their values, returns ``(x_best, f_best, evaluations)``.
AskTell = Generator[Any, float, tuple[Any, float, int]]


def golden_ask(lo: float, hi: float, tol: float) -> AskTell:
    """Golden-section search as an ask/tell generator: yields points, is sent their values.

    Returns (``StopIteration.value``) ``(x_best, f_best, evaluations)``; ends excluded. Driving it with
    ``f`` (:func:`golden_max`) or incrementally (the fitter's budgeted searches) gives the same points.
    """
    a, b = float(lo), float(hi)
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc = yield c
    fd = yield d
    n = 2
    best = (c, fc) if fc >= fd else (d, fd)
    while b - a > tol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = yield c
            n += 1
            if fc > best[1]:
                best = (c, fc)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = yield d
            n += 1
            if fd > best[1]:
                best = (d, fd)
    return best[0], best[1], n


def nelder_mead_ask(x0: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                    max_evals: int, xtol: float) -> AskTell:
    """Bounded (clipped) Nelder-Mead maximisation as an ask/tell generator (see :func:`golden_ask`)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    x0 = np.clip(np.asarray(x0, float), lo, hi)
    n = x0.size
    simplex = [x0]
    for i in range(n):
        x = x0.copy()
        x[i] = x[i] + step[i] if x[i] + step[i] <= hi[i] else x[i] - step[i]
        simplex.append(np.clip(x, lo, hi))
    vals = []
    for x in simplex:
        vals.append((yield x))
    evals = n + 1
    while evals < max_evals:
        order = np.argsort(vals)[::-1]  # best first
        simplex = [simplex[i] for i in order]
        vals = [vals[i] for i in order]
        if max(np.max(np.abs(s - simplex[0])) for s in simplex[1:]) < xtol:
            break
        centroid = np.mean(simplex[:-1], axis=0)
        worst = simplex[-1]
        xr = np.clip(centroid + (centroid - worst), lo, hi)
        fr = yield xr
        evals += 1
        if fr > vals[0]:
            xe = np.clip(centroid + 2.0 * (centroid - worst), lo, hi)
            fe = yield xe
            evals += 1
            simplex[-1], vals[-1] = (xe, fe) if fe > fr else (xr, fr)
        elif fr > vals[-2]:
            simplex[-1], vals[-1] = xr, fr
        else:
            xc = np.clip(centroid + 0.5 * (worst - centroid), lo, hi) if fr <= vals[-1] else \
                np.clip(centroid + 0.5 * (xr - centroid), lo, hi)
            fc = yield xc
            evals += 1
            if fc > max(fr, vals[-1]):
                simplex[-1], vals[-1] = xc, fc
            else:  # shrink toward the best
                for i in range(1, n + 1):
                    simplex[i] = simplex[0] + 0.5 * (simplex[i] - simplex[0])
                    vals[i] = yield simplex[i]
                    evals += 1
    i = int(np.argmax(vals))
    return simplex[i], float(vals[i]), evals


def drive(opt: AskTell, f: Callable[[Any], float]) -> tuple[Any, float, int]:
    """Run an ask/tell optimiser with a plain function ``f``."""
    try:
        x = next(opt)
        while True:
            x = opt.send(f(x))
    except StopIteration as e:
        result: tuple[Any, float, int] = e.value
        return result


def drive_gen(opt: AskTell, f_g: Callable[[Any], Generator[None, None, float]]
              ) -> Generator[None, None, tuple[Any, float, int]]:
    """Run an ask/tell optimiser with a generator function ``f_g`` (``yield from``-able, returns the value)."""
    try:
        x = next(opt)
        while True:
            v = yield from f_g(x)
            x = opt.send(v)
    except StopIteration as e:
        result: tuple[Any, float, int] = e.value
        return result


def golden_max(f: Callable[[float], float], lo: float, hi: float, tol: float) -> tuple[float, float, int]:
    """Maximise a unimodal ``f`` on ``[lo, hi]`` by golden-section search.

    Returns ``(x_best, f_best, evaluations)``; the best evaluated point (ends excluded) is returned.
    """
    return drive(golden_ask(lo, hi, tol), f)


def nelder_mead_max(f: Callable[[np.ndarray], float], x0: np.ndarray, step: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, *, max_evals: int, xtol: float) -> tuple[np.ndarray, float, int]:
    """Maximise ``f`` with a bounded (clipped) Nelder-Mead simplex; returns ``(x, f, evaluations)``."""
    return drive(nelder_mead_ask(x0, step, lo, hi, max_evals=max_evals, xtol=xtol), f)


#: Prior of one value: (mean, SD, low bound, high bound).
Prior = tuple[float, float, float, float]
#: A generator function scoring a candidate (name -> value): yields after each render, returns the likelihood term.
Likelihood = Callable[[dict[str, float]], Generator[None, None, float]]


def posterior_search(likelihood: Likelihood, x0: dict[str, float], prior: dict[str, Prior],
                     stages: list[list[str]], scale: float, *, tol: float, max_evals: int,
                     spans: dict[str, float] | None = None, confidence: bool = True,
                     on_eval: Callable[[list[str]], None] | None = None
                     ) -> Generator[None, None, tuple[dict[str, float], dict[str, float]]]:
    """Maximise ``likelihood(x) - scale * sum(z^2) / 2``, z = (x - prior mean) / prior SD, stage by stage.

    ``likelihood`` is in the units of the objective (the fitter: mean RQI), ``scale`` is how much of it is one
    nat (so the objective is ``scale`` times the log posterior; 0 = no prior). Each stage (a list of names)
    is searched with the others fixed: one name by golden section, several by a bounded Nelder-Mead
    (``max_evals``, initial step a quarter of the bracket), within the prior's bounds (and within
    +-``spans[name]`` of the start when given). With ``confidence`` and ``scale`` > 0, at each stage's
    optimum the objective's curvature along each value gives its posterior SD (central differences at half a
    prior SD; the prior SD where the curvature is not negative, i.e. the data say nothing). Returns
    ``(values, posterior SDs)`` (SDs empty without confidence); a generator like ``likelihood``.
    """
    tuned = [k for st in stages for k in st]
    x = dict(x0)
    memo: dict[tuple[float, ...], float] = {}
    sd: dict[str, float] = {}

    def objective(v: dict[str, float]) -> Generator[None, None, float]:
        key = tuple(round(v[k], 9) for k in sorted(v))
        if key not in memo:
            q = yield from likelihood(v)
            memo[key] = q - scale * sum(((v[k] - prior[k][0]) / prior[k][1]) ** 2 for k in tuned) / 2.0
        return memo[key]

    for names in stages:
        lo = np.array([prior[k][2] for k in names], float)
        hi = np.array([prior[k][3] for k in names], float)
        cur = np.array([x[k] for k in names], float)
        if spans is not None:
            sp = np.array([spans.get(k, math.inf) for k in names])
            lo, hi = np.maximum(lo, cur - sp), np.minimum(hi, cur + sp)

        def f_v(vec: float | np.ndarray, names: list[str] = names, base: dict[str, float] = x
                ) -> Generator[None, None, float]:
            if on_eval is not None:
                on_eval(names)
            return objective({**base, **{k: float(val) for k, val in zip(names, np.atleast_1d(vec), strict=True)}})

        if len(names) == 1:
            best, _, _ = yield from drive_gen(golden_ask(lo[0], hi[0], tol), f_v)
            res = [best]
        else:
            res, _, _ = yield from drive_gen(nelder_mead_ask(np.clip(cur, lo, hi), 0.25 * (hi - lo), lo, hi,
                                                             max_evals=max_evals, xtol=tol), f_v)
        x.update({k: float(v) for k, v in zip(names, res, strict=True)})
        if confidence and scale > 0:
            s_opt = yield from objective(x)
            for k in names:
                h = 0.5 * prior[k][1]
                s_lo = yield from objective({**x, k: x[k] - h})
                s_hi = yield from objective({**x, k: x[k] + h})
                precision = -(s_lo - 2.0 * s_opt + s_hi) / (h * h) / scale
                sd[k] = float(min(prior[k][1], 1.0 / math.sqrt(precision))) if precision > 0 else float(prior[k][1])
    return x, sd


def optimize_pose(f: Callable[[np.ndarray], float], x0: np.ndarray, step: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray, *, max_evals: int, min_step_frac: float = 0.05) -> tuple[np.ndarray, float, int]:
    """Maximise ``f`` by compass (pattern) search from ``x0``: try +-step per coordinate, halve when stuck.

    Returns ``(x_best, f_best, evaluations)``.
    """
    x = np.clip(np.asarray(x0, float).copy(), lo, hi)
    step = np.asarray(step, float).copy()
    s_min = step * min_step_frac
    fx = f(x)
    evals = 1
    while evals < max_evals and np.any(step > s_min):
        improved = False
        for i in range(x.size):
            if step[i] <= s_min[i]:
                continue
            for sgn in (1.0, -1.0):
                if evals >= max_evals:
                    break
                y = x.copy()
                y[i] = min(hi[i], max(lo[i], y[i] + sgn * step[i]))
                if y[i] == x[i]:
                    continue
                fy = f(y)
                evals += 1
                if fy > fx:
                    x, fx, improved = y, fy, True
                    break
        if not improved:
            step *= 0.5
    return x, fx, evals


__all__ = ['AskTell', 'Likelihood', 'Prior', 'drive', 'drive_gen', 'golden_ask', 'golden_max', 'nelder_mead_ask',
           'nelder_mead_max', 'posterior_search',
           'optimize_pose']
