"""Global and local preview H-infinity feedforward (paper Sec. 4-5, eqs. 5-9).

The design minimises ``||W_e C_perf (E_ref z^-tau - N Q) W_r0||_inf`` over stable
``Q`` and returns ``K = M Q`` (docs "How hinfsyn works", traps), where ``G_eta = N M^{-1}``:

* global (paper Sec. 4): ``C_perf = Lt`` with ``Lt^T Lt = Upsilon`` (Lemma 1,
  eq. 6), ``E_ref = Lt E_0`` -- the weighted spatial induced norm of eq. (7);
* local (paper Sec. 5.2): ``C_perf = L(rho_bar)`` at the 4 local sensors,
  ``E_ref = I_4``, ``W_r = f_1 I_4``, ``W_e = I_4``.

Three solvers give the same optimum: ``"lmi"`` and ``"riccati"`` through the
generic output-feedback engine :func:`spatial_hinf.hinfsyn`, and ``"fast"``,
which exploits that the measurement is the reference itself (``y = w``, a
disturbance-feedforward problem): the optimum equals the full-information one,
found with one algebraic Riccati equation per gamma level.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from ._files import atomic_write, digest, output_path, read_npz
from ._validate import as_array, as_points, check_positive, fail
from .errors import CertificateError, SolverError
from .lti import bilinear_c2d, dc_gain, dlsim, inverse, make_ss, p11_peak, spectral_bound, ss_data
from .modal import ModalModel
from .plant import (
    GeneralizedPlant,
    coprime_factors,
    design_model,
    discrete_weight,
    lowpass2,
    reference_weight,
    rigid_feedback,
    tf_ss,
    tracking_plant,
)
from .synthesis import Certificate, hinfsyn
from .synthesis.certificate import certify
from .synthesis.full_information import FullInformation
from .synthesis.preview import BRACKET_RTOL, PreviewFullInformation

__all__ = [
    "FeedforwardDesign",
    "default_reference_weight",
    "design_global_feedforward",
    "design_local_feedforward",
    "load_design",
]

#: Paper Sec. 5.2: ``W_e = diag(20, 20, 20, 20, 1, ...)``.
PAPER_WE_HEAD = 20.0


#: Default boost ``((s + 2 pi f_boost)/(s + 2 pi f_low))^order``: DC gain 1e6 (DESIGN.md).
DEFAULT_BOOST = (300.0, 0.3, 2)


def default_reference_weight() -> control.StateSpace:
    """The default ``W_r0``: 1 kHz low-pass times ``((s + 2pi 300)/(s + 2pi 0.3))^2``.

    DC gain 1e6. docs "How hinfsyn works", trap 4: the literal paper weight ``f_1``
    (:func:`spatial_hinf.plant.lowpass2`) leaves low frequencies unconstrained and
    accepts a percent-level static error; this boost forces accurate low-frequency
    tracking (paper Sec. 4.2: shape ``f_i`` like the reference spectrum).

    When ``W_r0`` is left at its default, the designs keep the boost ``b`` out of
    the control path exactly (``Q = b^{-1} Q'``, see
    :func:`spatial_hinf.plant.tracking_plant`); passing this filter explicitly
    puts it on both paths, which conditions the Riccati equations far worse.

    Returns
    -------
    control.StateSpace
        Continuous-time SISO weight.
    """
    return reference_weight(1000.0, *DEFAULT_BOOST)


def _weights(W_r0: Any, paper_weights: bool, Ts: float) -> tuple[Any, Any, Any]:
    """``(W_f, W_u, prefilter)`` in discrete time for the tracking plant."""
    if W_r0 is not None:
        return discrete_weight("W_r0", W_r0, Ts, siso=True), None, None
    lp = control.sample_system(lowpass2(1000.0), Ts, method="zoh")
    if paper_weights:
        return lp, None, None
    fb, fl, order = DEFAULT_BOOST
    boost = tf_ss([1.0, 2 * np.pi * fb], [1.0, 2 * np.pi * fl])
    # Tustin keeps the boost biproper and minimum phase, so b^-1 is stable
    bd = make_ss(*bilinear_c2d(*ss_data(boost), scale=2.0 / Ts), Ts)
    b = bd
    for _ in range(order - 1):
        b = b * bd
    return lp * b, lp, inverse(b)


# ----------------------------------------------------------------- the design
@dataclass(frozen=True)
class FeedforwardDesign:
    """A certified preview feedforward controller (paper Sec. 4.2, eq. 9).

    Attributes
    ----------
    kind : str
        ``"global"`` or ``"local"``.
    K : control.StateSpace
        Discrete controller from the reference ``r_0`` fed ``tau`` samples ahead
        to the actuator forces, ``K = M Q`` (for analysis and export; run it with
        :meth:`apply`, which keeps the cascade).
    Q : control.StateSpace
        The designed stable parameter ``Q'`` (inputs: the plant's measurement ``w``).
    M : control.StateSpace
        The coprime factor (``K = M Q``).
    prefilter : control.StateSpace or None
        ``b^{-1}`` of the default weight split (``Q = Q' b^{-1}``), per channel.
    input_map : numpy.ndarray
        Reference ``r_0`` to the plant's ``w`` (identity globally, ``L_bar`` rows
        of the reference modes locally).
    gamma : float
        Certified ``||T_w||_inf`` (independently recomputed).
    certificate : Certificate
        Closed-loop spectral radius, recomputed norm, claimed bound.
    dc_error : float
        Relative DC tracking error ``||E_ref - C_perf N(1) Q(1)|| / ||E_ref||``.
    plant : GeneralizedPlant
        The plant the design solved.
    tau : int
        Preview in samples.
    Ts : float
        Sample time.
    half_sample : bool
        Feed the reference ``tau + 1/2`` samples ahead (sampling zeros cancelled,
        docs "How hinfsyn works", trap 5).
    method, status : str
        Solver used and its status (``"fast"``: ``"converged"`` when a justified lower
        bound, ``settings["gamma_lower"]``, lies within ``1e-6`` below gamma;
        ``"feasible"`` when the certified gamma is not proven optimal; or
        ``"converged_regularised"`` when ``tau`` is below the relative degree of
        the control path, see :func:`design_global_feedforward`).
    wall_time : float
        Seconds spent in the synthesis.
    settings : dict
        The options that produced the design (JSON-serialisable).
    """

    kind: str
    K: control.StateSpace
    Q: control.StateSpace
    M: control.StateSpace
    prefilter: control.StateSpace | None
    input_map: np.ndarray
    gamma: float
    certificate: Certificate
    dc_error: float
    plant: GeneralizedPlant
    tau: int
    Ts: float
    half_sample: bool
    method: str
    status: str
    wall_time: float
    settings: dict = field(default_factory=dict)

    def reference_ahead(self, r: np.ndarray) -> np.ndarray:
        """The reference shifted ``tau`` (+1/2) samples ahead, held at its last value.

        Parameters
        ----------
        r : array_like, shape (n_samples,) or (n_samples, n_ref)
            Reference ``r_z(k Ts)``.

        Returns
        -------
        numpy.ndarray, shape (n_samples, n_ref)

        Raises
        ------
        InputError
            On a wrong number of reference channels or non-finite values.
        """
        r = as_array("r", r, ndim=(1, 2))
        r2 = r[:, None] if r.ndim == 1 else r
        if r2.shape[0] == 0:
            raise fail("r", "at least one sample of the reference", "0 samples")
        if r2.shape[1] != self.input_map.shape[1]:
            raise fail("r", f"{self.input_map.shape[1]} reference channel(s)", r2.shape[1])
        k = np.arange(r2.shape[0]) + self.tau + (0.5 if self.half_sample else 0.0)
        idx = np.arange(r2.shape[0])
        return np.column_stack([np.interp(k, idx, r2[:, j]) for j in range(r2.shape[1])])

    def apply(self, r: np.ndarray) -> np.ndarray:
        """Actuator forces for a reference, run as the cascade ``b^-1 -> Q -> M`` (trap 6).

        Parameters
        ----------
        r : array_like, shape (n_samples,) or (n_samples, n_ref)
            Reference ``r_z(k Ts)`` on the sample grid (the preview shift is
            applied here: the controller sees ``r(k + tau (+1/2))``).

        Returns
        -------
        numpy.ndarray, shape (n_samples, n_u)
        """
        w = self.reference_ahead(r) @ self.input_map.T
        if self.prefilter is not None:
            w = dlsim(self.prefilter, w)
        return dlsim(self.M, dlsim(self.Q, w))

    def _arrays_and_header(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Every stored field: the arrays and the JSON header (before digests)."""
        arrays: dict[str, np.ndarray] = {}
        systems = [("Q", self.Q), ("M", self.M), ("K", self.K), ("P", self.plant.sys)]
        if self.prefilter is not None:
            systems.append(("prefilter", self.prefilter))
        for name, sys in systems:
            for part, m in zip("ABCD", ss_data(sys), strict=True):
                arrays[f"{name}_{part}"] = np.ascontiguousarray(m, dtype=float)
        arrays["input_map"] = np.ascontiguousarray(self.input_map, dtype=float)
        header = {
            "format": DESIGN_FORMAT, "kind": self.kind, "tau": self.tau,
            "Ts": self.Ts, "half_sample": self.half_sample, "method": self.method,
            "status": self.status, "gamma": self.gamma, "dc_error": self.dc_error,
            "wall_time": self.wall_time, "nmeas": self.plant.nmeas, "ncon": self.plant.ncon,
            "certificate": {k: getattr(self.certificate, k) for k in
                            ("spectral_bound", "stable", "norm", "gamma_claimed", "tol",
                             "lmi_residual")},
            "settings": self.settings,
        }
        # the header as it reads back (tuples become lists), so its digests are reproducible
        return arrays, json.loads(json.dumps(header))

    def save(self, path: str | os.PathLike) -> Path:
        """Write controller, plant, settings and certificate to one ``.npz`` file.

        The file holds plain arrays (``Q_A``, ..., ``M_D``, ``K_A``, ..., ``P_A``, ...)
        and a JSON header, so a real-time implementation can read it without
        this library. The header carries a SHA-256 digest of every stored field
        (each array's dtype, shape and bytes; each header entry's JSON), which
        :func:`load_design` checks: it detects damage and edits of the file, not a
        deliberate forgery that recomputes the digests (the controller is then still
        re-certified). Written atomically.

        Parameters
        ----------
        path : path-like
            Target file; ``.npz`` is appended if missing.

        Returns
        -------
        pathlib.Path

        Raises
        ------
        InputError
            On an empty name or a missing / unwritable directory.
        """
        path = output_path("path", path, ".npz")
        arrays, header = self._arrays_and_header()
        header["digests"] = {"arrays": {k: digest(v) for k, v in arrays.items()},
                             "header": {k: digest(v) for k, v in header.items()}}
        return atomic_write(path, lambda fh: np.savez(fh, header=np.array(json.dumps(header)),
                                                      **arrays))

    def blocks(self) -> list[tuple[str, dict[str, np.ndarray]]]:
        """The discrete blocks :meth:`apply` runs, in order, as ``(name, {A, B, C, D})``.

        ``input_map`` (a static gain, empty ``A``), then ``prefilter`` (if any), ``Q``
        and ``M``; each block's output is the next block's input, and the input of
        the first is the reference shifted by :meth:`reference_ahead`.

        Returns
        -------
        list of (str, dict)
        """
        nw, nr = self.input_map.shape
        out = [("input_map", {"A": np.zeros((0, 0)), "B": np.zeros((0, nr)),
                              "C": np.zeros((nw, 0)), "D": self.input_map.copy()})]
        for name, sys in (("prefilter", self.prefilter), ("Q", self.Q), ("M", self.M)):
            if sys is not None:
                out.append((name, dict(zip("ABCD", (np.array(m, dtype=float)
                                                    for m in ss_data(sys)), strict=True))))
        return out

    def export(self, path: str | os.PathLike, *, r: Any = None) -> Path:
        """Write the controller for a real-time implementation: ``.mat`` or ``.json``.

        The file holds ``Ts``, ``tau``, ``half_sample``, ``order`` (the block names in
        the order they run), one ``{A, B, C, D}`` per block of :meth:`blocks` (discrete
        state space, ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k) + D u(k)``, every
        state zero at ``k = 0``), and a test vector ``test_r`` (reference, samples x
        channels), ``test_u`` (:meth:`apply` of it, samples x actuators) to check an
        implementation sample by sample. The reference each sample is fed to the
        first block is ``r(k + tau)`` (``half_sample``: the mean of ``r(k + tau)`` and
        ``r(k + tau + 1)``), the last sample held beyond the end
        (:meth:`reference_ahead`).

        Parameters
        ----------
        path : path-like
            Target; its suffix (``.mat`` or ``.json``) picks the format.
        r : array_like, optional
            Test reference (default: a unit step at sample 10 plus seeded white noise
            of standard deviation 0.1, 2000 samples, on every reference channel).

        Returns
        -------
        pathlib.Path

        Raises
        ------
        InputError
            On another suffix, an unwritable target or a bad ``r``.
        """
        p = output_path("path", path)
        if p.suffix not in (".mat", ".json"):
            raise fail("path", "a file name ending in .mat or .json", repr(p.name))
        nr = self.input_map.shape[1]
        if r is None:
            rng = np.random.default_rng(0)
            r = (np.arange(2000) >= 10)[:, None] + 0.1 * rng.standard_normal((2000, nr))
        r = as_array("r", r, ndim=(1, 2))
        r = r[:, None] if r.ndim == 1 else r
        u = self.apply(r)
        blocks = self.blocks()
        doc: dict[str, Any] = {"format": "spatial_hinf.FeedforwardExport/1", "kind": self.kind,
                               "Ts": self.Ts, "tau": self.tau, "half_sample": self.half_sample,
                               "gamma": self.gamma, "order": [n for n, _ in blocks]}
        doc.update({n: b for n, b in blocks})
        doc["test_r"], doc["test_u"] = r, u
        if p.suffix == ".mat":
            import scipy.io

            mat = {k: (np.array(v, dtype=object) if isinstance(v, list) else v)
                   for k, v in doc.items()}
            return atomic_write(p, lambda fh: scipy.io.savemat(fh, mat, oned_as="column"))

        def plain(v: Any) -> Any:
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if isinstance(v, np.ndarray):
                # an explicit shape keeps empty matrices (0 states) unambiguous
                return {"shape": list(v.shape), "data": v.tolist()}
            return v

        text = json.dumps({k: plain(v) for k, v in doc.items()})
        return atomic_write(p, lambda fh: fh.write(text), mode="w")


