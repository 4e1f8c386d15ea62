"""Free-free Kirchhoff plate by Rayleigh-Ritz (Galerkin projection, paper eq. 1).

The deflection is expanded in tensor products of Legendre polynomials,
``w(x, y) = sum_mn q_mn P_m(xi(x)) P_n(eta(y))``, which contain the three
rigid-body motions (1, x, y) exactly and converge fast for the free-free
boundary conditions (only the essential conditions must be met by the basis,
and a free edge has none). The Galerkin projection of the Kirchhoff plate
equation gives ``M q'' + K q = Q u`` (paper eq. 1) with

.. math::

    M = \\rho h \\int W^\\top W, \\qquad
    K = D \\int w_{xx}^2 + w_{yy}^2 + 2\\nu w_{xx} w_{yy} + 2(1-\\nu) w_{xy}^2,

and ``D = E h^3 / (12 (1 - nu^2))`` the flexural rigidity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
from numpy.polynomial import legendre as npleg

from ._validate import as_points, check_positive, fail

__all__ = ["FreeFreePlate"]


def _legendre_values(order: int, xi: np.ndarray, deriv: int) -> np.ndarray:
    """Normalised Legendre polynomials (unit L2 norm on [-1, 1]) and derivatives."""
    out = np.empty((xi.size, order))
    for m in range(order):
        c = np.zeros(m + 1)
        c[m] = np.sqrt((2 * m + 1) / 2.0)
        out[:, m] = npleg.legval(xi, npleg.legder(c, deriv) if deriv else c)
    return out


@dataclass(frozen=True)
class FreeFreePlate:
    """Rectangular free-free Kirchhoff plate on ``0 <= x <= lx``, ``0 <= y <= ly``.

    Parameters
    ----------
    lx, ly : float
        Plate side lengths in metres.
    thickness : float
        Plate thickness ``h`` in metres.
    E : float
        Young's modulus in Pa.
    nu : float
        Poisson's ratio, in (-1, 0.5).
    density : float
        Mass density in kg/m^3.
    order : int
        Number of Legendre polynomials per direction (``order**2`` Ritz
        functions). 16 gives the first ~30 modes of a square plate to < 0.01 %.

    Raises
    ------
    InputError
        If a dimension or material constant is not positive/finite, ``nu`` is out
        of range or ``order < 3``.

    Notes
    -----
    Implements paper eq. (1), ``M q'' + K q = Q u``, and its modal form eq. (2)
    via the generalised eigenproblem ``(K - omega^2 M) phi = 0``.
    """

    lx: float
    ly: float
    thickness: float
    E: float = field(kw_only=True)
    nu: float = field(kw_only=True)
    density: float = field(kw_only=True)
    order: int = field(default=16, kw_only=True)

    def __post_init__(self) -> None:
        for name in ("lx", "ly", "thickness", "E", "density"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        nu = float(self.nu)
        if not -1.0 < nu < 0.5:
            raise fail("nu", "a Poisson ratio in (-1, 0.5)", nu)
        object.__setattr__(self, "nu", nu)
        if not isinstance(self.order, (int, np.integer)) or self.order < 3:
            raise fail("order", "an integer >= 3 (the basis must contain 1, x, y and bending)",
                       repr(self.order))

    # ------------------------------------------------------------------ basis
    @property
    def D(self) -> float:
        """Flexural rigidity ``E h^3 / (12 (1 - nu^2))`` in N m."""
        return self.E * self.thickness ** 3 / (12.0 * (1.0 - self.nu ** 2))

    @property
    def mass(self) -> float:
        """Total mass in kg."""
        return self.density * self.thickness * self.lx * self.ly

    def _basis(self, xy: np.ndarray, deriv: tuple[int, int] = (0, 0)) -> np.ndarray:
        xi = 2.0 * xy[:, 0] / self.lx - 1.0
        et = 2.0 * xy[:, 1] / self.ly - 1.0
        px = _legendre_values(self.order, xi, deriv[0]) * (2.0 / self.lx) ** deriv[0]
        py = _legendre_values(self.order, et, deriv[1]) * (2.0 / self.ly) ** deriv[1]
        # dof index m*order + n  <->  P_m(x) P_n(y), consistent with np.kron(X, Y)
        return (px[:, :, None] * py[:, None, :]).reshape(xy.shape[0], -1)

    def _gram_1d(self, length: float) -> dict[tuple[int, int], np.ndarray]:
        xg, wg = npleg.leggauss(self.order + 4)
        vals = [_legendre_values(self.order, xg, d) * (2.0 / length) ** d for d in range(3)]
        jac = length / 2.0
        return {(a, b): (vals[a] * (wg * jac)[:, None]).T @ vals[b]
                for a in range(3) for b in range(3)}

    @cached_property
    def mass_matrix(self) -> np.ndarray:
        """Ritz mass matrix ``M`` of eq. (1), shape ``(order**2, order**2)``."""
        # The normalised Legendre polynomials are orthonormal on [-1, 1], so the
        # mass matrix is exactly diagonal; using the closed form (instead of the
        # quadrature, which adds ~1e-14 off-diagonal noise) keeps the rigid-body
        # null space of K exact in the generalised eigenproblem.
        n = self.order ** 2
        return np.eye(n) * (self.density * self.thickness * self.lx * self.ly / 4.0)

    @cached_property
    def stiffness_matrix(self) -> np.ndarray:
        """Ritz stiffness matrix ``K`` of eq. (1) (Kirchhoff bending energy)."""
        gx, gy = self._gram_1d(self.lx), self._gram_1d(self.ly)
        nu = self.nu
        K = (np.kron(gx[2, 2], gy[0, 0]) + np.kron(gx[0, 0], gy[2, 2])
             + nu * (np.kron(gx[2, 0], gy[0, 2]) + np.kron(gx[0, 2], gy[2, 0]))
             + 2.0 * (1.0 - nu) * np.kron(gx[1, 1], gy[1, 1]))
        return self.D * 0.5 * (K + K.T)

    def input_matrix(self, xy: np.ndarray) -> np.ndarray:
        """Point-force input matrix ``Q`` of eq. (1) for vertical forces at ``xy``.

        Parameters
        ----------
        xy : array_like, shape (n_u, 2)
            Force locations in metres.

        Returns
        -------
        numpy.ndarray, shape (order**2, n_u)
        """
        return self._basis(self._points(xy)).T

    def _points(self, xy: np.ndarray) -> np.ndarray:
        pts = as_points("xy", xy)
        tol = 1e-12 * max(self.lx, self.ly)
        out = ((pts[:, 0] < -tol) | (pts[:, 0] > self.lx + tol)
               | (pts[:, 1] < -tol) | (pts[:, 1] > self.ly + tol))
        if np.any(out):
            raise fail("xy", f"points on the plate [0, {self.lx}] x [0, {self.ly}]",
                       f"{int(out.sum())} points outside, e.g. {pts[out][0].tolist()}")
        return pts

    # ----------------------------------------------------------------- modes
    @cached_property
    def _eig(self) -> tuple[np.ndarray, np.ndarray]:
        K, M = self.stiffness_matrix, self.mass_matrix
        # Ritz functions with identically zero bending energy (1, x, y) have exactly
        # zero rows in K; deflate them exactly instead of letting LAPACK round them
        # to ~sqrt(eps)-sized frequencies. The remaining block must be definite.
        null = np.flatnonzero(~np.any(K != 0.0, axis=1))
        keep = np.setdiff1d(np.arange(K.shape[0]), null)
        lam_f, vec_f = scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)])
        lam = np.concatenate([np.zeros(null.size), lam_f])
        vec = np.zeros((K.shape[0], K.shape[0]))
        vec[null, np.arange(null.size)] = 1.0 / np.sqrt(np.diag(M)[null])
        vec[np.ix_(keep, np.arange(null.size, K.shape[0]))] = vec_f
        return lam, vec

    @property
    def eigenvalues(self) -> np.ndarray:
        """Raw generalised eigenvalues ``omega^2`` (rad^2/s^2), ascending, unclamped."""
        return self._eig[0].copy()

    def _check_n(self, n_modes: int) -> int:
        n_max = self.order ** 2 // 4
        if not isinstance(n_modes, (int, np.integer)) or not 1 <= n_modes <= n_max:
            raise fail("n_modes", f"an integer in [1, {n_max}] for order={self.order}",
                       repr(n_modes))
        return int(n_modes)

    def omega(self, n_modes: int) -> np.ndarray:
        """Natural frequencies in rad/s, ascending, the 3 rigid-body modes first (exactly 0).

        Parameters
        ----------
        n_modes : int
            Number of modes, rigid ones included.

        Returns
        -------
        numpy.ndarray, shape (n_modes,)
        """
        n = self._check_n(n_modes)
        w = np.sqrt(np.clip(self._eig[0][:n], 0.0, None))
        w[:3] = 0.0
        return w

    def _modal_vectors(self, n: int) -> np.ndarray:
        """Mass-normalised Ritz vectors; rigid ones are heave, tilt about y, tilt about x."""
        vec = self._eig[1][:, :n].copy()
        # Replace the (arbitrarily mixed) rigid-body eigenvectors by the physical
        # heave / pitch / roll motions about the centroid, mass-normalised.
        xg, wg = npleg.leggauss(self.order + 4)
        X = (xg + 1) * self.lx / 2
        Y = (xg + 1) * self.ly / 2
        XX, YY = np.meshgrid(X, Y, indexing="ij")
        pts = np.column_stack([XX.ravel(), YY.ravel()])
        W = np.outer(wg, wg).ravel() * self.lx * self.ly / 4
        B = self._basis(pts)
        rig = np.column_stack([np.ones(len(pts)), pts[:, 0] - self.lx / 2, pts[:, 1] - self.ly / 2])
        coef = np.linalg.lstsq(B * np.sqrt(W)[:, None], rig * np.sqrt(W)[:, None], rcond=None)[0]
        M = self.mass_matrix
        coef /= np.sqrt(np.einsum("im,ij,jm->m", coef, M, coef))
        vec[:, :3] = coef
        # make the sign deterministic: largest Ritz coefficient positive
        idx = np.argmax(np.abs(vec), axis=0)
        vec *= np.sign(vec[idx, np.arange(n)])
        return vec

    def shapes(self, xy: np.ndarray, n_modes: int) -> np.ndarray:
        """Mass-normalised mode shapes at arbitrary points (``L(rho)`` of eq. 3).

        Parameters
        ----------
        xy : array_like, shape (n_points, 2)
            Points on the plate in metres.
        n_modes : int
            Number of modes, rigid ones included.

        Returns
        -------
        numpy.ndarray, shape (n_points, n_modes)
            ``shapes.T @ ... `` satisfy ``int rho h phi_i phi_j = delta_ij``.
        """
        n = self._check_n(n_modes)
        return self._basis(self._points(xy)) @ self._modal_vectors(n)

    def modal_input(self, xy: np.ndarray, n_modes: int) -> np.ndarray:
        """Modal input matrix ``R = Phi^T Q`` of eq. (2) for point forces at ``xy``."""
        n = self._check_n(n_modes)
        return self._modal_vectors(n).T @ self.input_matrix(xy)

    def frequency_parameters(self, n_modes: int) -> np.ndarray:
        """``lambda = omega a^2 sqrt(rho h / D)`` with ``a = lx`` (for tabulated checks)."""
        return self.omega(n_modes) * self.lx ** 2 * np.sqrt(
            self.density * self.thickness / self.D)
