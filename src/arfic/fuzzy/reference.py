"""A plain-numpy reference of the rule layer (fuzzification, AND = min, activation = max).

Independent of the compiled kernel: the exactness tests and the benchmark build
their centroid oracles on it (each integrates the aggregate its own way).
"""

from __future__ import annotations

import numpy as np


def membership(x: np.ndarray, abcd: tuple[float, float, float, float]) -> np.ndarray:
    """Degree of the trapezoid ``(a, b, c, d)`` at ``x`` (shoulders when a = b or c = d)."""
    a, b, c, d = abcd
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.ones_like(x) if b == a else (x - a) / (b - a)
        down = np.ones_like(x) if d == c else (d - x) / (d - c)
    mu = np.clip(np.minimum(up, down), 0.0, 1.0)
    return np.where((x < a) | (x > d), 0.0, mu)


def rule_activations(system, xs) -> list[np.ndarray]:
    """Per output, the activation of each term: max over its rules of weight · min(antecedents)."""
    mus = []
    for v, x in zip(system.inputs, xs):
        xc = min(max(float(x), v.universe[0]), v.universe[1])
        mus.append({t: float(membership(np.array([xc]), mf.vertices)[0]) for t, mf in v.terms.items()})
    acts = [np.zeros(len(o.terms)) for o in system.outputs]
    for r in system.rules:
        fire = min([mus[i][t] for i, t in enumerate(r.if_) if t is not None], default=1.0) * r.weight
        for k, t in enumerate(r.then):
            if t is not None:
                j = system.outputs[k].term_names.index(t)
                acts[k][j] = max(acts[k][j], fire)
    return acts
