"""Lattice kernels given in Fourier space (docs/physics.md, section 1; paper eq. 14, 17, B1)."""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from epframework.api import FourierKernel, PluginConfig, SceneError, lattice_q2


def _kappa() -> float:
    return Field(1.0, ge=0.0, description="G_{q=0} = −κ: degree of stress non-conservation (κ = 0 conserves)")


class EshelbyConfig(PluginConfig):
    """Scene section of the ``eshelby`` kernel."""
    name: Literal["eshelby"] = "eshelby"
    kappa: float = _kappa()


class Eshelby(FourierKernel):
    """Eshelby propagator on a periodic lattice (paper eq. 14 in 2D, eq. 17 in 3D).

    2D: ``G_q = −4 qx² qy² / (qx² + qy²)²``; 3D (one deviatoric component, ``z`` special):
    ``G_q = −(4 qx² qy² + qz² q²) / q⁴``; ``G_{q=0} = −κ``; ``q_a² = 2 − 2 cos(2π m_a / L_a)``.
    Zero modes: in 2D the lines ``qx = 0`` or ``qy = 0``; in 3D where ``qz = 0`` and ``qx qy = 0``.
    """

    Config = EshelbyConfig

    def fourier(self, shape, rng):
        """``G_q`` on the lattice of ``shape`` (2D or 3D)."""
        if len(shape) == 2:
            qx2, qy2 = lattice_q2(shape)
            num = 4.0 * qx2 * qy2
            q2 = qx2 + qy2
        elif len(shape) == 3:
            qx2, qy2, qz2 = lattice_q2(shape)
            q2 = qx2 + qy2 + qz2
            num = 4.0 * qx2 * qy2 + qz2 * q2
        else:
            raise SceneError(f"kernel.eshelby: needs a 2D or 3D lattice, got lattice.shape of {len(shape)} dimension(s)")
        with np.errstate(invalid="ignore", divide="ignore"):
            g = -num / (q2 * q2)
        g.flat[0] = -self.config.kappa
        return g


def _cubic_invariants(shape, name: str):
    """``q²`` and ``qx²qy² + qy²qz² + qz²qx²`` on a 3D lattice (the invariants of the symmetrized kernels)."""
    if len(shape) != 3:
        raise SceneError(f"kernel.{name}: needs a 3D lattice, got {len(shape)} dimension(s)")
    qx2, qy2, qz2 = lattice_q2(shape)
    return qx2 + qy2 + qz2, qx2 * qy2 + qy2 * qz2 + qz2 * qx2


class SymmetrizedConfig(PluginConfig):
    """Scene section of the ``eshelby_symmetrized`` kernel."""
    name: Literal["eshelby_symmetrized"] = "eshelby_symmetrized"
    kappa: float = _kappa()


class SymmetrizedEshelby3D(FourierKernel):
    """SYNTHETIC kernel, not a physical propagator: the 3D Eshelby kernel averaged over the three
    choices of its special axis (paper section V: "if the interaction kernel is symmetrized
    somehow"), fully symmetric under permutations of ``qx, qy, qz``:
    ``G_q = −[1/3 + (4/3)(qx²qy² + qy²qz² + qz²qx²)/q⁴]``, ``G_0 = −κ``. Its only zero mode is q = 0."""

    Config = SymmetrizedConfig

    def fourier(self, shape, rng):
        """``G_q`` on a 3D lattice."""
        q2, pairs = _cubic_invariants(shape, "eshelby_symmetrized")
        with np.errstate(invalid="ignore", divide="ignore"):
            g = -(q2 * q2 + 4.0 * pairs) / (3.0 * q2 * q2)
        g.flat[0] = -self.config.kappa
        return g


class CubicConfig(PluginConfig):
    """Scene section of the ``eshelby_cubic`` kernel."""
    name: Literal["eshelby_cubic"] = "eshelby_cubic"
    kappa: float = _kappa()


class CubicEshelby3D(FourierKernel):
    """SYNTHETIC kernel, not a physical propagator: a second symmetrization of the 3D Eshelby kernel
    that keeps its soft lines. The 3D kernel ``−(4 qx² qy² + qz² q²)/q⁴`` vanishes on two of the three
    coordinate axes of q-space (the x and y axes); averaging over the special axis
    (``eshelby_symmetrized``) removes every zero mode. This one is symmetric under permutations of
    ``qx, qy, qz`` and vanishes on all three axes:
    ``G_q = −3 (qx²qy² + qy²qz² + qz²qx²)/q⁴`` (between −1, on the diagonals, and 0, on the axes),
    ``G_0 = −κ``. In the plane ``qz = 0`` it is 3/4 of the 2D Eshelby kernel."""

    Config = CubicConfig

    def fourier(self, shape, rng):
        """``G_q`` on a 3D lattice."""
        q2, pairs = _cubic_invariants(shape, "eshelby_cubic")
        with np.errstate(invalid="ignore", divide="ignore"):
            g = -3.0 * pairs / (q2 * q2)
        g.flat[0] = -self.config.kappa
        return g


class QuenchedRandomConfig(PluginConfig):
    """Scene section of the ``quenched_random`` kernel."""
    name: Literal["quenched_random"] = "quenched_random"
    kappa: float = _kappa()


class QuenchedRandom(FourierKernel):
    """Quenched random kernel (paper appendix B): ``G_q = −U(0, 1)`` drawn once per run from the
    run's seed (stream ``kernel``), with ``G_{−q} = G_q`` so that ``G_ij`` is real; ``G_0 = −κ``.
    Works in any dimension."""

    Config = QuenchedRandomConfig

    def fourier(self, shape, rng):
        """``G_q = −U(0, 1)`` drawn from ``rng``, symmetric under ``q → −q``."""
        g = -rng.uniform(0.0, 1.0, size=shape)
        flat = np.arange(g.size).reshape(shape)
        mirror = flat[np.ix_(*[(-np.arange(L)) % L for L in shape])]
        # each pair (q, −q) takes the draw of its lower flat index: symmetric, still U(0, 1) per mode
        g = g.reshape(-1)[np.minimum(flat, mirror)]
        g.flat[0] = -self.config.kappa
        return g
