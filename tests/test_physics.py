"""physics.py against independent reference values (SciPy + mpmath + Rayleigh-Ritz) and first principles."""
from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np
import pytest

from chladni_vision import physics as P

REF = Path(__file__).resolve().parents[2] / "shared" / "reference"


def _rows(name, *prefix):
    """One pytest param per reference row (``prefix`` values first); a skip when the file is absent."""
    path = REF / name
    if not path.is_file():
        return [pytest.param(*prefix, None, marks=pytest.mark.skip(reason=f"{path} absent"))]
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [pytest.param(*prefix, r, id=f"{name[:-4]}-{i}") for i, r in enumerate(rows)]


def _radii(row, count):
    return [float(row[f"r{k}_over_a"]) for k in range(1, count + 1) if row.get(f"r{k}_over_a")]


# ---------------------------------------------------------------------------------- reference

@pytest.mark.parametrize("row", _rows("membrane_clamped.csv"))
def test_clamped_membrane_reference(row):
    mode = P.get_mode("clamped-membrane", int(row["m"]), int(row["n"]))
    assert mode.eigenvalue == pytest.approx(float(row["alpha_mpmath"]), abs=1e-10)
    ref = _radii(row, 7)
    assert mode.nodal_circles == int(row["n_interior_circles"]) == len(ref)
    np.testing.assert_allclose(mode.circle_radii_over_a, ref, atol=1e-8, rtol=0)


@pytest.mark.parametrize("row", _rows("membrane_free.csv"))
def test_free_membrane_reference(row):
    mode = P.get_mode("free-membrane", int(row["m"]), int(row["n"]))
    assert mode.eigenvalue == pytest.approx(float(row["alpha_prime_mpmath"]), abs=1e-10)
    ref = _radii(row, 8)
    assert mode.nodal_circles == int(row["n_interior_circles"]) == len(ref)
    np.testing.assert_allclose(mode.circle_radii_over_a, ref, atol=1e-8, rtol=0)


_PLATE_FILES = {
    "plate_clamped.csv": "clamped-plate",
    "plate_simply_supported_nu0.3.csv": "simply-supported-plate",
    "plate_simply_supported_nu0.33.csv": "simply-supported-plate",
    "plate_free_nu0.3.csv": "free-plate",
    "plate_free_nu0.33.csv": "free-plate",
    "plate_centre_point_supported_free_edge_nu0.3.csv": "centre-held-plate",
    "plate_centre_point_supported_free_edge_nu0.33.csv": "centre-held-plate",
}


@pytest.mark.parametrize("model,row", [p for name, model in _PLATE_FILES.items()
                                       for p in _rows(name, model)])
def test_plate_reference(model, row):
    nu = 0.3 if row["nu"] == "any" else float(row["nu"])
    m, n = int(row["m_nodal_diameters"]), int(row["n_nodal_circles"])
    mode = P.get_mode(model, m, n, nu=nu)
    assert mode.eigen_name == "lambda_sq"
    assert mode.eigenvalue == pytest.approx(float(row["lambda_sq"]), rel=1e-8)
    assert math.sqrt(mode.eigenvalue) == pytest.approx(float(row["lambda"]), abs=1e-10)
    assert mode.coeffs[0] == pytest.approx(float(row["C_shape"]), rel=1e-8)
    ref = _radii(row, 4)
    assert mode.nodal_circles == n == len(ref)
    np.testing.assert_allclose(mode.circle_radii_over_a, ref, atol=1e-8, rtol=0)


@pytest.mark.parametrize("row", _rows("plate_centre_hub_clamped_free_edge.csv"))
def test_hub_plate_reference(row):
    m, n = int(row["m_nodal_diameters"]), int(row["n_nodal_circles"])
    mode = P.get_mode("centre-held-plate", m, n, nu=float(row["nu"]),
                      hub_ratio=float(row["hub_radius_ratio_b_over_a"]))
    # the file prints lambda_sq to 8 decimals and lambda to 10
    assert mode.eigenvalue == pytest.approx(float(row["lambda_sq"]), rel=1e-8)
    assert math.sqrt(mode.eigenvalue) == pytest.approx(float(row["lambda"]), abs=2e-10)
    ref = _radii(row, 4)
    assert mode.nodal_circles == n == len(ref)
    np.testing.assert_allclose(mode.circle_radii_over_a, ref, atol=1e-8, rtol=0)


