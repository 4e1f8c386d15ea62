"""
Certified H-infinity synthesis: LMI vs Riccati
==============================================

The global feedforward of the paper is the solution of a standard H-infinity
problem (eq. 7 with the generalized plant of eq. 9), which the paper solved
with Matlab's ``hinfsyn``. :func:`~spatial_hinf.synthesis.hinfsyn` solves it
for any continuous or discrete ``control.StateSpace`` plant with two methods:

* ``method="lmi"`` -- the bounded real lemma in the elimination form of
  Gahinet & Apkarian (1994), gamma minimised directly with cvxpy, the controller
  from the change-of-variables LMI of Scherer, Gahinet & Chilali (1997); for
  disturbance-feedforward plants (``y`` measures the disturbance exactly, as the
  preview feedforward plant does) one Lyapunov matrix suffices
  (``structure="auto"``, the default); a discrete plant's LMIs are solved both
  in the exact bilinear continuous image and in discrete time, and a singular
  continuous plant (e.g. ``D12 = 0``) on its Tustin image (``domain="auto"``);
* ``method="riccati"`` -- the two-Riccati gamma-iteration of Glover & Doyle
  (1988), a bisection with a bounded number of steps.

Neither method's word is trusted: every controller is **certified**, i.e. the
closed loop :math:`F_l(P, K)` is checked for stability and its H-infinity norm is
recomputed by an independent routine
(:func:`~spatial_hinf.synthesis.hinf_norm`, Bruinsma & Steinbuch 1990). A
controller that fails raises :class:`~spatial_hinf.errors.CertificateError`
instead of being returned.
"""

# %%
# A reference problem with a known optimum
# ----------------------------------------
# The example of SLICOT's ``SB10DD`` routine: a discrete plant with 6 states,
# 5 inputs (3 disturbances, 2 controls) and 5 outputs (3 errors, 2
# measurements). Its optimal gamma is 111.29319 (SLICOT's reference result, by
# bisection with stability checks and, independently, by a bilinear map and
# SB10AD). The generalized plant is partitioned as in SLICOT/python-control:
# inputs ``[w; u]``, outputs ``[z; y]``, the controller closes ``u = K y``.
import os
import time

import control
import matplotlib.pyplot as plt
import numpy as np

from spatial_hinf.errors import InfeasibleError, InputError, SolverError
from spatial_hinf.synthesis import check_assumptions, hinf_norm, hinfsyn, lft

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
N_FREQ = 200 if FAST else 2000

A = np.array([[-0.7, 0.0, 0.3, 0.0, -0.5, -0.1],
              [-0.6, 0.2, -0.4, -0.3, 0.0, 0.0],
              [-0.5, 0.7, -0.1, 0.0, 0.0, -0.8],
              [-0.7, 0.0, 0.0, -0.5, -1.0, 0.0],
              [0.0, 0.3, 0.6, -0.9, 0.1, -0.4],
              [0.5, -0.8, 0.0, 0.0, 0.2, -0.9]])
B = np.array([[-1.0, -2.0, -2.0, 1.0, 0.0],
              [1.0, 0.0, 1.0, -2.0, 1.0],
              [-3.0, -4.0, 0.0, 2.0, -2.0],
              [1.0, -2.0, 1.0, 0.0, -1.0],
              [0.0, 1.0, -2.0, 0.0, 3.0],
              [1.0, 0.0, 3.0, -1.0, -2.0]])
C = np.array([[1.0, -1.0, 2.0, -2.0, 0.0, -3.0],
              [-3.0, 0.0, 1.0, -1.0, 1.0, 0.0],
              [0.0, 2.0, 0.0, -4.0, 0.0, -2.0],
              [1.0, -3.0, 0.0, 0.0, 3.0, 1.0],
              [0.0, 1.0, -2.0, 1.0, 0.0, -2.0]])
D = np.array([[1.0, -1.0, -2.0, 0.0, 0.0],
              [0.0, 1.0, 0.0, 1.0, 0.0],
              [2.0, -1.0, -3.0, 0.0, 1.0],
              [0.0, 1.0, 0.0, 1.0, -1.0],
              [0.0, 0.0, 1.0, 2.0, 1.0]])
P = control.ss(A, B, C, D, 1.0)          # dt = 1: a discrete plant
NMEAS, NCON = 2, 2
GAMMA_OPT = 111.29319

# %%
# First look at the standard assumptions. The report says which method needs
# which assumption: the LMI method needs only stabilisability and
# detectability, the Riccati formulas also need full-rank ``D12``/``D21`` and
# no invariant zeros on the stability boundary (for a discrete plant checked
# exactly through the bilinear map).
print(check_assumptions(P, NMEAS, NCON))

# %%
# Both methods
# ------------
# Each result carries the certified gamma, a lower bound where the method has
# one, the solver status and the certificate. A solver failure is not hidden:
# it raises :class:`~spatial_hinf.errors.SolverError` with the solver's status
# and what to try.
results = {}
for method in ("riccati", "lmi"):
    t0 = time.perf_counter()
    try:
        res = hinfsyn(P, NMEAS, NCON, method=method)
    except SolverError as exc:
        print(f"{method:>8}: SolverError: {exc}")
        continue
    results[method] = res
    cert = res.certificate
    lower = "-" if res.gamma_lower is None else f"{res.gamma_lower:.5f}"
    print(f"{method:>8}: gamma {res.gamma:.5f} (optimum {GAMMA_OPT}), lower bound {lower}, "
          f"status {res.status}, {res.iterations} iterations, "
          f"{time.perf_counter() - t0:.2f} s")
    print(f"          certificate: stable={cert.stable} (spectral radius "
          f"{cert.spectral_bound:.6f}), recomputed norm {cert.norm:.5f} <= "
          f"{cert.gamma_claimed:.5f} (1 + {cert.tol:g}): {cert.ok}")

