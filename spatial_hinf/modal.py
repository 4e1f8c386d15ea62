"""Grey-box modal model (paper eqs. 2-4) and measured MIMO frequency-response data.

The model is

.. math::

    I\\ddot\\eta + D_m \\dot\\eta + \\Omega^2 \\eta = R u, \\qquad
    \\hat z = \\hat L \\eta,

with state ``x = [eta; eta']`` so that ``A = [[0, I], [-Omega^2, -D_m]]``,
``B = [[0], [R]]`` and ``C = [L_hat, 0]`` (DESIGN.md section 3).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.linalg

from ._files import atomic_write, output_path, read_npz
from ._validate import as_array, as_points, check_positive, fail, readonly
from .errors import InputError

__all__ = ["ModalModel", "FrequencyResponse"]


def _index(name: str, sel: Iterable[int] | None, n: int) -> np.ndarray:
    if sel is None:
        return np.arange(n)
    try:
        idx = np.asarray(list(sel), dtype=int)
    except (TypeError, ValueError):
        raise fail(name, "a sequence of integer indices", repr(sel)) from None
    if idx.ndim != 1 or idx.size == 0 or np.any(idx < 0) or np.any(idx >= n):
        raise fail(name, f"non-empty indices in [0, {n})", idx.tolist())
    return idx


@dataclass(frozen=True)
class ModalModel:
    """Modal mechanical model of paper eqs. (2)-(4), continuous time.

    Parameters
    ----------
    omega : array_like, shape (n_m,)
        Natural frequencies in rad/s, non-negative and non-decreasing within the
        flexible modes; the first ``n_rigid`` entries are rigid-body modes and must
        be exactly 0.
    R : array_like, shape (n_m, n_u)
        Modal input matrix :math:`\\mathcal{R} = \\Phi^\\top Q` of eq. (2).
    L_hat : array_like, shape (n_s, n_m)
        Sampled mode shapes :math:`\\hat{\\mathcal{L}}` of eq. (4): row ``i`` holds
        every mode at sensor ``i``, column ``j`` mode ``j`` on all sensors.
    zeta : array_like, shape (n_m,), optional
        Modal damping ratios (``D_m = diag(2 zeta_i omega_i)``). Exactly one of
        ``zeta`` and ``D_m`` must be given.
    D_m : array_like, shape (n_m, n_m), optional
        Full viscous modal damping matrix (symmetric positive semi-definite).
    n_rigid : int
        Number of rigid-body modes (listed first).
    sensor_xy, actuator_xy : array_like, shape (n_s, 2) / (n_u, 2), optional
        Sensor and actuator coordinates on the stage surface in metres.

    Raises
    ------
    InputError
        On wrong shapes, non-finite values, negative damping, rigid modes with
        nonzero frequency, or both/neither of ``zeta``/``D_m``.
    """

    omega: np.ndarray
    R: np.ndarray
    L_hat: np.ndarray
    zeta: np.ndarray | None = field(default=None, kw_only=True)
    D_m: np.ndarray | None = field(default=None, kw_only=True)
    n_rigid: int = field(default=0, kw_only=True)
    sensor_xy: np.ndarray | None = field(default=None, kw_only=True)
    actuator_xy: np.ndarray | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        omega = as_array("omega", self.omega, ndim=1)
        n_m = omega.size
        if n_m == 0:
            raise fail("omega", "at least one mode", "an empty array")
        R = as_array("R", self.R, ndim=2)
        if R.shape[0] != n_m:
            raise fail("R", f"shape ({n_m}, n_u) (one row per mode)", f"shape {R.shape}")
        L_hat = as_array("L_hat", self.L_hat, ndim=2)
        if L_hat.shape[1] != n_m:
            raise fail("L_hat", f"shape (n_s, {n_m}) (one column per mode)", f"shape {L_hat.shape}")
        if not isinstance(self.n_rigid, (int, np.integer)) or not 0 <= self.n_rigid <= n_m:
            raise fail("n_rigid", f"an integer in [0, {n_m}]", repr(self.n_rigid))
        n_rigid = int(self.n_rigid)
        if np.any(omega[:n_rigid] != 0.0):
            raise fail("omega", f"exactly 0 for the {n_rigid} rigid-body modes", omega[:n_rigid])
        if np.any(omega[n_rigid:] <= 0.0):
            raise fail("omega", "positive frequencies for the flexible modes",
                       omega[n_rigid:][omega[n_rigid:] <= 0])
        if (self.zeta is None) == (self.D_m is None):
            raise fail("zeta/D_m", "exactly one of zeta (modal) or D_m (viscous) damping",
                       "both" if self.zeta is not None else "neither")
        if self.zeta is not None:
            zeta = as_array("zeta", self.zeta, shape=(n_m,))
            if np.any(zeta < 0):
                raise fail("zeta", "non-negative damping ratios", zeta[zeta < 0])
            set_(self, "zeta", readonly(zeta))
        else:
            D_m = as_array("D_m", self.D_m, shape=(n_m, n_m))
            if not np.allclose(D_m, D_m.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(D_m).max())):
                raise fail("D_m", "a symmetric matrix", "an asymmetric matrix")
            D_m = 0.5 * (D_m + D_m.T)
            ev = np.linalg.eigvalsh(D_m)
            if ev.min() < -1e-10 * max(1.0, abs(ev).max()):
                raise fail("D_m", "positive semi-definite damping",
                           f"min eigenvalue {ev.min():.3g}")
            set_(self, "D_m", readonly(D_m))
        if self.sensor_xy is not None:
            xy = as_points("sensor_xy", self.sensor_xy, L_hat.shape[0])
            set_(self, "sensor_xy", readonly(xy))
        if self.actuator_xy is not None:
            set_(self, "actuator_xy",
                 readonly(as_points("actuator_xy", self.actuator_xy, R.shape[1])))
        set_(self, "omega", readonly(omega))
        set_(self, "R", readonly(R))
        set_(self, "L_hat", readonly(L_hat))
        set_(self, "n_rigid", n_rigid)

    # ------------------------------------------------------------------ sizes
    @property
    def n_modes(self) -> int:
        """Number of modes ``n_m``."""
        return self.omega.size

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``n_u``."""
        return self.R.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of sensor outputs ``n_s``."""
        return self.L_hat.shape[0]

    @property
    def freq_hz(self) -> np.ndarray:
        """Natural frequencies in Hz."""
        return self.omega / (2 * np.pi)

    @property
    def damping_matrix(self) -> np.ndarray:
        """The modal damping matrix ``D_m`` of eq. (2) (built from ``zeta`` if modal)."""
        if self.D_m is not None:
            return self.D_m.copy()
        return np.diag(2.0 * self.zeta * self.omega)

    # ------------------------------------------------------------- operations
    def select(self, inputs: Iterable[int] | None = None,
               outputs: Iterable[int] | None = None) -> ModalModel:
        """Sub-model with a subset of inputs and/or outputs (modes unchanged).

        Parameters
        ----------
        inputs, outputs : sequence of int, optional
            Indices to keep (default: all).

        Returns
        -------
        ModalModel

        Raises
        ------
        InputError
            If an index is out of range.
        """
        iu = _index("inputs", inputs, self.n_inputs)
        iy = _index("outputs", outputs, self.n_outputs)
        return dataclasses.replace(
            self, R=self.R[:, iu], L_hat=self.L_hat[iy],
            sensor_xy=None if self.sensor_xy is None else self.sensor_xy[iy],
            actuator_xy=None if self.actuator_xy is None else self.actuator_xy[iu])

    def frf(self, freq: np.ndarray) -> np.ndarray:
        """Frequency response ``L_hat (Omega^2 - w^2 I + j w D_m)^{-1} R`` (eqs. 2, 4).

        Parameters
        ----------
        freq : array_like, shape (n_freq,)
            Frequencies in Hz (strictly positive when rigid modes are present).

        Returns
        -------
        numpy.ndarray, complex, shape (n_freq, n_s, n_u)

        Raises
        ------
        InputError
            If ``freq`` is not finite, or zero while the model has rigid modes.
        """
        f = as_array("freq", freq, ndim=1)
        if self.n_rigid and np.any(f == 0):
            raise fail("freq", "nonzero frequencies (the model has rigid-body poles at 0)", "0 Hz")
        w = 2 * np.pi * f
        if self.D_m is None:
            g = 1.0 / (self.omega[None, :] ** 2 - w[:, None] ** 2
                       + 2j * self.zeta[None, :] * self.omega[None, :] * w[:, None])
            return np.einsum("sm,km,mu->ksu", self.L_hat, g, self.R)
        K2 = np.diag(self.omega ** 2)
        out = np.empty((f.size, self.n_outputs, self.n_inputs), dtype=complex)
        for k, wk in enumerate(w):
            out[k] = self.L_hat @ np.linalg.solve(K2 - wk ** 2 * np.eye(self.n_modes)
                                                  + 1j * wk * self.D_m, self.R)
        return out

    def _abcd(self, outputs: str) -> tuple[np.ndarray, ...]:
        n = self.n_modes
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.diag(self.omega ** 2), -self.damping_matrix]])
        B = np.vstack([np.zeros((n, self.n_inputs)), self.R])
        if outputs == "sensors":
            C = np.hstack([self.L_hat, np.zeros((self.n_outputs, n))])
        elif outputs == "modal":
            C = np.hstack([np.eye(n), np.zeros((n, n))])
        else:
            raise fail("outputs", "'sensors' or 'modal'", repr(outputs))
        return A, B, C, np.zeros((C.shape[0], self.n_inputs))

    def to_statespace(self, outputs: str = "sensors") -> control.StateSpace:
        """Continuous-time state-space realisation with state ``[eta; eta']``.

        Parameters
        ----------
        outputs : {"sensors", "modal"}
            ``"sensors"``: output ``z_hat = L_hat eta`` (eq. 4); ``"modal"``: output
            ``eta`` (the system ``G_eta`` of paper Fig. 6).

        Returns
        -------
        control.StateSpace
        """
        return control.ss(*self._abcd(outputs))

    def discretize(self, Ts: float, outputs: str = "sensors") -> control.StateSpace:
        """Zero-order-hold discretisation (paper Sec. 4.1: the output map is unchanged).

        Parameters
        ----------
        Ts : float
            Sample time in seconds.
        outputs : {"sensors", "modal"}
            As in :meth:`to_statespace`.

        Returns
        -------
        control.StateSpace
            Discrete-time system with ``dt = Ts``.

        Raises
        ------
        InputError
            If ``Ts`` is not positive.
        """
        Ts = check_positive("Ts", Ts)
        A, B, C, D = self._abcd(outputs)
        n, m = B.shape
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:] = A * Ts, B * Ts
        E = scipy.linalg.expm(M)
        return control.ss(E[:n, :n], E[:n, n:], C, D, Ts)


@dataclass(frozen=True)
class FrequencyResponse:
    """Measured MIMO frequency-response data (paper Sec. 3.2 and 5.1, Fig. 8).

    Parameters
    ----------
    freq : array_like, shape (n_freq,)
        Frequencies in Hz, strictly increasing and positive.
    H : array_like, complex, shape (n_freq, n_out, n_in)
        Frequency response (output over input).
    output_xy, input_xy : array_like, shape (n_out, 2) / (n_in, 2), optional
        Sensor and actuator coordinates in metres.
    variance : array_like, shape (n_freq, n_out, n_in), optional
        Noise variance of each entry of ``H`` (non-negative).

    Raises
    ------
    InputError
        On wrong shapes, non-finite values or non-increasing ``freq``.
    """

    freq: np.ndarray
    H: np.ndarray
    output_xy: np.ndarray | None = field(default=None, kw_only=True)
    input_xy: np.ndarray | None = field(default=None, kw_only=True)
    variance: np.ndarray | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        freq = as_array("freq", self.freq, ndim=1)
        if freq.size == 0 or np.any(freq <= 0) or np.any(np.diff(freq) <= 0):
            raise fail("freq", "strictly increasing positive frequencies in Hz",
                       "non-increasing or non-positive values")
        H = as_array("H", self.H, ndim=3, complex_ok=True)
        if H.shape[0] != freq.size:
            raise fail("H", f"shape ({freq.size}, n_out, n_in) (one slice per frequency)",
                       f"shape {H.shape}")
        if H.shape[1] == 0 or H.shape[2] == 0:
            raise fail("H", "at least one output and one input", f"shape {H.shape}")
        set_(self, "freq", readonly(freq))
        set_(self, "H", readonly(H))
        if self.output_xy is not None:
            set_(self, "output_xy", readonly(as_points("output_xy", self.output_xy, H.shape[1])))
        if self.input_xy is not None:
            set_(self, "input_xy", readonly(as_points("input_xy", self.input_xy, H.shape[2])))
        if self.variance is not None:
            v = as_array("variance", self.variance, shape=H.shape)
            if np.any(v < 0):
                raise fail("variance", "non-negative values", "negative values")
            set_(self, "variance", readonly(v))

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.H.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return self.H.shape[2]

    def to_frd(self) -> control.FrequencyResponseData:
        """The data as python-control's FRD: ``(n_out, n_in, n_freq)`` at ``omega`` in rad/s.

        Returns
        -------
        control.FrequencyResponseData
        """
        return control.FrequencyResponseData(np.transpose(self.H, (1, 2, 0)).copy(),
                                             2 * np.pi * self.freq)

    @classmethod
    def from_frd(cls, frd: control.FrequencyResponseData, *, output_xy: Any = None,
                 input_xy: Any = None, variance: Any = None) -> FrequencyResponse:
        """Build from python-control's FRD (response ``(n_out, n_in, n_freq)``, rad/s).

        Parameters
        ----------
        frd : control.FrequencyResponseData
            Continuous-time frequency response data.
        output_xy, input_xy, variance : array_like, optional
            As in the constructor (FRD objects carry no geometry or variance).

        Returns
        -------
        FrequencyResponse
            ``freq = omega / (2 pi)`` in Hz, ``H`` moved to ``(n_freq, n_out, n_in)``.

        Raises
        ------
        InputError
            If ``frd`` is not an FRD object, or its data fail the constructor's checks.
        """
        if not isinstance(frd, control.FrequencyResponseData):
            raise fail("frd", "a control.FrequencyResponseData", type(frd).__name__)
        # ``frdata`` (python-control >= 0.10.1) replaces the deprecated ``fresp``
        data = getattr(frd, "frdata", None)
        data = frd.fresp if data is None else data
        H = np.asarray(data).reshape(frd.noutputs, frd.ninputs, -1)
        return cls(np.asarray(frd.omega) / (2 * np.pi), np.transpose(H, (2, 0, 1)),
                   output_xy=output_xy, input_xy=input_xy, variance=variance)

    def save(self, path: str | os.PathLike) -> Path:
        """Save to a ``.npz`` file atomically (temporary file, then rename).

        Parameters
        ----------
        path : path-like
            Target file; ``.npz`` is appended if missing.

        Returns
        -------
        pathlib.Path
            The file written.

        Raises
        ------
        InputError
            On an empty name or a missing / unwritable directory.
        """
        path = output_path("path", path, ".npz")
        arrays = {k: getattr(self, k) for k in ("freq", "H", "output_xy", "input_xy", "variance")
                  if getattr(self, k) is not None}
        return atomic_write(path, lambda fh: np.savez(fh, format_version=np.array(1), **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> FrequencyResponse:
        """Load data written by :meth:`save` (validated like the constructor).

        Parameters
        ----------
        path : path-like

        Returns
        -------
        FrequencyResponse

        Raises
        ------
        InputError
            If the file is missing, damaged or not written by :meth:`save`; the
            message names the file.
        """
        what = "an .npz written by FrequencyResponse.save"
        data = read_npz(path, what)
        if "freq" not in data or "H" not in data:
            raise fail("path", what, f"{path} with keys {sorted(data)}")
        kw = {k: data[k] for k in ("output_xy", "input_xy", "variance") if k in data}
        try:
            return cls(data["freq"], data["H"], **kw)
        except InputError as exc:
            raise fail("path", what, f"{path} whose {exc}") from None