# ---------------------------------------------------------------------------------- duralumin

DURALUMIN_HZ = {(0, 1): 74.971, (1, 1): 119.455, (2, 1): 160.105, (0, 2): 172.091,
                (3, 1): 198.904, (1, 2): 218.714}


def test_duralumin_membrane():
    a, t, sigma = 0.150, 1200.0, 1.390
    c = P.membrane_wave_speed(tension_n_per_m=t, areal_density_kg_per_m2=sigma)
    assert c == pytest.approx(29.38, abs=0.005)
    lad = P.ladder("clamped-membrane")
    assert [(md.m, md.n) for md in lad[:6]] == list(DURALUMIN_HZ)  # the order, too
    for (m, n), f_ref in DURALUMIN_HZ.items():
        mode = P.get_mode("clamped-membrane", m, n)
        f = P.frequency_hz(mode, radius_m=a, tension_n_per_m=t, areal_density_kg_per_m2=sigma)
        assert f == pytest.approx(f_ref, abs=0.005)
        assert P.frequency_hz(mode, radius_m=a, wave_speed_m_per_s=c) == pytest.approx(f, rel=1e-12)
        assert P.wave_speed_from_frequency(mode, f, a) == pytest.approx(c, rel=1e-12)
    (r,) = P.get_mode("clamped-membrane", 0, 2).circle_radii_over_a
    assert r * a == pytest.approx(0.06535, abs=5e-6)


# ---------------------------------------------------------------------------------- shapes

def _all_modes():
    out = []
    for model in P.CIRCULAR_MODELS:
        for md in P.ladder(model, max_m=3, max_n=3):
            out.append(pytest.param(md, id=f"{model}-{md.m}-{md.n}"))
    for md in P.ladder("centre-held-plate", max_m=3, max_n=2, hub_ratio=0.05):
        out.append(pytest.param(md, id=f"hub-{md.m}-{md.n}"))
    return out


@pytest.mark.parametrize("mode", _all_modes())
def test_shape_vanishes_on_nodal_lines(mode):
    phi = 17.0
    theta = np.deg2rad(np.linspace(0, 360, 73))
    # on every nodal circle, whatever the angle
    for r in mode.circle_radii_over_a:
        assert np.max(np.abs(P.mode_shape(mode, r, theta, phi))) < 1e-9
    # on every nodal diameter, whatever the radius (both halves of the line)
    angles = P.diameter_angles_deg(mode.m, phi)
    assert len(angles) == mode.m and np.all((angles >= 0) & (angles < 180))
    r = np.linspace(0.05, 1.0, 40)
    for ang in angles:
        for half in (0.0, 180.0):
            assert np.max(np.abs(P.mode_shape(mode, r, np.deg2rad(ang + half), phi))) < 1e-12
    # and not elsewhere: the antinodal direction at mid-radius between circles
    grid = np.linspace(0.0, 1.0, 2001)
    rad = P.radial_shape(mode, grid)
    assert np.max(np.abs(rad)) == pytest.approx(1.0, abs=1e-4)  # the grid may miss the peak
    assert np.max(np.abs(rad)) <= 1.0 + 1e-12
    inside = (grid > (mode.hub_ratio or 0.0) + 1e-3) & (grid < 1 - 1e-3)
    sign_changes = np.count_nonzero(np.diff(np.sign(rad[inside])) != 0)
    assert sign_changes == mode.nodal_circles


def _d(f, r, h=1e-3):
    """First three derivatives of f at r by central differences (f analytic across r)."""
    y = f(r + h * np.arange(-3, 4))
    d1 = (-y[1] + 8 * y[2] - 8 * y[4] + y[5]) / (-12 * h)
    d2 = (-y[1] + 16 * y[2] - 30 * y[3] + 16 * y[4] - y[5]) / (12 * h * h)
    d3 = (y[0] - 8 * y[1] + 13 * y[2] - 13 * y[4] + 8 * y[5] - y[6]) / (8 * h ** 3)
    return y[3], d1, d2, d3


