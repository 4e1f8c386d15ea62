"""Domains, quadrature, the spatial Gram matrix (eq. 6), its factor and Lemma 1."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from spatial_hinf.errors import InputError, RankDeficientError
from spatial_hinf.spatial import (
    Disc,
    Polygon,
    Rectangle,
    spatial_factor,
    spatial_gram,
    spatial_norm,
)
from spatial_hinf.wafer_stage import WaferStage


@pytest.fixture(scope="module")
def ws() -> WaferStage:
    return WaferStage()


@pytest.fixture(scope="module")
def plate(ws) -> Rectangle:
    return Rectangle(0.0, 0.0, ws.lx, ws.ly)


class _Memo:
    """The truth's 3 + 6 shapes, memoised per point set (the Ritz evaluation dominates)."""

    def __init__(self, ws):
        self.ws, self.cache = ws, {}

    def __call__(self, xy):
        key = (xy.shape, hash(np.ascontiguousarray(xy).tobytes()))
        if key not in self.cache:
            self.cache[key] = self.ws.truth_shapes(xy, 9)
        return self.cache[key].copy()


_MEMO: dict[int, _Memo] = {}


def truth9(ws):
    return _MEMO.setdefault(id(ws), _Memo(ws))


def rigid_shapes(ws):
    """The benchmark's rigid-body shapes 1, x - xc, y - yc (WaferStage docstring)."""
    c = ws.center
    return lambda xy: np.column_stack([np.ones(len(xy)), xy[:, 0] - c[0], xy[:, 1] - c[1]])


@pytest.fixture(scope="module")
def completed(ws, plate):
    """A cheap smooth 9-mode L(rho): the completion of the truth's sampled shapes."""
    from spatial_hinf.shapes import complete_shapes

    return complete_shapes(ws.model(6), domain=plate)


def test_rigid_shapes_match_truth(ws):
    xy = np.random.default_rng(0).uniform([0, 0], [ws.lx, ws.ly], (50, 2))
    np.testing.assert_allclose(ws.truth_shapes(xy, 3), rigid_shapes(ws)(xy), atol=1e-13)


def rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


# ----------------------------------------------------------------- domains
def test_wafer_property_builds_disc(ws):
    d = ws.wafer
    assert isinstance(d, Disc)
    assert d.center == (0.23, 0.18) and d.radius == 0.15
    assert d.area == pytest.approx(np.pi * 0.15 ** 2, rel=1e-15)


@pytest.mark.parametrize("rule", ["trapezoid", "gauss", "grid"])
def test_weights_sum_to_area(rule):
    # reference: the area formulas; "grid" is first order at curved/slanted boundaries
    L = Polygon([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]])  # L-shape, area 3
    tol = 2e-2 if rule == "grid" else 1e-12
    for dom, area in [(Rectangle(0.0, 0.0, 0.46, 0.36), 0.46 * 0.36),
                      (Disc((0.23, 0.18), 0.15), np.pi * 0.15 ** 2), (L, 3.0)]:
        pts, w = dom.quadrature(rule, 60)
        assert pts.shape == (w.size, 2) and np.all(w > 0)
        assert np.all(dom.contains(pts))
        assert w.sum() == pytest.approx(area, rel=tol)


def test_gauss_polynomial_exactness():
    # reference values: exact integrals by hand
    R = Rectangle(-1.0, 0.0, 1.0, 2.0)
    p, w = R.quadrature("gauss", 4)
    assert w @ (p[:, 0] ** 6 * p[:, 1] ** 3) == pytest.approx(2 / 7 * 4, rel=1e-14)
    D = Disc((0.0, 0.0), 2.0)
    p, w = D.quadrature("gauss", (5, 12))
    r2 = (p ** 2).sum(axis=1)
    assert w @ r2 ** 3 == pytest.approx(np.pi * 2.0 ** 8 / 4, rel=1e-13)  # int r^6 dA
    assert w @ (p[:, 0] ** 4) == pytest.approx(np.pi * 2.0 ** 6 / 8, rel=1e-13)
    L = Polygon([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]])
    p, w = L.quadrature("gauss", 4)
    # int x^2 y over [0,2]x[0,1] + [0,1]x[1,2]: 8/3*1/2 + 1/3*3/2
    assert w @ (p[:, 0] ** 2 * p[:, 1]) == pytest.approx(8 / 6 + 1 / 2, rel=1e-13)


def test_polygon_orientation_contains_and_triangulation():
    cw = Polygon([[0, 0], [0, 2], [1, 2], [1, 1], [2, 1], [2, 0]])  # L-shape, clockwise
    assert cw.area == pytest.approx(3.0)
    xy = np.array([[0.5, 0.5], [1.5, 1.5], [1.5, 0.5], [1.0, 1.5], [2.5, 0.5]])
    np.testing.assert_array_equal(cw.contains(xy), [True, False, True, True, False])


