"""Test fixtures: random stable closed loops with |L x + D r| <= u_lim rows."""

from __future__ import annotations

import numpy as np


def random_loop(n: int, kappa: int, seed: int, u_lim: float = 1.0) -> dict[str, np.ndarray]:
    """A random stable n-state closed loop (spectral radius 0.9) and its rows for i = 0..kappa.

    Rows are ordered by i, then (+u, -u), so the first two are the current sample's.
    """
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    a *= 0.9 / np.max(np.abs(np.linalg.eigvals(a)))
    b = rng.standard_normal(n)
    c = rng.standard_normal(n)
    lvec = rng.standard_normal(n)
    d = 0.5 + rng.random()
    h, g = [], []
    a_pow = np.eye(n)
    s = np.zeros(n)
    for _ in range(kappa + 1):
        gi = lvec @ s + d
        for sign in (1.0, -1.0):
            h.append(sign * (lvec @ a_pow))
            g.append(sign * gi)
        s = s + a_pow @ b
        a_pow = a_pow @ a
    h_arr = np.array(h)
    return {
        "a": a,
        "b": b,
        "c": c,
        "h": h_arr,
        "g": np.array(g),
        "m": np.full(len(g), u_lim),
        "l": lvec,
        "d": np.array(d),
    }