#: Format tag of design files; version 2 stores a SHA-256 digest of every field.
DESIGN_FORMAT = "spatial_hinf.FeedforwardDesign/2"

_DESIGN_FILE = "a design file written by FeedforwardDesign.save"


def _verify_digests(path: Any, arrays: dict[str, np.ndarray], header: dict[str, Any]) -> None:
    """Refuse a design file whose fields do not match their stored digests (naming them)."""
    if header.get("format") == "spatial_hinf.FeedforwardDesign/1":
        warnings.warn(f"{path}: a version-1 design file has no field digests; only the "
                      "controller's certificate is re-verified. Save it again to add them.",
                      RuntimeWarning, stacklevel=3)
        return
    dig = header.pop("digests", None)
    if (header.get("format") != DESIGN_FORMAT or not isinstance(dig, dict)
            or not isinstance(dig.get("arrays"), dict) or not isinstance(dig.get("header"), dict)):
        raise fail("path", f"{_DESIGN_FILE} (format {DESIGN_FORMAT} with field digests)",
                   f"{path} with format {header.get('format')!r}")
    for kind, stored, fields in (("array", dig["arrays"], arrays),
                                 ("header field", dig["header"], header)):
        for name in sorted(set(stored) | set(fields)):
            if name not in fields:
                raise fail("path", _DESIGN_FILE, f"{path} with {kind} {name!r} missing")
            if name not in stored:
                raise fail("path", _DESIGN_FILE, f"{path} with an unexpected {kind} {name!r}")
            if digest(fields[name]) != stored[name]:
                raise fail("path", f"{_DESIGN_FILE}, unchanged since it was written",
                           f"{path} whose {kind} {name!r} does not match its digest")


