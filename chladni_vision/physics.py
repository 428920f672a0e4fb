"""Vibration modes of circular membranes and thin circular plates, and of the rectangular membrane.

Pure functions, SI units, dimensionless radii ``r_over_a`` (a = plate radius).

Indexing (docs/physics.md, /work/shared/reference/README.txt):

- ``m`` is always the number of nodal diameters (angular order, u ~ cos m theta).
- clamped-membrane: ``n`` >= 1 is the index of the Bessel zero alpha = j_{m,n} (n-th positive zero
  of J_m); the mode has n - 1 interior nodal circles, at r/a = j_{m,p} / j_{m,n}, p < n.
- free-membrane: ``n`` >= 1 is the index of the positive zero alpha' = j'_{m,n} of J'_m (the
  ``scipy.special.jnp_zeros`` numbering). ``get_mode("free-membrane", 0, 0)`` returns the rigid
  translation (eigenvalue 0, flat shape, no circle); ladders exclude it. Interior circles are the
  zeros of J_m below alpha': n of them for m = 0, n - 1 for m >= 1.
- plates (clamped, simply-supported, free, centre-held): ``n`` >= 0 is the number of interior
  nodal circles 0 < r < a. The shape is J_m(lambda r/a) + C I_m(lambda r/a) and the eigenvalue is
  lambda_sq = lambda^2 = omega a^2 sqrt(rho h / D). The free plate has no (0,0) or (1,0) mode (they
  are rigid-body motions). The centre-held plate with a point support (``hub_ratio=None``) changes
  only the m = 0 family, which starts at n = 0 (the umbrella mode) and adds the Green's function
  term B G0 with G0 = Y0 + (2/pi) K0; its (1,0) is the zero-frequency rocking mode and is omitted.
  With a clamped hub of radius b (``hub_ratio=b/a``) the shape is A J + B Y + C I + D K on b < r < a
  (zero inside the hub) and every family, (0,0) and (1,0) included, starts at n = 0; circles are
  counted in b < r < a.

Roots are bracketed by sign changes of the characteristic function on a fine lambda grid and
polished with ``scipy.optimize.brentq``; nodal radii likewise on the radial shape. Every plate root
is checked to have exactly n interior circles, so a missed root cannot mislabel a mode. Ladders
are cached: the analysis calls ``ladder()`` many times per photo.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

MODELS = ("clamped-membrane", "free-membrane", "clamped-plate", "simply-supported-plate",
          "free-plate", "centre-held-plate", "rectangular-membrane")
CIRCULAR_MODELS = MODELS[:-1]
MEMBRANE_MODELS = ("clamped-membrane", "free-membrane")
PLATE_MODELS = ("clamped-plate", "simply-supported-plate", "free-plate", "centre-held-plate")

_MAX_INDEX = 60          # m and n beyond this are not a Chladni pattern anyone photographs
_LAMBDA_STEP = 0.05      # bracketing grid; roots of one family are >= ~1.5 apart in lambda
_SHAPE_GRID = 1601       # grid for nodal-circle brackets and the shape's peak
_EDGE = 1e-7             # circles strictly inside (0, 1): ignore the r = 0 and r = a zeros


@dataclass(frozen=True)
class Mode:
    """One mode of a circular membrane or plate (dimensionless).

    ``eigenvalue`` is alpha = k a (membranes, ``eigen_name == "alpha"``) or
    lambda_sq = omega a^2 sqrt(rho h / D) (plates, ``eigen_name == "lambda_sq"``).
    ``coeffs``: clamped-membrane / free-membrane: () (shape J_m(alpha r/a)); plates: (C,) of
    J_m + C I_m; centre-held point support m = 0: (B,) of (J0 - I0) + B G0; centre-held hub:
    (A, B, C, D) of A J_m + B Y_m + C I_m + D K_m. The argument of every Bessel function is
    lambda r / a with lambda = sqrt(lambda_sq). ``nu`` is the Poisson ratio the plate was solved
    for (stored for the clamped plate too: its eigenvalues do not depend on nu but D does).
    """

    model: str
    m: int
    n: int
    eigenvalue: float
    eigen_name: str
    circle_radii_over_a: tuple[float, ...]
    nu: float | None = None
    hub_ratio: float | None = None
    coeffs: tuple[float, ...] = ()

    @property
    def nodal_circles(self) -> int:
        """Number of interior nodal circles 0 < r < a (model-free count)."""
        return len(self.circle_radii_over_a)

    @property
    def label(self) -> str:
        return f"({self.m},{self.n})"

    @property
    def is_membrane(self) -> bool:
        return self.model in MEMBRANE_MODELS

    @property
    def wavenumber(self) -> float:
        """k a: alpha for membranes, lambda = sqrt(lambda_sq) for plates."""
        return self.eigenvalue if self.is_membrane else math.sqrt(self.eigenvalue)


# ----------------------------------------------------------------------------------------------
# validation

def _check_model(model: str, *, circular: bool = True) -> None:
    allowed = CIRCULAR_MODELS if circular else MODELS
    if model not in allowed:
        raise ValueError(f"model: unknown model {model!r}; expected one of {', '.join(allowed)}")


def check_circular_models(models) -> tuple:
    """``models`` as a tuple of circular model names without repeats; ValueError naming the
    parameter and the first unknown name (or an empty list)."""
    models = tuple(dict.fromkeys(models))
    for mo in models:
        if mo not in CIRCULAR_MODELS:
            raise ValueError(f"models: unknown circular model {mo!r}; expected some of {', '.join(CIRCULAR_MODELS)}")
    if not models:
        raise ValueError("models: empty; give at least one circular model")
    return models


def _check_nu(nu) -> float:
    nu = float(nu)
    if not (-1.0 < nu < 0.5):
        raise ValueError(f"nu: Poisson ratio {nu} outside (-1, 0.5)")
    return nu


def _check_hub(model: str, hub_ratio) -> float | None:
    if hub_ratio is None:
        return None
    if model != "centre-held-plate":
        raise ValueError(f"hub_ratio: only the centre-held-plate has a hub (model {model!r})")
    hub_ratio = float(hub_ratio)
    if not (1e-4 <= hub_ratio <= 0.5):
        raise ValueError(f"hub_ratio: b/a = {hub_ratio} outside [1e-4, 0.5]")
    return hub_ratio


def _key(model: str, nu, hub_ratio):
    """Normalised cache key: membranes and the clamped plate do not depend on nu for roots."""
    _check_model(model)
    hub = _check_hub(model, hub_ratio)
    if model in MEMBRANE_MODELS:
        return None, None
    return _check_nu(nu), hub


def _first_n(model: str, m: int, hub_ratio) -> int:
    """The lowest valid n of an m-family."""
    if model == "clamped-membrane":
        return 1
    if model == "free-membrane":
        return 1  # (0,0) is the rigid translation, reachable only through get_mode
    if model == "free-plate" and m <= 1:
        return 1
    if model == "centre-held-plate" and hub_ratio is None and m == 1:
        return 1
    return 0


# ----------------------------------------------------------------------------------------------
# Bessel functions and the plate boundary operators (argument x = lambda at r = a)

def _bessel(kind: str, m: int, x):
    """(f, f', f'') of J, Y, I or K of integer order m at x (derivatives in x)."""
    from scipy import special as sp

    fn = {"J": sp.jv, "Y": sp.yv, "I": sp.iv, "K": sp.kv}[kind]
    f0 = fn(m, x)
    fm1, fp1 = fn(m - 1, x), fn(m + 1, x)
    fm2, fp2 = fn(m - 2, x), fn(m + 2, x)
    if kind in "JY":
        return f0, 0.5 * (fm1 - fp1), 0.25 * (fm2 - 2.0 * f0 + fp2)
    if kind == "I":
        return f0, 0.5 * (fm1 + fp1), 0.25 * (fm2 + 2.0 * f0 + fp2)
    return f0, -0.5 * (fm1 + fp1), 0.25 * (fm2 + 2.0 * f0 + fp2)


def _moment_shear(kind: str, m: int, lam, nu: float):
    """Radial moment M and Kirchhoff shear V at r = a of f(lambda r/a) cos(m theta), times a^2, a^3.

    M[f] = l^2 f'' + nu (l f' - m^2 f); V[f] = s l^3 f' - (1 - nu) m^2 (l f' - f) with s = -1 for
    J and Y (lap f = -k^2 f) and s = +1 for I and K (lap f = +k^2 f).
    """
    f, f1, f2 = _bessel(kind, m, lam)
    s = -1.0 if kind in "JY" else 1.0
    mom = lam * lam * f2 + nu * (lam * f1 - m * m * f)
    shear = s * lam ** 3 * f1 - (1.0 - nu) * m * m * (lam * f1 - f)
    return mom, shear


def _g0_parts(lam, nu):
    """M and V of G0 = Y0 + (2/pi) K0 (the point-support Green's function, m = 0)."""
    my, vy = _moment_shear("Y", 0, lam, nu)
    mk, vk = _moment_shear("K", 0, lam, nu)
    return my + (2.0 / np.pi) * mk, vy + (2.0 / np.pi) * vk


def _hub_matrix(m: int, lam, nu: float, beta: float):
    """Rows W(b), W'(b), M(a), V(a); columns J, Y, I, K; rows and columns scaled to unit max."""
    lam = np.atleast_1d(np.asarray(lam, dtype=float))
    cols = []
    for kind in "JYIK":
        f, f1, _ = _bessel(kind, m, lam * beta)
        mom, shear = _moment_shear(kind, m, lam, nu)
        cols.append(np.stack([f, f1, mom, shear], axis=-1))
    a = np.stack(cols, axis=-1)  # (..., 4 rows, 4 cols)
    # Y and K are huge at the hub and I is huge at the rim: balance before the determinant
    # (positive scalings do not move the roots or flip the sign).
    a = a / np.max(np.abs(a), axis=-2, keepdims=True)
    a = a / np.max(np.abs(a), axis=-1, keepdims=True)
    return a


def _characteristic(model: str, m: int, lam, nu: float, hub_ratio):
    """The plate's characteristic function of lambda (vectorised); its roots are the eigenvalues.

    I_m is replaced by the exponentially scaled ive where it enters linearly, which keeps the
    function O(1) without moving its roots.
    """
    from scipy import special as sp

    lam = np.asarray(lam, dtype=float)
    if model == "clamped-plate":
        return sp.jv(m, lam) * sp.ive(m + 1, lam) + sp.ive(m, lam) * sp.jv(m + 1, lam)
    if model == "simply-supported-plate":
        mj, _ = _moment_shear("J", m, lam, nu)
        mi, _ = _moment_shear("I", m, lam, nu)
        return sp.jv(m, lam) * mi * np.exp(-lam) - sp.ive(m, lam) * mj
    if model == "centre-held-plate" and hub_ratio is not None:
        return np.linalg.det(_hub_matrix(m, lam, nu, hub_ratio))
    mj, vj = _moment_shear("J", m, lam, nu)
    mi, vi = _moment_shear("I", m, lam, nu)
    e = np.exp(-lam)
    if model == "free-plate" or m >= 1:
        return (mj * vi - mi * vj) * e / lam ** 3
    # centre-held point support, m = 0: columns (J0 - I0) and G0
    m1, v1 = mj - mi, vj - vi
    m2, v2 = _g0_parts(lam, nu)
    return (m1 * v2 - m2 * v1) * e / lam ** 3


_ROOTS: dict = {}  # (model, m, nu, hub) -> the lambda roots found so far, ascending


def _plate_roots(model: str, m: int, count: int, nu: float, hub_ratio) -> tuple[float, ...]:
    """The first ``count`` positive lambda roots of an m-family (rigid-body roots excluded).

    Cached per family; a request for more roots than known recomputes with head room.
    """
    key = (model, m, nu, hub_ratio)
    have = _ROOTS.get(key, ())
    if len(have) < count:
        have = _find_plate_roots(model, m, max(count, 6), nu, hub_ratio)
        _ROOTS[key] = have
    return have[:count]


def _find_plate_roots(model: str, m: int, count: int, nu: float, hub_ratio) -> tuple[float, ...]:
    from scipy.optimize import brentq

    # The free and point-supported m = 0, 1 families have a rigid-body root at lambda = 0 where
    # the function vanishes to high order; no flexural root lies below lambda = 1.5.
    start = 0.5 if (model in ("free-plate", "centre-held-plate") and hub_ratio is None and m <= 1) \
        else 0.05
    hi = (count + m / 2.0 + 3.0) * np.pi
    while True:
        grid = np.arange(start, hi + _LAMBDA_STEP, _LAMBDA_STEP)
        vals = _characteristic(model, m, grid, nu, hub_ratio)
        idx = np.nonzero(np.signbit(vals[:-1]) != np.signbit(vals[1:]))[0]
        if len(idx) >= count:
            break
        hi *= 1.5
    f = lambda x: float(_characteristic(model, m, x, nu, hub_ratio).squeeze())  # noqa: E731
    return tuple(brentq(f, grid[i], grid[i + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps,
                        maxiter=200) for i in idx[:count])


# ----------------------------------------------------------------------------------------------
# radial shapes

def _raw_radial(model: str, m: int, k: float, coeffs, hub_ratio, r):
    """Unnormalised radial shape at r = r/a (array), k = alpha or lambda."""
    from scipy import special as sp

    x = k * r
    if model in MEMBRANE_MODELS:
        if k == 0.0:
            return np.ones_like(x)
        return sp.jv(m, x)
    if model == "centre-held-plate" and hub_ratio is not None:
        a, b, c, d = coeffs
        xs = np.maximum(x, k * hub_ratio)
        out = a * sp.jv(m, xs) + b * sp.yv(m, xs) + c * sp.iv(m, xs) + d * sp.kv(m, xs)
        return np.where(r <= hub_ratio, 0.0, out)
    if model == "centre-held-plate" and m == 0:
        (b,) = coeffs
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            g0 = sp.y0(x) + (2.0 / np.pi) * sp.k0(x)
        g0 = np.where(x > 0, g0, 0.0)  # G0(0) = 0: the log singularities of Y0 and K0 cancel
        return sp.j0(x) - sp.i0(x) + b * g0
    (c,) = coeffs
    return sp.jv(m, x) + c * sp.iv(m, x)


def _shape_coeffs(model: str, m: int, lam: float, nu: float, hub_ratio) -> tuple[float, ...]:
    from scipy import special as sp

    if model in ("clamped-plate", "simply-supported-plate"):
        return (float(-sp.jv(m, lam) / sp.iv(m, lam)),)
    if model == "centre-held-plate" and hub_ratio is not None:
        lam_a = np.array([lam])
        raw = []
        for kind in "JYIK":
            f, f1, _ = _bessel(kind, m, lam_a * hub_ratio)
            mom, shear = _moment_shear(kind, m, lam_a, nu)
            raw.append(np.stack([f, f1, mom, shear], axis=-1))
        a = np.stack(raw, axis=-1)[0]
        col = np.max(np.abs(a), axis=0)
        row = np.max(np.abs(a / col), axis=1)
        _, _, vt = np.linalg.svd((a / col) / row[:, None])
        v = vt[-1] / col
        return tuple(float(x) for x in v / v[0])
    mj, vj = _moment_shear("J", m, lam, nu)
    mi, vi = _moment_shear("I", m, lam, nu)
    if model == "free-plate" or m >= 1:
        return (float(-mj / mi),)
    mg, _ = _g0_parts(lam, nu)
    return (float(-(mj - mi) / mg),)


def _sign_change_roots(fun, lo: float, hi: float) -> tuple[float, ...]:
    from scipy.optimize import brentq

    r = np.linspace(lo, hi, _SHAPE_GRID)
    v = fun(r)
    # A true nodal circle crosses with a finite slope; sign flips among values at rounding level
    # (next to a clamped hub, where R ~ (r - b)^2) are noise.
    big = np.maximum(np.abs(v[:-1]), np.abs(v[1:])) > 1e-9 * np.max(np.abs(v))
    idx = np.nonzero((np.signbit(v[:-1]) != np.signbit(v[1:])) & big)[0]
    return tuple(brentq(lambda t: float(fun(np.array([t]))[0]), r[i], r[i + 1], xtol=1e-15,
                        rtol=4 * np.finfo(float).eps, maxiter=200) for i in idx)


# ----------------------------------------------------------------------------------------------
# public API: modes and ladders

@functools.lru_cache(maxsize=8192)
def _get_mode(model: str, m: int, n: int, nu, hub_ratio) -> Mode:
    from scipy import special as sp

    if model == "clamped-membrane":
        zeros = sp.jn_zeros(m, n)
        alpha = float(zeros[-1])
        return Mode(model, m, n, alpha, "alpha", tuple(float(z / alpha) for z in zeros[:-1]))
    if model == "free-membrane":
        if n == 0:
            return Mode(model, m, n, 0.0, "alpha", ())
        alpha = float(sp.jnp_zeros(m, n)[-1])
        zeros = sp.jn_zeros(m, n + 1)
        return Mode(model, m, n, alpha, "alpha",
                    tuple(float(z / alpha) for z in zeros if z < alpha))
    n0 = _first_n(model, m, hub_ratio)
    lam = _plate_roots(model, m, n - n0 + 1, nu, hub_ratio)[-1]
    coeffs = _shape_coeffs(model, m, lam, nu, hub_ratio)
    # Next to a clamped hub R ~ (r - b)^2 sits at rounding level; no circle is that close.
    lo = _EDGE if hub_ratio is None else hub_ratio + 2e-3
    circles = _sign_change_roots(lambda r: _raw_radial(model, m, lam, coeffs, hub_ratio, r),
                                 lo, 1.0 - _EDGE)
    if len(circles) != n:  # a missed or spurious root: never hand out a mislabelled mode
        raise RuntimeError(f"{model} ({m},{n}): root lambda={lam:.6f} has {len(circles)} circles")
    return Mode(model, m, n, lam * lam, "lambda_sq", circles, nu=nu, hub_ratio=hub_ratio,
                coeffs=coeffs)


def get_mode(model: str, m: int, n: int, *, nu: float = 0.3, hub_ratio: float | None = None) -> Mode:
    """The mode (m, n) of ``model`` (indexing in the module docstring).

    ``nu`` (Poisson ratio, in (-1, 0.5)) matters for plates only; ``hub_ratio`` = b/a only for
    the centre-held-plate (None = point support). ValueError names the offending parameter,
    including modes that do not exist (free plate (0,0), (1,0); point-held (1,0)).
    """
    nu, hub = _key(model, nu, hub_ratio)
    if model in PLATE_MODELS and nu is None:  # pragma: no cover - _key always sets it
        raise ValueError("nu: required for plates")
    for name, v in (("m", m), ("n", n)):
        if isinstance(v, bool) or int(v) != v:
            raise ValueError(f"{name}: {v!r} is not an integer")
    m, n = int(m), int(n)
    if not 0 <= m <= _MAX_INDEX:
        raise ValueError(f"m: {m} outside 0..{_MAX_INDEX}")
    if not 0 <= n <= _MAX_INDEX:
        raise ValueError(f"n: {n} outside 0..{_MAX_INDEX}")
    n0 = 0 if (model == "free-membrane" and m == 0) else _first_n(model, m, hub)
    if n < n0:
        why = {"clamped-membrane": "n counts Bessel zeros from 1",
               "free-membrane": "n counts positive zeros of J'_m from 1"}.get(
            model, "that mode is a zero-frequency rigid-body motion")
        raise ValueError(f"n: {model} has no mode ({m},{n}): {why}")
    return _get_mode(model, m, n, nu, hub)


@functools.lru_cache(maxsize=512)
def _ladder(model: str, max_m: int, max_n: int, nu, hub) -> tuple[Mode, ...]:
    modes = [_get_mode(model, m, n, nu, hub)
             for m in range(max_m + 1) for n in range(_first_n(model, m, hub), max_n + 1)]
    return tuple(sorted(modes, key=lambda md: (md.eigenvalue, md.m, md.n)))


def ladder(model: str, *, max_m: int = 6, max_n: int = 4, nu: float = 0.3,
           hub_ratio: float | None = None) -> list[Mode]:
    """All modes with m <= max_m and n <= max_n (the model's own n), sorted by eigenvalue.

    Cached; returns a new list each call (the Modes are immutable). Rigid-body modes are
    excluded (free-membrane (0,0), free-plate (0,0)/(1,0), point-held (1,0)).
    """
    nu, hub = _key(model, nu, hub_ratio)
    if not (0 <= int(max_m) <= _MAX_INDEX and 0 <= int(max_n) <= _MAX_INDEX):
        raise ValueError(f"max_m/max_n: must be in 0..{_MAX_INDEX}")
    return list(_ladder(model, int(max_m), int(max_n), nu, hub))


@functools.lru_cache(maxsize=8192)
def _peak(mode: Mode) -> float:
    """max |R| on [0, 1] of the unnormalised radial shape (grid, then a bounded refinement)."""
    from scipy.optimize import minimize_scalar

    f = lambda r: _raw_radial(mode.model, mode.m, mode.wavenumber, mode.coeffs,  # noqa: E731
                              mode.hub_ratio, r)
    r = np.linspace(0.0, 1.0, _SHAPE_GRID)
    v = np.abs(f(r))
    i = int(np.argmax(v))
    lo, hi = r[max(i - 1, 0)], r[min(i + 1, len(r) - 1)]
    res = minimize_scalar(lambda t: -abs(float(f(np.array([t]))[0])), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-12})
    return max(float(v[i]), -float(res.fun))


def radial_shape(mode: Mode, r_over_a) -> np.ndarray:
    """R(r/a), normalised so that max |R| on [0, 1] is 1 (natural sign kept: J_m's leading term).

    Values outside [0, 1] follow the same formula (callers mask the plate); r < 0 is an error.
    Inside a centre-held hub (r < b) R = 0.
    """
    r = np.asarray(r_over_a, dtype=float)
    if np.any(r < 0):
        raise ValueError("r_over_a: negative radius")
    return _raw_radial(mode.model, mode.m, mode.wavenumber, mode.coeffs, mode.hub_ratio, r) \
        / _peak(mode)


def mode_shape(mode: Mode, r_over_a, theta_rad, phi_deg: float = 0.0) -> np.ndarray:
    """u = R(r/a) cos(m (theta - phi)); phi_deg is an antinodal direction. Arrays broadcast.

    theta in radians in the plate frame (from +x toward +y, see interfaces.md).
    """
    theta = np.asarray(theta_rad, dtype=float)
    return radial_shape(mode, r_over_a) * np.cos(mode.m * (theta - np.deg2rad(phi_deg)))


def diameter_angles_deg(m: int, phi_deg: float) -> np.ndarray:
    """The m nodal diameters of cos(m (theta - phi)), as angles in [0, 180) degrees, sorted."""
    if m < 0 or int(m) != m:
        raise ValueError(f"m: {m!r} is not a non-negative integer")
    m = int(m)
    if m == 0:
        return np.zeros(0)
    k = np.arange(m)
    return np.sort(np.mod(phi_deg + (90.0 + 180.0 * k) / m, 180.0))


# ----------------------------------------------------------------------------------------------
# frequencies and their inverses

def _positive(name: str, v) -> float:
    if v is None:
        raise ValueError(f"{name}: required")
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be a positive number, got {v}")
    return v


def membrane_wave_speed(*, wave_speed_m_per_s=None, tension_n_per_m=None,
                        areal_density_kg_per_m2=None) -> float:
    """c in m/s: given directly, or sqrt(T / sigma)."""
    if wave_speed_m_per_s is not None:
        return _positive("wave_speed_m_per_s", wave_speed_m_per_s)
    if tension_n_per_m is None and areal_density_kg_per_m2 is None:
        raise ValueError("wave_speed_m_per_s: required (or tension_n_per_m and areal_density_kg_per_m2)")
    t = _positive("tension_n_per_m", tension_n_per_m)
    s = _positive("areal_density_kg_per_m2", areal_density_kg_per_m2)
    return math.sqrt(t / s)


def plate_stiffness(*, nu: float, thickness_m=None, youngs_modulus_pa=None, density_kg_per_m3=None,
                    areal_density_kg_per_m2=None, stiffness_m2_per_s=None) -> float:
    """sqrt(D / (rho h)) in m^2/s, D = E h^3 / (12 (1 - nu^2)); rho h from the density and the
    thickness, or given as ``areal_density_kg_per_m2``; or the stiffness itself."""
    if stiffness_m2_per_s is not None:
        return _positive("stiffness_m2_per_s", stiffness_m2_per_s)
    h = _positive("thickness_m", thickness_m)
    e = _positive("youngs_modulus_pa", youngs_modulus_pa)
    if areal_density_kg_per_m2 is not None:
        rho_h = _positive("areal_density_kg_per_m2", areal_density_kg_per_m2)
    else:
        rho_h = _positive("density_kg_per_m3", density_kg_per_m3) * h
    nu = _check_nu(nu)
    return math.sqrt(e * h ** 3 / (12.0 * (1.0 - nu * nu)) / rho_h)


def frequency_hz(mode: Mode, *, radius_m, wave_speed_m_per_s=None, tension_n_per_m=None,
                 areal_density_kg_per_m2=None, thickness_m=None, youngs_modulus_pa=None,
                 density_kg_per_m3=None, stiffness_m2_per_s=None) -> float:
    """Natural frequency in Hz.

    Membrane: f = alpha c / (2 pi a), c = wave_speed or sqrt(T / sigma).
    Plate: f = lambda_sq / (2 pi a^2) sqrt(D / (rho h)), with nu = mode.nu.
    ValueError names the first missing or invalid parameter.
    """
    a = _positive("radius_m", radius_m)
    if mode.is_membrane:
        c = membrane_wave_speed(wave_speed_m_per_s=wave_speed_m_per_s, tension_n_per_m=tension_n_per_m,
                                areal_density_kg_per_m2=areal_density_kg_per_m2)
        return mode.eigenvalue * c / (2.0 * math.pi * a)
    s = plate_stiffness(nu=mode.nu, thickness_m=thickness_m, youngs_modulus_pa=youngs_modulus_pa,
                        density_kg_per_m3=density_kg_per_m3,
                        areal_density_kg_per_m2=areal_density_kg_per_m2, stiffness_m2_per_s=stiffness_m2_per_s)
    return mode.eigenvalue * s / (2.0 * math.pi * a * a)


def wave_speed_from_frequency(mode: Mode, f_hz: float, radius_m: float) -> float:
    """Membrane wave speed c = 2 pi a f / alpha in m/s (T / sigma = c^2)."""
    if not mode.is_membrane:
        raise ValueError(f"mode: {mode.model} is not a membrane")
    if mode.eigenvalue == 0.0:
        raise ValueError("mode: the rigid (0,0) mode has no frequency")
    return 2.0 * math.pi * _positive("radius_m", radius_m) * _positive("f_hz", f_hz) / mode.eigenvalue


def plate_stiffness_from_frequency(mode: Mode, f_hz: float, radius_m: float) -> float:
    """sqrt(D / (rho h)) = 2 pi a^2 f / lambda_sq in m^2/s."""
    if mode.is_membrane:
        raise ValueError(f"mode: {mode.model} is not a plate")
    a = _positive("radius_m", radius_m)
    return 2.0 * math.pi * a * a * _positive("f_hz", f_hz) / mode.eigenvalue


def youngs_modulus_from_frequency(mode: Mode, f_hz: float, radius_m: float, thickness_m: float,
                                  density_kg_per_m3: float, nu: float | None = None) -> float:
    """E in Pa from one mode's frequency: E = 12 (1 - nu^2) rho S^2 / h^2, S = sqrt(D/(rho h)).

    ``nu`` defaults to the Poisson ratio the mode was solved for.
    """
    s = plate_stiffness_from_frequency(mode, f_hz, radius_m)
    h = _positive("thickness_m", thickness_m)
    rho = _positive("density_kg_per_m3", density_kg_per_m3)
    nu = _check_nu(mode.nu if nu is None else nu)
    return 12.0 * (1.0 - nu * nu) * rho * s * s / (h * h)


# ----------------------------------------------------------------------------------------------
# rectangular membrane (fixed edges), sides lx (x, width) and ly (y, height)

@dataclass(frozen=True)
class RectMode:
    """Mode (p, q) of a fixed-edge rectangular membrane: u = sin(p pi x/lx) sin(q pi y/ly).

    x/lx and y/ly run over [0, 1] from the corner at (-lx/2, -ly/2) of the plate frame.
    p - 1 interior nodal lines x = const (``lines_x_over_lx``), q - 1 lines y = const.
    ``eigenvalue`` = alpha = k lx = pi sqrt(p^2 + (q lx/ly)^2), so f = alpha c / (2 pi lx).
    ``degenerate_with``: the other (p', q') with the same eigenvalue (square: (q, p), plus
    accidental ones such as (1,7), (5,5)); any mixture of degenerate modes is a mode too.
    """

    p: int
    q: int
    aspect: float                   # ly / lx
    eigenvalue: float
    degenerate_with: tuple[tuple[int, int], ...] = ()
    model: str = "rectangular-membrane"
    eigen_name: str = "alpha"

    @property
    def label(self) -> str:
        return f"({self.p},{self.q})"

    @property
    def lines_x_over_lx(self) -> tuple[float, ...]:
        return tuple(k / self.p for k in range(1, self.p))

    @property
    def lines_y_over_ly(self) -> tuple[float, ...]:
        return tuple(k / self.q for k in range(1, self.q))


def _rect_alpha(p: int, q: int, aspect: float) -> float:
    return math.pi * math.hypot(p, q / aspect)


@functools.lru_cache(maxsize=256)
def _rect_modes(aspect: float, max_p: int, max_q: int) -> tuple[RectMode, ...]:
    pq = [(p, q) for p in range(1, max_p + 1) for q in range(1, max_q + 1)]
    alpha = {k: _rect_alpha(*k, aspect) for k in pq}
    out = []
    for k in pq:
        same = tuple(o for o in pq if o != k and abs(alpha[o] - alpha[k]) <= 1e-12 * alpha[k])
        out.append(RectMode(k[0], k[1], aspect, alpha[k], same))
    return tuple(sorted(out, key=lambda md: (md.eigenvalue, md.p, md.q)))


def rect_modes(aspect: float = 1.0, *, max_p: int = 6, max_q: int = 6) -> list[RectMode]:
    """Modes with 1 <= p <= max_p, 1 <= q <= max_q of a membrane with ly/lx = ``aspect``,
    sorted by eigenvalue (frequency)."""
    aspect = _positive("aspect", aspect)
    if not (1 <= int(max_p) <= _MAX_INDEX and 1 <= int(max_q) <= _MAX_INDEX):
        raise ValueError(f"max_p/max_q: must be in 1..{_MAX_INDEX}")
    return list(_rect_modes(aspect, int(max_p), int(max_q)))


def rect_mode_shape(p: int, q: int, x_over_lx, y_over_ly, mix: float = 0.0) -> np.ndarray:
    """cos(mix) u_pq + sin(mix) u_qp, u_pq = sin(p pi x/lx) sin(q pi y/ly); ``mix`` in radians.

    For p != q the mixture is an eigenmode only of a square membrane (where u_pq and u_qp are
    degenerate): mix = +-pi/4 gives the diagonal patterns (e.g. (1,2)+(2,1): the line x + y = 1).
    Arrays broadcast; x/lx, y/ly in [0, 1] from a corner.
    """
    for name, v in (("p", p), ("q", q)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name}: {v!r} is not a positive integer")
    x = np.asarray(x_over_lx, dtype=float) * np.pi
    y = np.asarray(y_over_ly, dtype=float) * np.pi
    u = math.cos(mix) * np.sin(p * x) * np.sin(q * y)
    if mix != 0.0:
        u = u + math.sin(mix) * np.sin(q * x) * np.sin(p * y)
    return u


def rect_frequency_hz(p: int, q: int, *, width_m, height_m, wave_speed_m_per_s=None,
                      tension_n_per_m=None, areal_density_kg_per_m2=None) -> float:
    """f = (c / 2) sqrt((p / lx)^2 + (q / ly)^2) in Hz, lx = width, ly = height."""
    lx = _positive("width_m", width_m)
    ly = _positive("height_m", height_m)
    c = membrane_wave_speed(wave_speed_m_per_s=wave_speed_m_per_s, tension_n_per_m=tension_n_per_m,
                            areal_density_kg_per_m2=areal_density_kg_per_m2)
    return 0.5 * c * math.hypot(p / lx, q / ly)


# ----------------------------------------------------------------------------------------------
# raw counts <-> the model's own index

def index_from_counts(model: str, m: int, nodal_circles: int) -> int:
    """The model's n for a pattern with ``m`` diameters and ``nodal_circles`` interior circles.

    clamped-membrane: n = circles + 1; free-membrane: n = circles (m = 0) or circles + 1 (m >= 1);
    plates: n = circles. The mode may still not exist (e.g. free-plate (1,0)): get_mode says so.
    """
    _check_model(model)
    if m < 0 or nodal_circles < 0:
        raise ValueError("nodal_circles: counts must be non-negative")
    if model == "clamped-membrane" or (model == "free-membrane" and m >= 1):
        return int(nodal_circles) + 1
    return int(nodal_circles)


def counts_from_index(model: str, m: int, n: int) -> int:
    """Interior nodal circles of the model's mode (m, n) (inverse of index_from_counts)."""
    _check_model(model)
    if model == "clamped-membrane" or (model == "free-membrane" and m >= 1):
        return int(n) - 1
    return int(n)
