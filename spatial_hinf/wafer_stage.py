"""The paper's experimental setup (Fig. 2) as a reproducible benchmark.

A free-free aluminium stage plate of 0.46 m x 0.36 m x 25 mm carries a wafer disc
of 300 mm diameter at its centre. Four actuators ``u_i`` and four sensors ``y_i``
near the corners form the *local* layout used for control; an identification
layout adds a 6 x 5 grid of surface sensors and four extra actuators (paper
Sec. 5.1). The truth keeps 3 rigid-body + 24 flexible modes (so a 3 + 6 mode
model misses dynamics, as in reality); its first flexible mode is at 493 Hz, the
first six lie below 1.81 kHz and are at least 10 % apart, the 7th is at 2.30 kHz.

Normalisation of the truth's modes: rigid-body shapes are exactly ``1``,
``x - x_c`` and ``y - y_c`` (heave in metres, pitch and roll in radians, about
the plate centre ``(x_c, y_c)``), the library's convention (DESIGN.md section 3);
flexible shapes are mass-normalised (``int rho h phi_i^2 = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ._validate import as_array, as_points, check_positive, fail
from .modal import FrequencyResponse, ModalModel
from .plate import FreeFreePlate

__all__ = ["WaferStage"]


@dataclass(frozen=True)
class WaferStage:
    """Benchmark wafer stage: truth model, layouts and simulated measurements.

    Parameters
    ----------
    lx, ly, thickness : float
        Plate dimensions in metres (defaults: 0.46, 0.36, 0.025).
    E, nu, density : float
        Material (defaults: aluminium, 70 GPa, 0.33, 2700 kg/m^3).
    n_truth_flex : int
        Number of flexible modes the truth keeps (>= 20).
    zeta_range : tuple of float
        Modal damping ratios are drawn (fixed seed) uniformly from this range.
    damping_coupling : float
        In [0, 1). 0 gives modal damping; > 0 couples the flexible modes through a
        full, symmetric positive-definite ``D_m`` (non-proportional damping).
    wafer_center, wafer_radius : tuple, float
        The wafer disc D of paper Fig. 2 (default: plate centre, 0.15 m).
    order : int
        Legendre order per direction of the Ritz model.

    Raises
    ------
    InputError
        On invalid dimensions, damping settings or a wafer that leaves the plate.

    Notes
    -----
    The truth is :class:`spatial_hinf.plate.FreeFreePlate` (paper eq. 1) in modal
    form (eqs. 2-3) with damping added as in eq. (2).
    """

    lx: float = 0.46
    ly: float = 0.36
    thickness: float = 0.025
    E: float = 70e9
    nu: float = 0.33
    density: float = 2700.0
    n_truth_flex: int = 24
    zeta_range: tuple[float, float] = (0.006, 0.018)
    damping_coupling: float = 0.0
    wafer_center: tuple[float, float] | None = None
    wafer_radius: float = 0.15
    order: int = field(default=16)

    def __post_init__(self) -> None:
        # the plate validates its own geometry and material
        _ = self.plate
        if not isinstance(self.n_truth_flex, (int, np.integer)) or self.n_truth_flex < 6:
            raise fail("n_truth_flex", "an integer >= 6", repr(self.n_truth_flex))
        z = as_array("zeta_range", self.zeta_range, shape=(2,))
        if not 0 <= z[0] <= z[1] < 1:
            raise fail("zeta_range", "0 <= low <= high < 1", z.tolist())
        if not 0 <= float(self.damping_coupling) < 1:
            raise fail("damping_coupling", "a value in [0, 1)", self.damping_coupling)
        c = (self.lx / 2, self.ly / 2) if self.wafer_center is None else self.wafer_center
        c = as_array("wafer_center", c, shape=(2,))
        r = check_positive("wafer_radius", self.wafer_radius)
        if c[0] - r < 0 or c[0] + r > self.lx or c[1] - r < 0 or c[1] + r > self.ly:
            raise fail("wafer_radius", "a wafer disc inside the plate", f"radius {r} at {c}")
        object.__setattr__(self, "wafer_center", (float(c[0]), float(c[1])))

    # -------------------------------------------------------------- geometry
    @cached_property
    def plate(self) -> FreeFreePlate:
        """The free-free Kirchhoff plate underlying the truth."""
        return FreeFreePlate(self.lx, self.ly, self.thickness, E=self.E, nu=self.nu,
                             density=self.density, order=self.order)

    @property
    def center(self) -> np.ndarray:
        """Plate centre ``(x_c, y_c)``: the reference point of the rigid-body shapes."""
        return np.array([self.lx / 2, self.ly / 2])

    @property
    def wafer(self):
        """The wafer disc as a :class:`spatial_hinf.spatial.Disc` domain."""
        from .spatial import Disc

        return Disc(self.wafer_center, self.wafer_radius)

    def _corners(self, inset_x: float, inset_y: float) -> np.ndarray:
        return np.array([[inset_x, inset_y], [self.lx - inset_x, inset_y],
                         [self.lx - inset_x, self.ly - inset_y], [inset_x, self.ly - inset_y]])

    @property
    def local_actuator_xy(self) -> np.ndarray:
        """The 4 control actuators ``u_1..u_4`` near the corners (m)."""
        return self._corners(0.035, 0.035)

    @property
    def local_sensor_xy(self) -> np.ndarray:
        """The 4 local sensors ``y_1..y_4`` near the corners (m)."""
        return self._corners(0.015, 0.015)

    @property
    def ident_actuator_xy(self) -> np.ndarray:
        """Identification actuators: the 4 control actuators first, then 4 extra."""
        extra = np.array([[0.32, 0.03], [0.14, 0.33], [0.025, 0.23], [0.435, 0.12]])
        extra *= np.array([self.lx / 0.46, self.ly / 0.36])
        return np.vstack([self.local_actuator_xy, extra])

    @property
    def ident_sensor_xy(self) -> np.ndarray:
        """Identification sensors: the 4 local sensors first, then a 6 x 5 surface grid."""
        gx = np.linspace(0.02 * self.lx / 0.46, self.lx - 0.02 * self.lx / 0.46, 6)
        gy = np.linspace(0.02 * self.ly / 0.36, self.ly - 0.02 * self.ly / 0.36, 5)
        XX, YY = np.meshgrid(gx, gy, indexing="ij")
        return np.vstack([self.local_sensor_xy, np.column_stack([XX.ravel(), YY.ravel()])])

    # ----------------------------------------------------------------- truth
    @property
    def n_truth_modes(self) -> int:
        """Number of modes of the truth (3 rigid + ``n_truth_flex``)."""
        return 3 + int(self.n_truth_flex)

    @cached_property
    def _scale(self) -> np.ndarray:
        """Per-mode factors turning the plate's mass-normalised shapes into ours."""
        s = np.ones(self.n_truth_modes)
        p = self.plate
        s[0] = np.sqrt(p.mass)
        s[1] = np.sqrt(p.mass * self.lx ** 2 / 12.0)
        s[2] = np.sqrt(p.mass * self.ly ** 2 / 12.0)
        return s

    @cached_property
    def zeta(self) -> np.ndarray:
        """Damping ratios of the truth (0 for the rigid-body modes)."""
        rng = np.random.default_rng(20170709)
        z = np.zeros(self.n_truth_modes)
        z[3:] = rng.uniform(*self.zeta_range, size=self.n_truth_flex)
        return z

    @cached_property
    def damping_matrix(self) -> np.ndarray:
        """Modal damping matrix ``D_m`` of eq. (2) (full when ``damping_coupling > 0``)."""
        w = self.plate.omega(self.n_truth_modes)
        d = np.sqrt(2.0 * self.zeta * w)
        C = np.eye(self.n_truth_modes)
        if self.damping_coupling > 0:
            rng = np.random.default_rng(1980)
            nf = self.n_truth_flex
            G = rng.standard_normal((nf, nf))
            G = 0.5 * (G + G.T)
            np.fill_diagonal(G, 0.0)
            G /= np.linalg.norm(G, 2)
            C[3:, 3:] += self.damping_coupling * G
        return d[:, None] * C * d[None, :]

    def truth_shapes(self, xy: np.ndarray, n_modes: int | None = None) -> np.ndarray:
        """Mode shapes of the truth at arbitrary points (our normalisation).

        Parameters
        ----------
        xy : array_like, shape (n_points, 2)
            Points on the stage in metres.
        n_modes : int, optional
            Number of modes (default: all of the truth's).

        Returns
        -------
        numpy.ndarray, shape (n_points, n_modes)
        """
        n = self.n_truth_modes if n_modes is None else n_modes
        if not isinstance(n, (int, np.integer)) or not 1 <= n <= self.n_truth_modes:
            raise fail("n_modes", f"an integer in [1, {self.n_truth_modes}]", repr(n_modes))
        return self.plate.shapes(xy, self.n_truth_modes)[:, :n] * self._scale[:n]

    def truth_model(self, sensor_xy: np.ndarray | None = None,
                    actuator_xy: np.ndarray | None = None,
                    n_modes: int | None = None) -> ModalModel:
        """The truth as a :class:`ModalModel` on any sensor/actuator layout.

        Parameters
        ----------
        sensor_xy, actuator_xy : array_like, optional
            Layout (default: the identification layout).
        n_modes : int, optional
            Keep only the first ``n_modes`` modes (default: all).

        Returns
        -------
        ModalModel
        """
        n = self.n_truth_modes if n_modes is None else n_modes
        s_xy = self.ident_sensor_xy if sensor_xy is None else as_points("sensor_xy", sensor_xy)
        a_xy = self.ident_actuator_xy if actuator_xy is None else as_points("actuator_xy",
                                                                            actuator_xy)
        L = self.truth_shapes(s_xy, n)
        R = (self.plate.modal_input(a_xy, self.n_truth_modes) / self._scale[:, None])[:n]
        omega = self.plate.omega(self.n_truth_modes)[:n]
        kw = ({"D_m": self.damping_matrix[:n, :n]} if self.damping_coupling > 0
              else {"zeta": self.zeta[:n]})
        return ModalModel(omega, R, L, n_rigid=3, sensor_xy=s_xy, actuator_xy=a_xy, **kw)

    def model(self, n_flex: int = 6) -> ModalModel:
        """The truth truncated to 3 rigid + ``n_flex`` modes on the identification layout."""
        if not isinstance(n_flex, (int, np.integer)) or not 0 <= n_flex <= self.n_truth_flex:
            raise fail("n_flex", f"an integer in [0, {self.n_truth_flex}]", repr(n_flex))
        return self.truth_model(n_modes=3 + int(n_flex))

    def default_freq(self, n_lines: int = 2400) -> np.ndarray:
        """Default measurement grid: ``n_lines`` lines from 1 Hz to 1.2 x the 6th flexible mode.

        The upper limit stays below the 7th flexible mode (at 1.27 x the 6th for
        this plate), so the band holds exactly the six modes of the design model.
        """
        f6 = self.plate.omega(9)[8] / (2 * np.pi)
        return np.linspace(1.0, 1.2 * f6, int(n_lines))

    def measure_frf(self, freq: np.ndarray | None = None, noise: float = 0.01,
                    seed: int | None = 0) -> FrequencyResponse:
        """Simulated noisy FRF measurement of the identification layout.

        Parameters
        ----------
        freq : array_like, optional
            Frequencies in Hz (default :meth:`default_freq`).
        noise : float
            Relative noise level: each entry gets complex Gaussian noise of standard
            deviation ``noise * (|H| + 0.01 * median_f |H|)`` (relative plus a small
            absolute floor per channel).
        seed : int or None
            Seed of the noise generator.

        Returns
        -------
        FrequencyResponse
            With ``output_xy``, ``input_xy`` and the noise ``variance``.
        """
        f = self.default_freq() if freq is None else as_array("freq", freq, ndim=1)
        noise = check_positive("noise", noise, strict=False)
        truth = self.truth_model()
        H = truth.frf(f)
        sigma = noise * (np.abs(H) + 0.01 * np.median(np.abs(H), axis=0, keepdims=True))
        rng = np.random.default_rng(seed)
        e = (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
        return FrequencyResponse(f, H + sigma * e, output_xy=truth.sensor_xy,
                                 input_xy=truth.actuator_xy, variance=sigma ** 2)

    def mode_table(self, n_flex: int = 6) -> list[dict[str, float]]:
        """Rows ``{"mode", "kind", "freq_hz", "zeta"}`` of the first 3 + ``n_flex`` modes."""
        w = self.plate.omega(self.n_truth_modes)
        return [{"mode": i + 1, "kind": "rigid" if i < 3 else "flexible",
                 "freq_hz": float(w[i] / (2 * np.pi)), "zeta": float(self.zeta[i])}
                for i in range(3 + n_flex)]
