"""Problem classes outside the seeded random population (issue 14), shared by the tests and
``benchmarks/population.py`` / ``benchmarks/reference_gammas.py``.

* :func:`mixed_sensitivity`: the SISO S/KS design of issue 14 with an integral-action
  performance weight (a pole at ``-p`` close to the origin), ``k = 1, 2``.
* :func:`mixed_sensitivity_2x2`: a 2x2 S/KS design on Skogestad & Postlethwaite's
  ill-conditioned LV distillation column (Multivariable Feedback Control, 2nd ed.).
* :func:`mixed_sensitivity_discrete`: the bilinear (Tustin) image of
  :func:`mixed_sensitivity` at 10 kHz.
* :data:`CASES` / :func:`cases`: every member of the families that the benchmarks run, each
  with the continuous plant its reference gamma is computed on.

Each generator returns ``(P, nmeas, ncon)`` with ``P`` a minimal ``control.StateSpace``:
inputs ``[w; u]``, outputs ``[z; v]`` as :func:`control.augw` orders them (``z = [W_S e;
W_U u]``, ``v = e = w - G u``, ``u = K v``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from _fixtures_synthesis import TS

P_VALUES = (1e-3, 1e-4, 1e-5, 1e-6)  # integral-action weight poles of issue 14's family
K_VALUES = (1, 2)  # orders of the SISO performance weight


def _siso_plant() -> control.StateSpace:
    """``G = 10/((s + 1)(0.1 s + 1))``, a two-state realisation."""
    return control.ss(control.tf([10.0], [0.1, 1.1, 1.0]))


def _sensitivity_weight(k: int, p: float) -> control.StateSpace:
    """``W_S = ((s/2^(1/k) + 2)/(s + p))^k``: high-frequency gain 1/2 (so |S| <= 2), a
    crossover near 2 rad/s and DC gain ``(2/p)^k``.

    Realised as a cascade of ``k`` first-order sections, so its state matrix is triangular
    with ``-p`` on the diagonal. The companion form of the expanded transfer function has a
    defective ``k``-fold eigenvalue, computed only to ``eps^(1/k)``: for ``k = 2`` after the
    bilinear map at 10 kHz that is ~1e-8, more than the ``p Ts = 1e-9`` by which the pole
    for ``p = 1e-5`` lies inside the unit circle, and ``check_assumptions`` then sees an
    undetectable mode (the weight's states do not reach ``y``) on the circle.
    """
    section = control.ss(control.tf([2.0 ** (-1.0 / k), 2.0], [1.0, p]))
    w = section
    for _ in range(k - 1):
        w = w * section
    return w


def _static(gain: float, n: int) -> control.StateSpace:
    """``gain * I_n`` as a state-space system: python-control 0.10.2's ``augw`` documents
    scalar weights but passes them to ``ss``, which rejects a float."""
    return control.ss([], [], [], gain * np.eye(n))


def _check_order(P: control.StateSpace, n: int, what: str) -> control.StateSpace:
    """``P`` unchanged, after checking that :func:`control.augw` kept it minimal.

    ``augw`` appends the weights' and the plant's realisations and connects them, so the
    order is the sum of their orders; a state more would be a non-minimal mode the synthesis
    would have to cope with, which is not what these classes are about.
    """
    if P.nstates != n:
        raise AssertionError(f"{what}: expected {n} states, found {P.nstates}")
    return P


def mixed_sensitivity(k: int, p: float) -> tuple[control.StateSpace, int, int]:
    """SISO S/KS plant of issue 14, ``(P, nmeas, ncon)`` with ``nmeas = ncon = 1``.

    Parameters
    ----------
    k : int
        Order of the performance weight ``W_S = ((s/2^(1/k) + 2)/(s + p))^k``.
    p : float
        Its pole, ``-p``: integral action as ``p -> 0``.

    Returns
    -------
    P : control.StateSpace
        ``control.augw(G, W_S, W_U)`` with ``G = 10/((s + 1)(0.1 s + 1))`` and
        ``W_U = 0.2``; ``k + 2`` states, 1 + 1 inputs, 2 + 1 outputs.
    nmeas, ncon : int
        1 and 1.
    """
    if k < 1 or p <= 0:
        raise ValueError(f"expected k >= 1 and p > 0, found k={k}, p={p}")
    P = control.augw(_siso_plant(), _sensitivity_weight(k, p), _static(0.2, 1))
    return _check_order(P, k + 2, f"mixed_sensitivity({k}, {p})"), 1, 1


def mixed_sensitivity_2x2(
    p: float, *, M: float = 2.0, wb: float = 0.05, wu: float = 0.1
) -> tuple[control.StateSpace, int, int]:
    """2x2 S/KS plant on the distillation column, ``(P, nmeas, ncon)`` with 2 and 2.

    ``G = 1/(75 s + 1) [[87.8, -86.4], [108.2, -109.6]]`` (Skogestad & Postlethwaite's LV
    distillation model; condition number 142 at every frequency, so the two loops are
    strongly coupled), ``W_S = (s/M + wb)/(s + wb p) I`` (their standard performance
    weight with ``A = p``: integral action as ``p -> 0``) and ``W_U = wu I``.

    Parameters
    ----------
    p : float
        The weight's ``A``: low-frequency bound on ``|S|``; its pole is at ``-wb p``.
    M : float
        High-frequency bound on ``|S|``.
    wb : float
        Bandwidth (rad/s).
    wu : float
        Static control weight.

    Returns
    -------
    P : control.StateSpace
        4 states (the plant's 2 and one per weight channel), 2 + 2 inputs, 4 + 2 outputs.
    nmeas, ncon : int
        2 and 2.
    """
    if p <= 0:
        raise ValueError(f"expected p > 0, found p={p}")
    gain = np.array([[87.8, -86.4], [108.2, -109.6]])
    # one first-order denominator for all four entries: a two-state realisation (C = I)
    G = control.ss(-np.eye(2) / 75.0, gain / 75.0, np.eye(2), np.zeros((2, 2)))
    ws = control.tf([1.0 / M, wb], [1.0, wb * p])
    ws_ss = control.ss(ws)
    eye = np.eye(2)
    W_S = control.ss(float(ws_ss.A[0, 0]) * eye, float(ws_ss.B[0, 0]) * eye,
                     float(ws_ss.C[0, 0]) * eye, float(ws_ss.D[0, 0]) * eye)
    P = control.augw(G, W_S, _static(wu, 2))
    return _check_order(P, 4, f"mixed_sensitivity_2x2({p})"), 2, 2


def mixed_sensitivity_discrete(
    k: int, p: float, Ts: float = TS
) -> tuple[control.StateSpace, int, int]:
    """Bilinear (Tustin) image of :func:`mixed_sensitivity` ``(k, p)`` at sample time ``Ts``.

    The bilinear map ``s = (2/Ts)(z - 1)/(z + 1)`` maps the imaginary axis onto the unit
    circle and the open left half-plane into the disc, for the plant and for every
    controller alike, so the optimal level equals the continuous plant's exactly.

    Parameters
    ----------
    k, p : int, float
        As in :func:`mixed_sensitivity`.
    Ts : float
        Sample time (default 1e-4 s, 10 kHz): the weight's pole ``-p`` maps to
        ``z = (1 - p Ts/2)/(1 + p Ts/2)``, within ``p Ts`` of the unit circle (for
        ``p = 1e-6``, 1e-10: inside the 1e-9 band that ``check_assumptions`` treats as on
        the circle, so it reports the weight's mode, which ``y`` does not see, undetectable).

    Returns
    -------
    P : control.StateSpace
        Discrete, ``dt = Ts``, ``k + 2`` states.
    nmeas, ncon : int
        1 and 1.
    """
    P, nmeas, ncon = mixed_sensitivity(k, p)
    return control.sample_system(P, Ts, method="bilinear"), nmeas, ncon


@dataclass(frozen=True)
class Case:
    """One member of a problem class.

    Attributes
    ----------
    family : str
        Generator name: ``"mixed_sensitivity"``, ``"mixed_sensitivity_2x2"`` or
        ``"mixed_sensitivity_discrete"``.
    params : dict
        Its keyword arguments.
    """

    family: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Stable label, e.g. ``"mixed_sensitivity(k=2, p=1e-05)"`` (the JSON key)."""
        args = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in self.params.items())
        return f"{self.family}({args})"

    def build(self) -> tuple[control.StateSpace, int, int]:
        """The plant ``(P, nmeas, ncon)``."""
        return GENERATORS[self.family](**self.params)

    def reference_case(self) -> Case:
        """The continuous case with the same optimal gamma (itself if continuous): the
        reference solver, python-control's SB10AD, is continuous-only."""
        if self.family == "mixed_sensitivity_discrete":
            return Case("mixed_sensitivity", dict(self.params))
        return self


GENERATORS: dict[str, Callable[..., tuple[control.StateSpace, int, int]]] = {
    "mixed_sensitivity": mixed_sensitivity,
    "mixed_sensitivity_2x2": mixed_sensitivity_2x2,
    "mixed_sensitivity_discrete": mixed_sensitivity_discrete,
}

CASES: tuple[Case, ...] = (
    *(Case("mixed_sensitivity", {"k": k, "p": p}) for k in K_VALUES for p in P_VALUES),
    *(Case("mixed_sensitivity_2x2", {"p": p}) for p in P_VALUES),
    *(Case("mixed_sensitivity_discrete", {"k": k, "p": p}) for k in K_VALUES for p in P_VALUES),
)


def cases(families: tuple[str, ...] | None = None) -> Iterator[Case]:
    """The members of :data:`CASES`, optionally only those of the given families."""
    for c in CASES:
        if families is None or c.family in families:
            yield c