# %%
# Every result records each strategy of the engine's table it tried (the chain of
# exact reductions, what the solver claimed, what was certified, the lower bound it
# justifies): ``res.report()`` prints them. ``status`` is ``"converged"`` only when the
# certified gamma is within ``gamma_tol`` of such a bound, ``"feasible"`` otherwise.
# The docs page "How hinfsyn works" explains the table.
print(results["riccati"].report() if "riccati" in results else "")

# %%
# Two things to read in these lines. The Riccati bisection brackets the optimum
# (its lower bound is the largest rejected gamma level); the LMI's "lower
# bound" is the optimum of the elimination LMIs and holds only up to the SDP
# solver's tolerance, so it can sit slightly *above* the true optimum. And the
# spectral radius matters beyond "stable": a near-optimal controller may put a
# closed-loop pole close to the unit circle (here the Riccati one), which is
# why the certificate reports the number rather than a yes/no.
#
# The certificate is not a formality. Recompute it by hand for every
# controller, and see what a slightly wrong controller -- the same gains scaled
# by 5 % -- would have done: the norm bound no longer holds, or the loop is
# unstable. This is exactly the check that makes ``hinfsyn`` raise
# :class:`~spatial_hinf.errors.CertificateError` rather than return such a
# controller (DESIGN.md section 8 records SLICOT's SB10DD returning INFO = 0 with
# destabilising controllers at gamma = 30, 50, 80 on this very example).
for method, res in results.items():
    cl = lft(P, res.K, NMEAS, NCON)
    rho = max(abs(np.linalg.eigvals(cl.A)))
    print(f"{method:>8}: ||F_l(P, K)||_inf = {hinf_norm(cl):.5f}, spectral radius {rho:.6f}")
    bad = lft(P, 1.05 * res.K, NMEAS, NCON)
    rho_bad = max(abs(np.linalg.eigvals(bad.A)))
    norm_bad = hinf_norm(bad) if rho_bad < 1 else float("inf")
    print(f"          1.05 K: spectral radius {rho_bad:.6f}, norm {norm_bad:.5f}")

# %%
# Closed-loop singular values
# ---------------------------
# The largest singular value of :math:`F_l(P, K)(e^{j\theta})` over the
# frequency axis; its peak is the certified gamma. An H-infinity optimal closed
# loop is typically *flat* (all-pass like) near the optimum.
theta = np.linspace(1e-3, np.pi, N_FREQ)
fig, ax = plt.subplots(figsize=(8, 3.8))
for method, res in results.items():
    cl = lft(P, res.K, NMEAS, NCON)
    resp = cl(np.exp(1j * theta))
    H = np.moveaxis(np.asarray(resp).reshape(cl.noutputs, cl.ninputs, -1), -1, 0)
    sv = np.linalg.svd(H, compute_uv=False)[:, 0]
    ax.plot(theta / np.pi, sv, lw=1.5, label=f"{method}: gamma = {res.gamma:.3f}")
ax.axhline(GAMMA_OPT, color="k", ls=":", lw=1, label=f"optimum {GAMMA_OPT}")
ax.set_xlabel(r"normalised frequency $\theta / \pi$")
ax.set_ylabel(r"$\bar\sigma(F_l(P, K))$")
ax.set_title("SB10DD example: closed-loop maximum singular value")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# What the errors tell you
# ------------------------
# **No stabilising controller.** The first trap of the paper's problem
# (DESIGN.md section 7): the rigid-body poles of :math:`G_\eta` are seen by no
# measurement, so no controller can make the closed loop internally stable. A
# miniature of it: an unstable state (pole at +1) that the measurement ``y``
# does not see. ``check_assumptions`` finds it with a PBH test, and
# ``hinfsyn`` raises :class:`~spatial_hinf.errors.InfeasibleError` whose
# message points at the failing assumption. (The library's preview plant removes
# the problem exactly by a coprime factorisation, tutorial 4.)
P_bad = control.ss([[1.0, 0.0], [0.0, -1.0]],          # state 1 unstable
                   [[0.0, 1.0], [1.0, 1.0]],           # [B1 B2]
                   [[1.0, 1.0], [0.0, 1.0]],           # [C1; C2]: y sees state 2 only
                   [[0.0, 1.0], [1.0, 0.0]])
report = check_assumptions(P_bad, 1, 1)
print(report)
try:
    hinfsyn(P_bad, 1, 1, method="riccati")
except InfeasibleError as exc:
    print("InfeasibleError:", exc)

# %%
# **Wrong partition.** Bad arguments are refused before any numerics, naming
# the argument, what was expected and what was found:
try:
    hinfsyn(P, 5, 2)
except InputError as exc:
    print("InputError:", exc)