@pytest.mark.parametrize("mode", [p for p in _all_modes() if "membrane" in p.id and "free" not in p.id])
def test_clamped_membrane_rim(mode):
    assert abs(P.radial_shape(mode, 1.0)) < 1e-12


@pytest.mark.parametrize("mode", [p for p in _all_modes() if p.id.startswith("free-membrane")])
def test_free_membrane_rim(mode):
    _, d1, _, _ = _d(lambda r: P.radial_shape(mode, r), 1.0)
    assert abs(d1) < 1e-8 * mode.eigenvalue


@pytest.mark.parametrize("mode", [p for p in _all_modes() if "plate" in p.id or "hub" in p.id])
def test_plate_boundary_conditions(mode):
    """Clamped: w = w' = 0; simply supported: w = M = 0; free edge: M = V = 0 (finite differences)."""
    lam = math.sqrt(mode.eigenvalue)
    nu, m = mode.nu, mode.m
    w, d1, d2, d3 = _d(lambda r: P.radial_shape(mode, r), 1.0)
    moment = d2 + nu * (d1 - m * m * w)
    # V ~ (lap_m R)' - (1 - nu) m^2 (R' - R) at r = 1, lap_m R = R'' + R' - m^2 R
    shear = d3 + d2 - d1 + 2 * m * m * w - m * m * d1 - (1 - nu) * m * m * (d1 - w)
    scale = lam ** 3  # |R| <= 1, each derivative brings a factor of about lambda
    if mode.model == "clamped-plate":
        assert abs(w) < 1e-12 and abs(d1) < 1e-6 * lam
    elif mode.model == "simply-supported-plate":
        assert abs(w) < 1e-12 and abs(moment) < 1e-6 * lam ** 2
    else:
        assert abs(moment) < 1e-6 * lam ** 2 and abs(shear) < 1e-5 * scale
    if mode.model == "centre-held-plate":
        if mode.hub_ratio is None:
            assert abs(P.radial_shape(mode, 0.0)) < 1e-12  # the point support
        else:
            b = mode.hub_ratio
            wb, d1b, _, _ = _d(lambda r: _hub_raw(mode, r), b, h=1e-4)
            assert abs(wb) < 1e-10 and abs(d1b) < 1e-6 * lam


def _hub_raw(mode, r):
    """The hub shape continued inside the hub (radial_shape returns 0 there)."""
    from scipy import special as sp

    a, b, c, d = mode.coeffs
    x = math.sqrt(mode.eigenvalue) * np.asarray(r)
    raw = a * sp.jv(mode.m, x) + b * sp.yv(mode.m, x) + c * sp.iv(mode.m, x) + d * sp.kv(mode.m, x)
    return raw / P._peak(mode)


# ---------------------------------------------------------------------------------- ladders

def test_ladder_contents_and_order():
    free = P.ladder("free-plate")
    assert (free[0].m, free[0].n) == (2, 0)
    labels = {(md.m, md.n) for md in free}
    assert (0, 0) not in labels and (1, 0) not in labels and (0, 1) in labels
    held = P.ladder("centre-held-plate")
    assert (held[0].m, held[0].n) == (0, 0) and (1, 0) not in {(md.m, md.n) for md in held}
    hub = P.ladder("centre-held-plate", hub_ratio=0.02)
    assert [(md.m, md.n) for md in hub[:3]] == [(1, 0), (0, 0), (2, 0)]
    assert all(md.hub_ratio == 0.02 for md in hub)
    fm = P.ladder("free-membrane", max_m=2, max_n=2)
    assert len(fm) == 6 and fm[0].eigenvalue > 0
    for model in P.CIRCULAR_MODELS:
        lad = P.ladder(model, max_m=6, max_n=4)
        ev = [md.eigenvalue for md in lad]
        assert ev == sorted(ev) and all(md.m <= 6 and md.n <= 4 for md in lad)
        assert len({(md.m, md.n) for md in lad}) == len(lad)


def test_ladder_speed_cached():
    for model in P.CIRCULAR_MODELS:
        P.ladder(model)
    t0 = time.perf_counter()
    for model in P.CIRCULAR_MODELS:
        P.ladder(model)
    assert time.perf_counter() - t0 < 0.05