def load_design(path: str | os.PathLike, *, rtol: float = 1e-6) -> FeedforwardDesign:
    """Load a design written by :meth:`FeedforwardDesign.save` and re-verify it (paper eq. 7).

    Every stored field is checked against its SHA-256 digest (any change is refused
    with the field named); then the closed loop ``F_l(P, Q)`` is rebuilt from the
    stored matrices, its stability checked and its H-infinity norm recomputed by
    :func:`spatial_hinf.hinf_norm`; it must equal the stored gamma.

    Parameters
    ----------
    path : path-like
    rtol : float
        Relative tolerance of the re-verification, in (0, 1).

    Returns
    -------
    FeedforwardDesign

    Raises
    ------
    InputError
        If the file is missing, not a design file, damaged, or changed since it was
        written (the message names the file and the field), or ``rtol`` is not in (0, 1).
    CertificateError
        If the stored controller fails re-verification.
    """
    rtol = check_positive("rtol", rtol)
    if rtol >= 1.0:
        raise fail("rtol", "a relative tolerance in (0, 1)", rtol)
    mats = read_npz(path, _DESIGN_FILE)
    if "header" not in mats:
        raise fail("path", _DESIGN_FILE, f"{path} with keys {sorted(mats)}")
    try:
        h = json.loads(str(mats.pop("header")))
    except ValueError as exc:
        raise fail("path", _DESIGN_FILE, f"{path} with an unreadable header ({exc})") from None
    if not isinstance(h, dict):
        raise fail("path", _DESIGN_FILE, f"{path} with a header of type {type(h).__name__}")
    _verify_digests(path, mats, h)
    try:
        Ts = float(h["Ts"])

        def sys(name: str) -> control.StateSpace:
            return make_ss(*(mats[f"{name}_{p}"] for p in "ABCD"), Ts)

        plant = GeneralizedPlant(sys("P"), int(h["nmeas"]), int(h["ncon"]))
        Q, M, K = sys("Q"), sys("M"), sys("K")
        pre = sys("prefilter") if "prefilter_A" in mats else None
        gamma = float(h["gamma"])
        fields = (h["kind"], float(h["dc_error"]), int(h["tau"]), bool(h["half_sample"]),
                  h["method"], h["status"], float(h["wall_time"]), h["settings"],
                  mats["input_map"])
    except (KeyError, TypeError, ValueError) as exc:
        raise fail("path", _DESIGN_FILE, f"{path} with a missing or malformed field "
                   f"({type(exc).__name__}: {exc})") from None
    kind, dc, tau, half, method, status, wall, settings, imap = fields
    _, cert = _certify(plant, Q, M, gamma, rtol)
    if abs(cert.norm - gamma) > rtol * gamma:
        raise CertificateError(f"{path}: stored gamma {gamma:.9g} but the stored "
                               f"controller achieves {cert.norm:.9g}")
    return FeedforwardDesign(kind, K, Q, M, pre, imap, float(cert.norm), cert, dc, plant, tau,
                             Ts, half, method, status, wall, settings)