def test_domain_errors():
    with pytest.raises(InputError, match=r"Rectangle: expected x1 > x0"):
        Rectangle(1.0, 0.0, 0.0, 1.0)
    with pytest.raises(InputError, match=r"radius: expected a finite positive"):
        Disc((0.0, 0.0), -1.0)
    with pytest.raises(InputError, match=r"center: expected shape \(2\)"):
        Disc((0.0, 0.0, 1.0), 1.0)
    with pytest.raises(InputError, match=r"vertices: expected at least 3"):
        Polygon([[0, 0], [1, 1]])
    with pytest.raises(InputError, match=r"vertices: expected a simple polygon"):
        Polygon([[0, 0], [2, 2], [2, 0], [0, 1]])  # bow tie
    with pytest.raises(InputError, match=r"vertices: expected a polygon of non-zero area"):
        Polygon([[0, 0], [1, 1], [2, 2]])
    with pytest.raises(InputError, match=r"rule: expected one of"):
        Rectangle(0, 0, 1, 1).quadrature("simpson")
    with pytest.raises(InputError, match=r"n: expected integer point counts"):
        Disc((0, 0), 1).quadrature("trapezoid", 1)
    with pytest.raises(InputError, match=r"xy: expected points inside Disc"):
        Disc((0, 0), 1).check_inside("xy", [[0.0, 0.0], [2.0, 0.0]])


# -------------------------------------------------------------------- Gram
def test_rigid_gram_closed_form_rectangle(ws, plate):
    # closed form: int_plate [1, x-xc, y-yc]^T [...] = diag(A, A lx^2/12, A ly^2/12)
    A = ws.lx * ws.ly
    want = np.diag([A, A * ws.lx ** 2 / 12, A * ws.ly ** 2 / 12])
    rigid = rigid_shapes(ws)
    G = spatial_gram(rigid, plate, quadrature="gauss", n=4)
    np.testing.assert_allclose(G, want, rtol=1e-13, atol=1e-17)
    # trapezoid: exact for the affine entries; for x^2 on [-a, a] its error is
    # (2a) h^2 / 6, i.e. relative 2 / (n - 1)^2 (Euler-Maclaurin, exact for quadratics)
    n = 201
    Gt = spatial_gram(rigid, plate, quadrature="trapezoid", n=n)
    want_t = want * np.diag([1.0, 1 + 2 / (n - 1) ** 2, 1 + 2 / (n - 1) ** 2])
    np.testing.assert_allclose(Gt, want_t, rtol=1e-12, atol=1e-17)


def test_rigid_gram_closed_form_disc(ws):
    # closed form for a disc centred at (xc, yc): diag(pi r^2, pi r^4/4, pi r^4/4)
    r = ws.wafer_radius
    want = np.diag([np.pi * r ** 2, np.pi * r ** 4 / 4, np.pi * r ** 4 / 4])
    rigid = rigid_shapes(ws)
    G = spatial_gram(rigid, ws.wafer, quadrature="gauss", n=(3, 8))
    np.testing.assert_allclose(G, want, rtol=1e-13, atol=1e-17)
    Gt = spatial_gram(rigid, ws.wafer, quadrature="trapezoid", n=200)
    np.testing.assert_allclose(Gt, want, rtol=1e-4, atol=1e-17)


def test_gram_trapezoid_converges_to_gauss(ws, plate, completed):
    f = completed
    for dom in (plate, ws.wafer):
        G = spatial_gram(f, dom, quadrature="gauss", n=48)
        assert rel(spatial_gram(f, dom, quadrature="gauss", n=64), G) < 1e-12
        T1 = spatial_gram(f, dom, quadrature="trapezoid", n=200)
        T2 = spatial_gram(f, dom, quadrature="trapezoid", n=400)
        e1, e2 = rel(T1, G), rel(T2, G)
        assert e2 < 2e-5 and 3.5 < e1 / e2 < 4.5  # second order
        assert rel((4 * T2 - T1) / 3, G) < 1e-7  # Richardson: the same limit
    # direct: the polar trapezoid on the wafer at 800 x 800 points
    G = spatial_gram(f, ws.wafer, quadrature="gauss", n=48)
    assert rel(spatial_gram(f, ws.wafer, quadrature="trapezoid", n=800), G) < 1e-6


@pytest.mark.slow
def test_gram_trapezoid_fine_grid_rectangle(ws, plate):
    f = truth9(ws)
    G = spatial_gram(f, plate, quadrature="gauss", n=48)
    assert rel(spatial_gram(f, plate, quadrature="trapezoid", n=1800), G) < 1e-6


