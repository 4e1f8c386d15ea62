"""Standard H-infinity assumptions with PBH evidence (cf. RobustAndOptimalControl.jl).

Checks (Zhou, Doyle & Glover 1996, Sec. 14.1/17.1; Gahinet & Apkarian 1994):

``stabilisable``  (A, B2) stabilisable (PBH rank of ``[A - lambda I, B2]`` at every
                  unstable eigenvalue) -- needed by every method;
``detectable``    (C2, A) detectable (PBH rank of ``[A - lambda I; C2]``) -- needed by every method;
``D12_full_column_rank``, ``D21_full_row_rank`` -- needed by the Riccati formulas only
                  (checked after the bilinear map for discrete plants; otherwise the
                  Riccati method regularises);
``P12_no_axis_zeros`` ``[A - j w I, B2; C1, D12]`` full column rank on the imaginary
                  axis (unit circle for discrete plants) -- Riccati only;
``P21_no_axis_zeros`` ``[A - j w I, B1; C2, D21]`` full row rank -- Riccati only.

The LMI method needs only the first two (it copes with singular problems).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..lti import (
    Partition,
    bilinear_d2c,
    bilinear_scale,
    partition,
    strictly_stable,
    validate_plant,
)

__all__ = ["AssumptionCheck", "AssumptionReport", "check_assumptions", "infeasibility_hint"]

_RTOL = 1e-8


@dataclass(frozen=True)
class AssumptionCheck:
    """One named assumption of H-inf synthesis (Glover & Doyle 1988; Zhou et al. 1996).

    Attributes
    ----------
    name : str
        E.g. ``"stabilisable (A, B2)"``.
    passed : bool
        Whether it holds.
    detail : str
        The evidence (PBH test eigenvalues and residuals, ranks).
    needed_by : tuple of str
        Methods that need it (``"riccati"``, ``"lmi"``).
    """

    name: str
    passed: bool
    detail: str
    needed_by: tuple[str, ...]


@dataclass(frozen=True)
class AssumptionReport:
    """All assumption checks of a generalized plant (Glover & Doyle 1988, paper eq. 9).

    Attributes
    ----------
    checks : tuple of AssumptionCheck
        The individual checks, by name.
    discrete : bool
        Whether the plant is discrete time (unit circle instead of imaginary axis).
    """

    checks: tuple[AssumptionCheck, ...]
    discrete: bool

    def __getitem__(self, name: str) -> AssumptionCheck:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def not_needed_by_lmi(self) -> tuple[str, ...]:
        """Names of the checks that the LMI method does not need."""
        return tuple(c.name for c in self.checks if "lmi" not in c.needed_by)

    def ok_for(self, method: str) -> bool:
        """True if every check needed by ``method`` ("lmi" or "riccati") passes."""
        return all(c.passed for c in self.checks if method in c.needed_by)

    @property
    def failures(self) -> tuple[AssumptionCheck, ...]:
        return tuple(c for c in self.checks if not c.passed)

    def __str__(self) -> str:
        lines = [f"AssumptionReport ({'discrete' if self.discrete else 'continuous'} plant)"]
        for c in self.checks:
            lines.append(
                f"  [{'ok' if c.passed else 'FAIL'}] {c.name}: {c.detail} "
                f"(needed by {', '.join(c.needed_by)})"
            )
        return "\n".join(lines)


def _unstable(ev: np.ndarray, dt: object) -> np.ndarray:
    """Eigenvalues that are not strictly stable (:func:`~spatial_hinf.lti.strictly_stable`:
    a discrete eigenvalue is judged as its bilinear image)."""
    return np.array([e for e in ev if not strictly_stable(np.array([e]), dt)], dtype=complex)


def _pbh(a: np.ndarray, m: np.ndarray, dt: object, rows: bool) -> list[tuple[complex, float]]:
    """Unstable eigenvalues at which ``[A - l I, M]`` (or ``[A - l I; M]``) loses rank."""
    n = a.shape[0]
    scale = max(1.0, float(np.linalg.norm(a, 2)), float(np.linalg.norm(m, 2)) if m.size else 0.0)
    bad = []
    for lam in _unstable(np.linalg.eigvals(a), dt):
        blk = a - lam * np.eye(n)
        mat = np.vstack([blk, m]) if rows else np.hstack([blk, m])
        smin = float(np.linalg.svd(mat, compute_uv=False)[n - 1]) / scale
        if smin < _RTOL * 1e2:
            bad.append((complex(lam), smin))
    return bad


def _axis_rank(a, b, c, d, column: bool) -> tuple[bool, str]:
    """Rank of ``[A - j w I, B; C, D]`` on the imaginary axis (finite w)."""
    n = a.shape[0]
    if not column:  # row rank of the pencil = column rank of the transposed system
        a, b, c, d = a.T, c.T, b.T, d.T
    s = np.linalg.svd(d, compute_uv=False)
    scale = max(1.0, float(np.linalg.norm(np.block([[a, b], [c, d]]), 2)))
    if d.shape[1] and (d.shape[0] < d.shape[1] or s.min() <= 1e-9 * scale):
        # singular case: sample the pencil (rank at infinity already fails)
        w = np.concatenate([[0.0], np.logspace(-4, 4, 400) * max(1.0, np.linalg.norm(a, 2))])
        worst = min(
            (float(np.linalg.svd(np.block([[a - 1j * x * np.eye(n), b], [c, d]]),
                                 compute_uv=False)[-1]) / scale, x)
            for x in w
        )
        return False, (f"D rank deficient (fails at infinity / z = -1); finite-frequency "
                       f"min sigma {worst[0]:.3g} at w = {worst[1]:.4g}")
    dp = np.linalg.pinv(d)
    ah = a - b @ dp @ c
    ch = c - d @ dp @ c
    bad = []
    for lam in np.linalg.eigvals(ah):
        if abs(lam.real) <= 1e-8 * max(1.0, abs(lam)):
            sm = float(np.linalg.svd(np.vstack([ah - lam * np.eye(n), ch]),
                                     compute_uv=False)[n - 1]) / scale
            if sm < 1e-6:
                bad.append((complex(lam), sm))
    if bad:
        return False, "invariant zeros on the axis: " + ", ".join(
            f"{z:.4g} (residual {r:.2g})" for z, r in bad)
    return True, "no invariant zeros on the axis"


def _continuous_blocks(pt: Partition) -> Partition:
    if not pt.discrete:
        return pt
    m1 = pt.B1.shape[1]
    p1 = pt.C1.shape[0]
    a, b, c, d = bilinear_d2c(pt.A, np.hstack([pt.B1, pt.B2]), np.vstack([pt.C1, pt.C2]),
                              np.block([[pt.D11, pt.D12], [pt.D21, pt.D22]]),
                              bilinear_scale(pt.dt))
    return Partition(a, b[:, :m1], b[:, m1:], c[:p1], c[p1:], d[:p1, :m1], d[:p1, m1:],
                     d[p1:, :m1], d[p1:, m1:], 0)


def _pbh_checks(pt: Partition) -> list[AssumptionCheck]:
    """The ``stabilisable`` and ``detectable`` checks (PBH tests) of a partitioned plant."""
    region = "|z| >= 1" if pt.discrete else "Re s >= 0"
    checks = []
    for name, m, rows, pair, what in (
            ("stabilisable", pt.B2, False, "(A, B2)", "stabilisable from u"),
            ("detectable", pt.C2, True, "(C2, A)", "detectable from y")):
        bad = _pbh(pt.A, m, pt.dt, rows=rows)
        checks.append(AssumptionCheck(
            name, not bad,
            (f"{pair} {name}: PBH rank full at every eigenvalue with " + region) if not bad
            else f"unstable modes not {what}: " + ", ".join(
                f"lambda = {lam:.5g} (PBH residual {r:.2g})" for lam, r in bad),
            ("lmi", "riccati")))
    return checks


def check_assumptions(P: control.StateSpace, nmeas: int, ncon: int) -> AssumptionReport:
    """Check the standard H-infinity assumptions of a generalized plant.

    The standard conditions of Glover & Doyle (1988) for the plant of paper eq. (9).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (continuous or discrete), partitioned as in
        :func:`~spatial_hinf.synthesis.hinfsyn`.
    nmeas, ncon : int
        Number of measurements and controls.

    Returns
    -------
    AssumptionReport
        Named checks ``stabilisable``, ``detectable``, ``D12_full_column_rank``,
        ``D21_full_row_rank``, ``P12_no_axis_zeros``, ``P21_no_axis_zeros`` with PBH
        evidence (failing eigenvalues and their relative residual). For discrete plants
        the rank and axis conditions refer to the unit circle, checked exactly through
        the bilinear map (``z = -1`` corresponds to the ``D`` rank of the mapped plant).

    Raises
    ------
    InputError
        Bad plant or ``nmeas``/``ncon``.
    """
    validate_plant(P, nmeas, ncon)
    pt = partition(P, nmeas, ncon)
    disc = pt.discrete
    checks = _pbh_checks(pt)
    cp = _continuous_blocks(pt)
    m1, m2, p1, p2 = cp.dims
    r12 = int(np.linalg.matrix_rank(cp.D12)) if cp.D12.size else 0
    r21 = int(np.linalg.matrix_rank(cp.D21)) if cp.D21.size else 0
    where = " (of the bilinear-mapped plant)" if disc else ""
    checks.append(AssumptionCheck(
        "D12_full_column_rank", r12 == m2, f"rank D12{where} = {r12}, need {m2}", ("riccati",)))
    checks.append(AssumptionCheck(
        "D21_full_row_rank", r21 == p2, f"rank D21{where} = {r21}, need {p2}", ("riccati",)))
    ok, det = _axis_rank(cp.A, cp.B2, cp.C1, cp.D12, column=True)
    checks.append(AssumptionCheck("P12_no_axis_zeros", ok, det, ("riccati",)))
    ok, det = _axis_rank(cp.A, cp.B1, cp.C2, cp.D21, column=False)
    checks.append(AssumptionCheck("P21_no_axis_zeros", ok, det, ("riccati",)))
    return AssumptionReport(tuple(checks), disc)


def infeasibility_hint(P: control.StateSpace, nmeas: int, ncon: int) -> str:
    """A one-line hint naming the failed stabilisability/detectability test, if any.

    Only the two PBH tests of :func:`check_assumptions` are run (the rank and axis-zero
    checks are not needed for the hint and cost more than a small synthesis).
    """
    try:
        validate_plant(P, nmeas, ncon)
        checks = _pbh_checks(partition(P, nmeas, ncon))
    except Exception:  # noqa: BLE001 - a hint must never mask the original error
        return ""
    return "; ".join(f"{c.name} fails: {c.detail}" for c in checks if not c.passed)