def _certify(plant: GeneralizedPlant, Q: control.StateSpace, M: control.StateSpace,
             claimed: float, tol: float, known: Certificate | None = None
             ) -> tuple[control.StateSpace, Certificate]:
    """Q and M (hence K) stable, and F_l(P, Q) certified by the synthesis certificate.

    Q is an exact plant copy by construction (``y = w``), judged on the exact reduced loop
    with its own matrices (:func:`spatial_hinf.synthesis.certificate.certify`,
    ``snap=False``). A claim of 0 (exact inversion) is checked against rounding level: 1e-4
    of ``||P11||``. ``known`` is that certificate already computed for this ``Q`` on this
    plant (:func:`_exact_norm`, with no claim): it is judged against ``claimed`` here.
    """
    for name, s in (("Q", Q), ("M", M)):
        rho = spectral_bound(np.asarray(s.A, dtype=float), True)
        if rho >= 1.0:
            raise CertificateError(f"{name} is unstable (spectral radius {rho:.9f}); "
                                   "the feedforward would diverge")
    floor = 1e-4 * p11_peak(plant.sys, plant.n_w, plant.n_z) if claimed == 0.0 else 0.0
    if known is not None:
        cert = dataclasses.replace(known, gamma_claimed=float(max(claimed, floor)), tol=tol)
    else:
        Q, _, cert = certify(plant.sys, Q, plant.nmeas, plant.ncon, max(claimed, floor), tol,
                             np.inf, snap=False)
    if not cert.ok:
        raise CertificateError(f"closed loop failed verification: {cert.describe()}")
    return Q, cert