def test_gram_with_weight_and_polygon(ws, plate):
    f = truth9(ws)
    # a constant weight scales Upsilon; a polygon covering the plate gives the plate's Gram
    G = spatial_gram(f, plate)
    np.testing.assert_allclose(spatial_gram(f, plate, weight=2.5), 2.5 * G, rtol=1e-12,
                               atol=1e-14 * np.abs(G).max())
    P = Polygon([[0, 0], [ws.lx, 0], [ws.lx, ws.ly], [0, ws.ly]])
    assert rel(spatial_gram(f, P, n=48), G) < 1e-12
    w = lambda xy: 1.0 + xy[:, 0] / ws.lx  # noqa: E731
    Gw = spatial_gram(f, plate, weight=w)
    assert rel(spatial_gram(f, P, weight=w, n=48), Gw) < 1e-12
    assert np.all(np.linalg.eigvalsh(Gw - G) > -1e-14)  # lambda >= 1 pointwise


def test_gram_bad_input(ws, plate):
    f = truth9(ws)
    with pytest.raises(InputError, match=r"weight: expected finite positive values"):
        spatial_gram(f, plate, weight=lambda xy: xy[:, 0] - 0.1)
    with pytest.raises(InputError, match=r"weight: expected finite positive values"):
        spatial_gram(f, plate, weight=lambda xy: np.where(xy[:, 0] > 0.3, np.nan, 1.0))
    with pytest.raises(InputError, match=r"weight: expected a finite positive number"):
        spatial_gram(f, plate, weight=-1.0)
    with pytest.raises(InputError, match=r"weight: expected values of shape"):
        spatial_gram(f, plate, weight=lambda xy: np.ones((xy.shape[0], 2)))

    def nan_shapes(xy):
        out = ws.truth_shapes(xy, 4)
        out[::7, 3] = np.nan
        return out

    with pytest.raises(InputError, match=r"shapes: expected finite values on the domain"):
        spatial_gram(nan_shapes, plate)
    with pytest.raises(InputError, match=r"shapes: expected values with \d+ rows"):
        spatial_gram(lambda xy: np.ones((3, 2)), plate)
    with pytest.raises(InputError, match=r"shapes: expected a callable"):
        spatial_gram(np.ones((3, 3)), plate)
    with pytest.raises(InputError, match=r"domain: expected a Rectangle, Disc or Polygon"):
        spatial_gram(f, (0, 0, 1, 1))


# ------------------------------------------------------------------ factor
def test_factor_upper_triangular(ws):
    U = spatial_gram(truth9(ws), ws.wafer)
    Lt = spatial_factor(U)
    assert np.allclose(Lt, np.triu(Lt)) and np.all(np.diag(Lt) > 0)
    np.testing.assert_allclose(Lt.T @ Lt, U, rtol=1e-12, atol=1e-14 * np.abs(U).max())