def test_nu_dependence():
    # clamped eigenvalues do not depend on nu; free-edge ones do (reference: 5.2300 at 0.3, 5.2620 at 0.33)
    a = P.get_mode("clamped-plate", 2, 1, nu=0.25).eigenvalue
    b = P.get_mode("clamped-plate", 2, 1, nu=0.4).eigenvalue
    assert a == pytest.approx(b, rel=1e-12)
    f3 = P.get_mode("free-plate", 2, 0, nu=0.3).eigenvalue
    f33 = P.get_mode("free-plate", 2, 0, nu=0.33).eigenvalue
    assert abs(f33 / f3 - 1) > 1e-2


@pytest.mark.parametrize("call,word", [
    (lambda: P.get_mode("square-plate", 1, 1), "model"),
    (lambda: P.get_mode("free-plate", 0, 0), "n"),
    (lambda: P.get_mode("free-plate", 1, 0), "n"),
    (lambda: P.get_mode("centre-held-plate", 1, 0), "n"),
    (lambda: P.get_mode("clamped-membrane", 0, 0), "n"),
    (lambda: P.get_mode("clamped-membrane", -1, 1), "m"),
    (lambda: P.get_mode("free-plate", 2, 0, nu=0.5), "nu"),
    (lambda: P.get_mode("free-plate", 2, 0, nu=-1.0), "nu"),
    (lambda: P.get_mode("free-plate", 2, 0, hub_ratio=0.1), "hub_ratio"),
    (lambda: P.get_mode("centre-held-plate", 2, 0, hub_ratio=0.9), "hub_ratio"),
    (lambda: P.get_mode("clamped-membrane", 1.5, 1), "m"),
    (lambda: P.ladder("rectangular-membrane"), "model"),
])
def test_invalid_input_names_parameter(call, word):
    with pytest.raises(ValueError, match=rf"^{word}:"):
        call()


def test_free_membrane_rigid_mode():
    rigid = P.get_mode("free-membrane", 0, 0)
    assert rigid.eigenvalue == 0.0 and rigid.nodal_circles == 0
    np.testing.assert_allclose(P.radial_shape(rigid, np.linspace(0, 1, 5)), 1.0)
    with pytest.raises(ValueError, match="^n:"):
        P.get_mode("free-membrane", 1, 0)


def test_diameter_angles():
    np.testing.assert_allclose(P.diameter_angles_deg(2, 0.0), [45.0, 135.0])
    np.testing.assert_allclose(P.diameter_angles_deg(3, 10.0), [40.0, 100.0, 160.0])
    np.testing.assert_allclose(P.diameter_angles_deg(1, 100.0), [10.0])
    assert P.diameter_angles_deg(0, 33.0).size == 0


# ---------------------------------------------------------------------------------- frequencies

def test_plate_frequency_and_inverses():
    mode = P.get_mode("free-plate", 2, 0, nu=0.3)
    a, h, e, rho = 0.120, 1.0e-3, 200e9, 7850.0
    d = e * h ** 3 / (12 * (1 - 0.3 ** 2))
    f_ref = mode.eigenvalue / (2 * math.pi * a * a) * math.sqrt(d / (rho * h))
    f = P.frequency_hz(mode, radius_m=a, thickness_m=h, youngs_modulus_pa=e, density_kg_per_m3=rho)
    assert f == pytest.approx(f_ref, rel=1e-12)
    assert P.frequency_hz(mode, radius_m=a, thickness_m=h, youngs_modulus_pa=e,
                          areal_density_kg_per_m2=rho * h) == pytest.approx(f, rel=1e-12)
    s = P.plate_stiffness_from_frequency(mode, f, a)
    assert s == pytest.approx(math.sqrt(d / (rho * h)), rel=1e-12)
    assert P.frequency_hz(mode, radius_m=a, stiffness_m2_per_s=s) == pytest.approx(f, rel=1e-12)
    assert P.youngs_modulus_from_frequency(mode, f, a, h, rho) == pytest.approx(e, rel=1e-12)