def _solve_fast(plant: GeneralizedPlant, pf: PreviewFullInformation | None, settings: dict
                ) -> tuple[control.StateSpace, float, int, str, dict, dict | None]:
    """Method "fast": the structured preview solve when there is a register (``pf``),
    else -- or when its bracket stays open or no level passes (rounding,
    :attr:`~spatial_hinf.synthesis.preview.PreviewFullInformation.bracket_closed`) --
    the dense full-information solve of ``plant``. Returns ``(Q, claimed, levels,
    status, settings, known)``, ``known`` the certificates already computed
    (:func:`_exact_norm`), or ``None``."""
    levels = 0
    if pf is not None:
        known: dict = {}
        try:
            Q, claimed, lower, levels = pf.solve(certify=_exact_norm(plant, known))
        except SolverError as exc:  # the dense route decides (and reports its failure)
            pf.bracket_closed, pf.why = False, [*pf.why, str(exc)]
        if pf.bracket_closed:
            return Q, claimed, levels, "converged", {
                **settings, "gamma_lower": float(lower), "solver": "preview"}, known
        settings = {**settings, "solver": "augmented (preview bracket open)"}
    fi = FullInformation(plant.sys, plant.nmeas, plant.ncon)
    Q, claimed, lower, more = fi.solve()
    if fi.delay:
        status = "converged_regularised"
    else:
        # the pointwise bound (the preview's holds for this plant too: the same loops)
        lower = max(lower, pf.limit() if pf is not None else fi.limit())
        status = "converged" if lower >= claimed * (1.0 - BRACKET_RTOL) else "feasible"
    settings = {**settings, "gamma_lower": float(lower)}
    if fi.delay:
        settings["regularisation"] = float(fi.eps)
    return Q, claimed, levels + more, status, settings, None


def _exact_norm(plant: GeneralizedPlant, known: dict) -> Callable[[control.StateSpace], float]:
    """The certificate's exact norm of ``Q``'s loop (``inf`` if unstable); each
    certificate is kept in ``known`` under ``id(Q)`` so the design's is not recomputed."""

    def norm(Q: control.StateSpace) -> float:
        _, _, cert = certify(plant.sys, Q, plant.nmeas, plant.ncon, np.inf, 0.0, np.inf,
                             snap=False)
        known[id(Q)] = cert
        return float(cert.norm) if cert.stable else np.inf

    return norm


def _preview_problem(N: control.StateSpace, C_perf: np.ndarray, E_ref: np.ndarray,
                     Wf: control.StateSpace, We: Any, tau: int, Wu: control.StateSpace
                     ) -> tuple[PreviewFullInformation | None, GeneralizedPlant | None]:
    """The structured preview problem when ``tau`` exceeds the relative degree ``r``.

    The plant of :func:`spatial_hinf.plant.tracking_plant` at ``tau = r`` (regular,
    ``D12`` of full rank, no delay) with its reference delayed by ``L = tau - r``
    samples *before* the weight (the delay and the SISO weight commute, so the closed
    loop of every ``Q`` is that of ``tracking_plant(tau)``): a shift register on ``w``
    (:class:`~spatial_hinf.synthesis.preview.PreviewFullInformation`), solved at
    ``O(L)`` cost. ``(None, None)`` when ``tau <= r`` (no register to exploit) or when
    the path can be inverted exactly (:meth:`~spatial_hinf.synthesis.full_information.
    FullInformation.exact_inverse`: the augmented route returns that inverse directly).
    """
    r = tracking_plant(N, C_perf, E_ref, W_f=Wf, W_e=We, tau=0, W_u=Wu).info["relative_degree"]
    if tau <= r:
        return None, None
    small = tracking_plant(N, C_perf, E_ref, W_f=Wf, W_e=We, tau=r, W_u=Wu)
    if FullInformation(small.sys, small.nmeas, small.ncon).exact_inverse() is not None:
        return None, None  # z = 0 exactly (square path, stable zeros): no search at all
    pf = PreviewFullInformation(small.sys, small.nmeas, small.ncon, tau - r)
    info = {**small.info, "tau": tau, "preview_register": tau - r}
    return pf, GeneralizedPlant(pf.augmented(), small.nmeas, small.ncon, info=info)


