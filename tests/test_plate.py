"""Free-free Kirchhoff plate (Rayleigh-Ritz) against tabulated frequency parameters."""

from __future__ import annotations

import numpy as np
import pytest

from spatial_hinf import InputError
from spatial_hinf.plate import FreeFreePlate

# Free-free square Kirchhoff plate, nu = 0.3, lambda = omega a^2 sqrt(rho h / D)
# (Leissa, "Vibration of Plates", NASA SP-160, 1969, Table 4.62; DESIGN.md section 10).
LEISSA = np.array([13.468, 19.596, 24.270, 34.801, 34.801, 61.093])


@pytest.fixture(scope="module")
def square():
    return FreeFreePlate(1.0, 1.0, 0.01, E=70e9, nu=0.3, density=2700.0, order=16)


def test_square_plate_frequency_parameters(square):
    """Issue 2, criterion 2: within 0.1 % of the tabulated values."""
    lam = square.frequency_parameters(9)[3:]
    assert np.max(np.abs(lam / LEISSA - 1)) < 1e-3


def test_rigid_modes_at_zero(square):
    """Issue 2, criterion 2: rigid-body eigenvalues are 0 relative to the first flexible."""
    ev = square.eigenvalues
    assert np.all(np.sqrt(np.abs(ev[:3])) / np.sqrt(ev[3]) < 1e-6)
    assert ev[3] > 0
    assert np.all(square.omega(5)[:3] == 0.0)


def test_mass_normalisation_and_rigid_shapes(square):
    xg, wg = np.polynomial.legendre.leggauss(30)
    x = (xg + 1) / 2
    XX, YY = np.meshgrid(x, x, indexing="ij")
    pts = np.column_stack([XX.ravel(), YY.ravel()])
    w = np.outer(wg, wg).ravel() / 4
    phi = square.shapes(pts, 8)
    rho_h = 2700 * 0.01
    G = (phi * (rho_h * w)[:, None]).T @ phi
    assert np.allclose(G, np.eye(8), atol=1e-9)
    # rigid shapes are heave/pitch/roll: affine in x, y
    A = np.column_stack([np.ones(len(pts)), pts])
    res = phi[:, :3] - A @ np.linalg.lstsq(A, phi[:, :3], rcond=None)[0]
    assert np.abs(res).max() < 1e-10


def test_modal_input_is_shape_at_force_point(square):
    xy = np.array([[0.1, 0.2], [0.9, 0.5]])
    assert np.allclose(square.modal_input(xy, 6), square.shapes(xy, 6).T)


def test_flexural_rigidity():
    p = FreeFreePlate(0.5, 0.4, 0.02, E=200e9, nu=0.25, density=7800.0)
    assert p.D == pytest.approx(200e9 * 0.02 ** 3 / (12 * (1 - 0.25 ** 2)))


@pytest.mark.parametrize("kw, match", [
    (dict(lx=-1.0), "lx"), (dict(thickness=0.0), "thickness"), (dict(nu=0.5), "nu"),
    (dict(E=np.nan), "E"), (dict(order=2), "order"),
])
def test_plate_bad_input(kw, match):
    args = dict(lx=1.0, ly=1.0, thickness=0.01, E=70e9, nu=0.3, density=2700.0)
    args.update(kw)
    with pytest.raises(InputError, match=match):
        FreeFreePlate(args.pop("lx"), args.pop("ly"), args.pop("thickness"), **args)


def test_points_outside_plate(square):
    with pytest.raises(InputError, match="outside"):
        square.shapes([[1.5, 0.5]], 4)
    with pytest.raises(InputError, match="n_modes"):
        square.shapes([[0.5, 0.5]], 0)