@pytest.mark.parametrize("kwargs,word", [
    ({"radius_m": 0.1}, "wave_speed_m_per_s"),
    ({"radius_m": 0.1, "tension_n_per_m": 100.0}, "areal_density_kg_per_m2"),
    ({"radius_m": -0.1, "wave_speed_m_per_s": 30.0}, "radius_m"),
    ({"radius_m": 0.1, "wave_speed_m_per_s": float("nan")}, "wave_speed_m_per_s"),
])
def test_membrane_frequency_missing_parameter(kwargs, word):
    with pytest.raises(ValueError, match=rf"^{word}:"):
        P.frequency_hz(P.get_mode("clamped-membrane", 0, 1), **kwargs)


def test_plate_frequency_missing_parameter():
    mode = P.get_mode("clamped-plate", 0, 0)
    with pytest.raises(ValueError, match="^density_kg_per_m3:"):
        P.frequency_hz(mode, radius_m=0.1, thickness_m=1e-3, youngs_modulus_pa=70e9)
    with pytest.raises(ValueError, match="^thickness_m:"):
        P.frequency_hz(mode, radius_m=0.1)


# ---------------------------------------------------------------------------------- rectangle

def test_rect_square_degeneracy():
    modes = P.rect_modes(1.0, max_p=7, max_q=7)
    by = {(md.p, md.q): md for md in modes}
    assert by[(1, 2)].eigenvalue == pytest.approx(by[(2, 1)].eigenvalue, rel=1e-15)
    assert by[(1, 2)].degenerate_with == ((2, 1),)
    assert set(by[(5, 5)].degenerate_with) == {(1, 7), (7, 1)}  # accidental: 1 + 49 = 25 + 25
    assert by[(1, 1)].degenerate_with == ()
    assert (modes[0].p, modes[0].q) == (1, 1)
    assert by[(2, 3)].lines_x_over_lx == (0.5,) and by[(2, 3)].lines_y_over_ly == (1 / 3, 2 / 3)
    # a non-square membrane splits the pair
    rect = {(md.p, md.q): md for md in P.rect_modes(1.3)}
    assert rect[(1, 2)].degenerate_with == () and rect[(2, 1)].eigenvalue > rect[(1, 2)].eigenvalue


def test_rect_mixtures_nodal_lines():
    t = np.linspace(0.02, 0.98, 49)
    # (1,2) + (2,1) at mix = +pi/4 vanishes on the anti-diagonal x + y = 1, at -pi/4 on the diagonal
    assert np.max(np.abs(P.rect_mode_shape(1, 2, t, 1 - t, mix=math.pi / 4))) < 1e-12
    assert np.max(np.abs(P.rect_mode_shape(1, 2, t, t, mix=-math.pi / 4))) < 1e-12
    assert np.max(np.abs(P.rect_mode_shape(1, 2, t, t, mix=math.pi / 4))) > 0.5
    # a pure mode vanishes on its lines and the edges
    u = P.rect_mode_shape(3, 2, np.array([1 / 3, 2 / 3, 0.0, 1.0])[:, None], t[None, :])
    assert np.max(np.abs(u)) < 1e-12
    # and the mixture is an eigenfunction of the square: -lap u = k^2 u (finite differences)
    h = 1e-3
    x, y = 0.31, 0.57
    f = lambda x, y: P.rect_mode_shape(2, 3, x, y, mix=0.7)  # noqa: E731
    lap = (f(x + h, y) + f(x - h, y) + f(x, y + h) + f(x, y - h) - 4 * f(x, y)) / h ** 2
    assert -lap == pytest.approx(np.pi ** 2 * 13 * f(x, y), rel=1e-5)


def test_rect_frequency():
    f = P.rect_frequency_hz(2, 1, width_m=0.3, height_m=0.2, wave_speed_m_per_s=30.0)
    assert f == pytest.approx(15.0 * math.hypot(2 / 0.3, 1 / 0.2), rel=1e-12)
    md = {(m.p, m.q): m for m in P.rect_modes(0.2 / 0.3)}[(2, 1)]
    assert md.eigenvalue * 30.0 / (2 * math.pi * 0.3) == pytest.approx(f, rel=1e-12)
    with pytest.raises(ValueError, match="^height_m:"):
        P.rect_frequency_hz(1, 1, width_m=0.3, height_m=0, wave_speed_m_per_s=30.0)