_METHODS = ("lmi", "riccati", "fast")

#: Longest preview accepted, in samples. The preview plant holds ``tau - r`` delayed
#: copies of each reference channel; method "fast" solves its Riccati equation in
#: ``tau - r`` small steps (trap 9 of docs "How hinfsyn works"), but the controller and
#: the exact certificate of its closed loop still have ``n + tau - r`` states: the
#: wafer-stage global design takes about 0.3, 0.9 and 7 s at tau = 100, 400 and 1000 (one
#: thread; the certificate's Hamiltonian eigenvalues 6 s of the last), against 11 and
#: 36 s for the dense augmented solve at tau = 100 and 200 (``benchmarks/feedforward.py``).
MAX_TAU = 1000


def _check_model(model: Any) -> None:
    """The design model: a ModalModel whose flexible modes are damped.

    The coprime factors stabilise the rigid-body modes only (their state feedback acts
    on the rigid states), so an undamped flexible mode would stay on the unit circle.
    """
    if not isinstance(model, ModalModel):
        raise fail("model", "a ModalModel", type(model).__name__)
    nr = model.n_rigid
    if model.zeta is not None:
        bad = np.flatnonzero(model.zeta[nr:] <= 0) + nr
    else:
        nf = model.n_modes - nr
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)],
                      [-np.diag(model.omega[nr:] ** 2), -model.D_m[nr:, nr:]]])
        ev = np.linalg.eigvals(A)
        bad = [] if np.all(ev.real < -1e-12 * np.abs(ev)) else ["(D_m)"]
    if len(bad):
        raise fail("model", "positive damping on every flexible mode (an undamped mode "
                   "cannot be stabilised by the rigid-body feedback of the coprime factors)",
                   f"undamped mode(s) {list(map(int, bad)) if model.zeta is not None else bad}")


def _check_ref_modes(ref_modes: Any, n: int) -> list[int]:
    """Reference modes: a non-empty sequence of distinct integer mode indices in [0, n)."""
    want = f"a non-empty tuple of distinct integer mode indices in [0, {n})"
    try:
        refs = list(ref_modes)
    except TypeError:
        raise fail("ref_modes", want, repr(ref_modes)) from None
    if (not refs or any(isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer))
                        for i in refs)
            or min(refs) < 0 or max(refs) >= n or len(set(refs)) != len(refs)):
        raise fail("ref_modes", want, repr(ref_modes))
    return [int(i) for i in refs]