def test_factor_rank_deficient_names_modes(ws):
    def dependent(xy):
        L = ws.truth_shapes(xy, 5)
        return np.column_stack([L[:, :4], 2.0 * L[:, 1] - L[:, 3], L[:, 4]])

    U = spatial_gram(dependent, ws.wafer)
    with pytest.raises(RankDeficientError, match=r"modes \[1, 3, 4\]") as info:
        spatial_factor(U)
    assert isinstance(info.value, InputError)

    def near_dependent(xy):  # dependent up to 1e-7 of a smooth extra shape
        L = ws.truth_shapes(xy, 6)
        return np.column_stack([L[:, :5], L[:, 0] + L[:, 2] + 1e-7 * L[:, 5]])

    with pytest.raises(RankDeficientError, match=r"modes \[0, 2, 5\]"):
        spatial_factor(spatial_gram(near_dependent, ws.wafer))

    def zero_mode(xy):
        L = ws.truth_shapes(xy, 3)
        return np.column_stack([L, np.zeros(xy.shape[0])])

    with pytest.raises(RankDeficientError, match=r"mode\(s\) \[3\].*zero"):
        spatial_factor(spatial_gram(zero_mode, ws.wafer))
    with pytest.raises(InputError, match=r"Upsilon: expected a symmetric matrix"):
        spatial_factor([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(InputError, match=r"Upsilon: expected finite values"):
        spatial_factor([[1.0, np.nan], [np.nan, 1.0]])
    with pytest.raises(InputError, match=r"Upsilon: expected a non-empty square"):
        spatial_factor(np.ones((2, 3)))


# ----------------------------------------------------------------- Lemma 1
def _lam(ws):
    c, r = np.array(ws.wafer_center), ws.wafer_radius
    return lambda xy: 1.0 + 3.0 * ((xy - c) ** 2).sum(axis=1) / r ** 2 + 0.5 * np.sin(
        20 * xy[:, 0])


@pytest.mark.parametrize("weighted", [False, True])
def test_lemma1_signal_norm(ws, plate, weighted):
    rng = np.random.default_rng(17)
    e = rng.standard_normal((9, 40))
    e[3:] *= 0.05  # flexible modes smaller, as in a tracking error
    f = truth9(ws)
    weight = _lam(ws) if weighted else None
    for dom in (ws.wafer, plate):
        Lt = spatial_factor(spatial_gram(f, dom, weight=weight, quadrature="gauss", n=48))
        want = np.linalg.norm(Lt @ e)  # ||Lt e_eta||_2 over all time samples
        # brute force on a 200 x 200 trapezoid grid (polar on the disc)
        brute = spatial_norm(lambda xy: f(xy) @ e, dom, weight=weight,
                             quadrature="trapezoid", n=200)
        assert brute == pytest.approx(want, rel=1e-3)
        assert abs(brute / want - 1) < 1e-4  # measured: ~1e-5


def _stable_T(rng, n_m, n_w, n_x=8):
    """Seeded stable system: lightly damped pole pairs in a random basis."""
    wn = rng.uniform(1.0, 20.0, n_x // 2)
    zeta = rng.uniform(0.05, 0.3, n_x // 2)
    A = np.zeros((n_x, n_x))
    for k, (w, z) in enumerate(zip(wn, zeta, strict=True)):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[-z * w, w], [-w, -z * w]]
    V = rng.standard_normal((n_x, n_x))
    A = V @ A @ np.linalg.inv(V)
    return control.ss(A, rng.standard_normal((n_x, n_w)), rng.standard_normal((n_m, n_x)),
                      0.1 * rng.standard_normal((n_m, n_w)))


def _hinf(sys) -> float:
    try:
        from spatial_hinf.synthesis.norms import hinf_norm
    except ImportError:  # pragma: no cover - fallback while synthesis is missing
        hinf_norm = None
    if hinf_norm is not None:
        return float(hinf_norm(sys))
    w = np.logspace(-2, 3, 20000)  # pragma: no cover
    return float(max(np.linalg.norm(sys(1j * x), 2) for x in w))  # pragma: no cover


def _peak(fun, w) -> float:
    vals = np.array([fun(x) for x in w])
    i = int(np.argmax(vals))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    res = minimize_scalar(lambda x: -fun(x), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10 * hi})
    return max(vals[i], -res.fun)


@pytest.mark.parametrize("weighted", [False, True])
def test_lemma1_induced_norm(ws, weighted):
    rng = np.random.default_rng(2017)
    T = _stable_T(rng, 9, 2)
    f = truth9(ws)
    dom = ws.wafer
    weight = _lam(ws) if weighted else None
    # the spatially integrated operator on a brute-force 200 x 200 grid
    pts, wq = dom.quadrature("trapezoid", 200)
    lam = np.ones(wq.size) if weight is None else weight(pts)
    Lg = f(pts)
    U_grid = Lg.T @ ((wq * lam)[:, None] * Lg)
    A, B, C, D = (np.asarray(M) for M in control.ssdata(T))

    def spatial_gain(w: float) -> float:
        G = D + C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)
        return float(np.sqrt(max(np.linalg.eigvalsh(G.conj().T @ U_grid @ G).max(), 0.0)))

    spatial = _peak(spatial_gain, np.logspace(-2, 3, 4000))
    Lt = spatial_factor(spatial_gram(f, dom, weight=weight, quadrature="gauss", n=48))
    Tt = control.ss(A, B, Lt @ C, Lt @ D)
    hinf = _hinf(Tt)
    assert spatial == pytest.approx(hinf, rel=1e-3)
    # the dense sweep of ||Lt T(jw)|| agrees as well
    dense = _peak(lambda w: float(np.linalg.norm(
        Lt @ (D + C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)), 2)),
        np.logspace(-2, 3, 4000))
    assert dense == pytest.approx(hinf, rel=1e-6)


def test_spatial_norm_direct(ws, plate):
    # closed form: ||1||_{2(D)} = sqrt(area); two time samples add in squares
    assert spatial_norm(lambda xy: np.ones(xy.shape[0]), ws.wafer) == pytest.approx(
        np.sqrt(ws.wafer.area), rel=1e-13)
    s2 = spatial_norm(lambda xy: np.column_stack([np.ones(len(xy)), 2 * np.ones(len(xy))]),
                      plate)
    assert s2 == pytest.approx(np.sqrt(5 * plate.area), rel=1e-13)
    with pytest.raises(InputError, match=r"signal: expected finite values"):
        spatial_norm(lambda xy: np.full(xy.shape[0], np.inf), plate)
    with pytest.raises(InputError, match=r"weight: expected finite positive values"):
        spatial_norm(lambda xy: np.ones(xy.shape[0]), plate, weight=lambda xy: 0 * xy[:, 0])
