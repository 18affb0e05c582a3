"""Lattice wavenumbers and site sets (pure numpy; no compiled code)."""
from __future__ import annotations

import math
from typing import Sequence, Union

import numpy as np


def lattice_q2(shape: tuple[int, ...]) -> list[np.ndarray]:
    """``q_a² = 2 − 2 cos(2π m_a / L_a)``, ``m_a = 0..L_a−1``, for each axis, broadcastable over the
    grid: the eigenvalues of the periodic lattice Laplacian (docs/physics.md on the paper's misprint)."""
    out = []
    for a, L in enumerate(shape):
        m = np.arange(L)
        q2 = 2.0 - 2.0 * np.cos(2.0 * np.pi * m / L)
        sh = [1] * len(shape)
        sh[a] = L
        out.append(q2.reshape(sh))
    return out


def spread_sites(shape: Sequence[int], count: int) -> np.ndarray:
    """``count`` distinct flat site indices spread over the lattice: a rank-1 (Korobov) lattice rule,
    coordinate ``a`` of point k is ``floor(L_a · frac(k g_a / count))`` with ``g = (1, g_1, ...)``
    and ``g_1`` the integer closest to ``count / φ`` that is coprime with ``count`` (coarse lattices
    where two points coincide: evenly spaced flat indices). ``ValueError`` if ``count`` exceeds the
    number of sites."""
    shape = tuple(int(s) for s in shape)
    n = int(np.prod(shape))
    if count > n:
        raise ValueError(f"{count} sites asked, the lattice has {n}")
    k = np.arange(count, dtype=np.int64)
    gens = [1]
    for a in range(1, len(shape)):
        g = max(1, int(round(count / ((1 + 5 ** 0.5) / 2) ** a)))
        while math.gcd(g, count) != 1 and g < count:
            g += 1
        gens.append(g)
    coords = [np.floor(shape[a] * ((k * gens[a]) % count) / count).astype(np.int64) for a in range(len(shape))]
    flat = np.ravel_multi_index(coords, shape)
    if np.unique(flat).size != count:
        flat = (k * n) // count
    return flat


def pinned_sites(shape: Sequence[int], spec: Union[int, Sequence[int]]) -> np.ndarray:
    """The flat indices of the sites a scene keeps from yielding (``lattice.pinned``): a count spread
    over the lattice (:func:`spread_sites`; 0: none) or the explicit list, as sorted int64."""
    if isinstance(spec, (int, np.integer)):
        return np.sort(spread_sites(shape, int(spec))) if spec else np.zeros(0, dtype=np.int64)
    return np.sort(np.asarray(list(spec), dtype=np.int64))