def _design(kind: str, model: ModalModel, C_perf: np.ndarray, E_ref: np.ndarray,
            input_map: np.ndarray, *, tau: int, Ts: float, W_r0: Any, W_e: Any, method: str,
            F: np.ndarray | None, cancel_sampling_zeros: bool, settings: dict,
            paper_weights: bool = False, solver: str = "CLARABEL") -> FeedforwardDesign:
    _check_model(model)
    if not isinstance(tau, (int, np.integer)) or isinstance(tau, bool) or tau < 0:
        raise fail("tau", "a non-negative integer number of samples", repr(tau))
    if tau > MAX_TAU:
        raise fail("tau", f"a preview of at most MAX_TAU = {MAX_TAU} samples (the design "
                   "state grows by tau per reference channel, its exact certificate about "
                   "as its cube)", int(tau))
    if method not in _METHODS:
        raise fail("method", "one of " + ", ".join(map(repr, _METHODS)), repr(method))
    Ts = check_positive("Ts", Ts)
    G = design_model(model, Ts, cancel_sampling_zeros=cancel_sampling_zeros)
    Wf, Wu, pre = _weights(W_r0, paper_weights, Ts)
    if isinstance(W_e, (control.StateSpace, control.TransferFunction)):
        We = discrete_weight("W_e", control.ss(W_e), Ts, siso=False)
    else:
        We = as_array("W_e", W_e, shape=(None, C_perf.shape[0]))
    F = rigid_feedback(model, G) if F is None else F
    N, M = coprime_factors(G, F)
    pf, plant = None, None
    if method == "fast":
        pf, plant = _preview_problem(N, C_perf, E_ref, Wf, We, int(tau), Wu)
    if plant is None:
        plant = tracking_plant(N, C_perf, E_ref, W_f=Wf, W_e=We, tau=int(tau), W_u=Wu)
    t0 = time.perf_counter()
    known = None
    if method == "fast":
        Qw, claimed, iters, status, settings, known = _solve_fast(plant, pf, settings)
    else:
        res = hinfsyn(plant.sys, plant.nmeas, plant.ncon, method=method, solver=solver)
        Qw, claimed, iters, status = res.K, res.gamma, res.iterations, res.status
    wall = time.perf_counter() - t0
    Qw, cert = _certify(plant, Qw, M, claimed, 1e-3,
                        None if known is None else known.get(id(Qw)))
    n_w = input_map.shape[0]
    if pre is not None:
        pre = pre if n_w == 1 else control.append(*([pre] * n_w))
        pre = make_ss(*ss_data(pre), Ts)
    Qrun = Qw if pre is None else Qw * pre  # r0 -> v: the prefilter b^-1, then Q'
    # N Q stable = G_eta K stable (Bezout); dc tracking error of the unweighted loop
    dc = np.linalg.norm(E_ref - C_perf @ dc_gain(N * Qrun), 2) / np.linalg.norm(E_ref, 2)
    aq, bq, cq, dq = ss_data(Qrun)
    K = M * make_ss(aq, bq @ input_map, cq, dq @ input_map, Ts)
    if dc > 1e-3:
        warnings.warn(f"{kind} design tracks with a {dc:.2e} relative DC error (> 1e-3): "
                      "raise the low-frequency gain of W_r0 (leave W_r0=None for the "
                      "boosted default, or use spatial_hinf.plant.reference_weight)",
                      RuntimeWarning, stacklevel=3)
    settings = {**settings, "tau": int(tau), "Ts": Ts, "method": method,
                "cancel_sampling_zeros": bool(cancel_sampling_zeros), "iterations": int(iters)}
    return FeedforwardDesign(kind, K, Qw, M, pre, np.asarray(input_map, dtype=float),
                             cert.norm, cert, float(dc), plant, int(tau), Ts,
                             bool(cancel_sampling_zeros), method, status, wall, settings)


def _paper_We(n: int) -> np.ndarray:
    return np.diag([PAPER_WE_HEAD] * min(4, n) + [1.0] * max(0, n - 4))


def design_global_feedforward(model: ModalModel, shapes: Any, domain: Any, *, tau: int = 5,
                              Ts: float = 1e-4, W_r0: Any = None, W_e: Any = None,
                              weight: Any = None, method: str = "fast",
                              paper_weights: bool = False, ref_modes: tuple[int, ...] = (0,),
                              quadrature: str = "trapezoid", n_quad: int | None = None,
                              F: np.ndarray | None = None, cancel_sampling_zeros: bool = True,
                              Lt: np.ndarray | None = None) -> FeedforwardDesign:
    """Global preview feedforward: minimise the weighted spatial norm of eq. (7).

    Builds ``Upsilon`` over ``domain`` (eq. 6), ``Lt`` (Lemma 1), the plant of
    eq. (9) with ``-W_e Lt G_eta`` in ``P12`` and solves it.

    Parameters
    ----------
    model : ModalModel
        Design model (e.g. identified, restricted to the control actuators).
    shapes : callable
        ``L(rho)``: points ``(N, 2)`` -> ``(N, n_m)`` (a :class:`ModeShapes`).
    domain : Disc, Rectangle or Polygon
        Region ``D`` of the spatial norm (the wafer).
    tau : int
        Preview in samples, any ``tau >= 0`` (paper: 5). Below the relative degree
        ``r`` of the control path (2 for the ZOH design model, paper Sec. 5.2) the
        discrete problem is singular (``D12 = 0``, :func:`spatial_hinf.plant.tracking_plant`):
        ``method="fast"`` then solves it regularised, ``[z; eps u]`` for a
        decreasing ``eps`` (kept in ``settings["regularisation"]``, status
        ``"converged_regularised"``), and certifies the best controller on the
        true plant -- gamma is an upper bound, measured within ~2e-5 of the
        optimum. gamma is non-increasing in ``tau``. At most :data:`MAX_TAU` (1000).
        Above ``r``, ``method="fast"`` solves the preview's shift register
        structurally (cost linear in ``tau`` per level; ``settings["solver"] ==
        "preview"``, the plant has the register before the weight,
        ``plant.info["preview_register"] = tau - r``); the exact certificate of the
        final controller remains cubic in ``tau`` (measured about 0.3, 0.9 and 7 s
        in all at ``tau`` = 100, 400, 1000).
    Ts : float
        Sample time (paper: 1e-4 s).
    W_r0 : control.StateSpace, optional
        SISO reference weight (default :func:`default_reference_weight`;
        ``paper_weights=True``: the 1 kHz low-pass ``f_1``).
    W_e : array_like or control.StateSpace, optional
        Output weight (default: paper's ``diag(20, 20, 20, 20, 1, ...)``).
    weight : callable, optional
        Spatial weighting ``lambda(rho)`` of the norm (paper: 1).
    method : {"fast", "lmi", "riccati"}
        Solver (all give the same optimum; see module docstring).
    paper_weights : bool
        Reproduce the literal paper weighting.
    ref_modes : tuple of int
        Modes with non-zero reference (paper: heave).
    quadrature, n_quad : str, int
        Quadrature of the Gram matrix (paper: trapezoid).
    F : array_like, optional
        Stabilising state feedback for the coprime factors.
    cancel_sampling_zeros : bool
        Cancel the ZOH sampling zeros (paper advice; on by default).
    Lt : array_like, optional
        Use this spatial factor instead of computing it.

    Returns
    -------
    FeedforwardDesign

    Raises
    ------
    InputError
        Bad options (tau < 0, weights, Ts above Nyquist, ...).
    SolverError, InfeasibleError, CertificateError
        From the synthesis.
    """
    from .spatial import spatial_factor, spatial_gram

    _check_model(model)
    n = model.n_modes
    refs = _check_ref_modes(ref_modes, n)
    if Lt is None:
        Ups = spatial_gram(shapes, domain, weight=weight, quadrature=quadrature, n=n_quad)
        if Ups.shape != (n, n):
            raise fail("shapes", f"{n} mode shapes, one per mode of the model",
                       f"{Ups.shape[0]} shapes")
        Lt = spatial_factor(Ups)
    Lt = as_array("Lt", Lt, shape=(n, n))
    W_e = _paper_We(n) if W_e is None else W_e
    settings = {"paper_weights": bool(paper_weights), "ref_modes": refs,
                "quadrature": quadrature}
    return _design("global", model, Lt, Lt[:, refs], np.eye(len(refs)), tau=tau, Ts=Ts,
                   W_r0=W_r0, W_e=W_e, method=method, F=F,
                   cancel_sampling_zeros=cancel_sampling_zeros, settings=settings,
                   paper_weights=paper_weights)


def design_local_feedforward(model: ModalModel, points: np.ndarray, *, shapes: Any = None,
                             tau: int = 5, Ts: float = 1e-4, W_r0: Any = None,
                             W_e: Any = None, method: str = "fast", paper_weights: bool = False,
                             ref_modes: tuple[int, ...] = (0,),
                             F: np.ndarray | None = None,
                             cancel_sampling_zeros: bool = True) -> FeedforwardDesign:
    """Local preview feedforward at the sensor points (paper Sec. 5.2, the baseline).

    ``L_bar = L(rho_bar)`` replaces ``Lt``, ``W_r = f_1 I_4``, ``W_e = I_4``: the
    local outputs track their references; the flexible modes are free.

    Parameters
    ----------
    model : ModalModel
        Design model.
    points : array_like, shape (n_p, 2)
        Local sensor coordinates ``rho_bar``.
    shapes : callable, optional
        ``L(rho)``; default: ``model.L_hat`` rows at matching ``model.sensor_xy``.
    tau, Ts, W_r0, W_e, method, paper_weights, ref_modes, F, cancel_sampling_zeros
        As in :func:`design_global_feedforward` (``W_e`` default ``I``).

    Returns
    -------
    FeedforwardDesign
        Its ``K`` takes the same reference ``r_0`` as the global design: the local
        references are ``L_bar[:, ref_modes] r_0``.

    Raises
    ------
    InputError
        If the points do not match sensors of the model (without ``shapes``).
    """
    _check_model(model)
    refs = _check_ref_modes(ref_modes, model.n_modes)
    pts = as_points("points", points)
    if shapes is None:
        if model.sensor_xy is None:
            raise fail("shapes", "mode shapes (the model has no sensor_xy to look up)", None)
        d = np.linalg.norm(model.sensor_xy[None, :, :] - pts[:, None, :], axis=2)
        idx = d.argmin(axis=1)
        if np.any(d[np.arange(len(pts)), idx] > 1e-9):
            raise fail("points", "coordinates of the model's sensors (or pass shapes=)",
                       pts.tolist())
        Lbar = model.L_hat[idx]
    else:
        Lbar = as_array("shapes(points)", shapes(pts), ndim=2)
        if Lbar.shape != (len(pts), model.n_modes):
            raise fail("shapes", f"{model.n_modes} mode shapes at {len(pts)} points, one per "
                       "mode of the model", f"shape {Lbar.shape}")
    W_e = np.eye(len(pts)) if W_e is None else W_e
    settings = {"paper_weights": bool(paper_weights), "ref_modes": refs,
                "points": pts.tolist()}
    return _design("local", model, Lbar, np.eye(len(pts)), Lbar[:, refs], tau=tau, Ts=Ts,
                   W_r0=W_r0, W_e=W_e, method=method, F=F,
                   cancel_sampling_zeros=cancel_sampling_zeros, settings=settings,
                   paper_weights=paper_weights)


