"""Conics and the pose of a circle from its image (pure numpy).

An ellipse is (xc, yc, a, b, theta_deg): centre, semi-axes a >= b, direction of the a axis from
+x toward +y. A conic is a symmetric 3x3 C with p^T C p = 0 for homogeneous image points p.

A circle's image is the section of the cone of rays Q = K^T C K. With Q's eigenvalues
l1 >= l2 >= l3 (eigenvectors v1, v2, v3), Q - l2 I = (l1 - l2) x^2 - (l2 - l3) z^2 factors into
two planes, so the planes cutting the cone in circles have normals
n = sqrt((l1 - l2)/(l1 - l3)) v1 +- sqrt((l2 - l3)/(l1 - l3)) v3: two solutions in general,
one when the camera centre lies on the circle's axis (l1 = l2). In the view of a virtual camera
rotated to look along n the conic is a circle whose centre is the image of the circle's centre.
"""
from __future__ import annotations

import math

import numpy as np


def conic_from_ellipse(e) -> np.ndarray:
    xc, yc, a, b, th = e
    c, s = math.cos(math.radians(th)), math.sin(math.radians(th))
    # Points p = centre + R diag(a, b) (cos t, sin t): (R^T (p - c))^2 / (a^2, b^2) = 1
    R = np.array([[c, -s], [s, c]])
    M = R @ np.diag([1 / a ** 2, 1 / b ** 2]) @ R.T
    ctr = np.array([xc, yc])
    C = np.zeros((3, 3))
    C[:2, :2] = M
    C[:2, 2] = C[2, :2] = -M @ ctr
    C[2, 2] = ctr @ M @ ctr - 1.0
    return C


def ellipse_from_conic(C) -> tuple | None:
    """(xc, yc, a, b, theta_deg) of a real ellipse conic, or None."""
    C = np.asarray(C, float)
    M = C[:2, :2]
    if np.linalg.det(M) <= 0:
        return None
    ctr = np.linalg.solve(M, -C[:2, 2])
    k = -(C[2, 2] + C[:2, 2] @ ctr)     # value of the conic's quadratic form at the centre, negated
    if k == 0:
        return None
    w, V = np.linalg.eigh(M / k)
    if np.any(w <= 0):
        return None
    a, b = 1 / math.sqrt(w[0]), 1 / math.sqrt(w[1])  # w ascending -> a >= b
    th = math.degrees(math.atan2(V[1, 0], V[0, 0])) % 180.0
    return (float(ctr[0]), float(ctr[1]), float(a), float(b), float(th))


def fit_conic(pts) -> np.ndarray | None:
    """Least-squares ellipse conic through (N, 2) points (Fitzgibbon's direct fit on conditioned
    data: centred and scaled to unit RMS radius). None when the points give no ellipse."""
    p = np.asarray(pts, float).reshape(-1, 2)
    if len(p) < 5:
        return None
    o = p.mean(axis=0)
    s = math.sqrt(np.mean(np.sum((p - o) ** 2, axis=1)))
    if not s > 0:
        return None
    x, y = ((p - o) / s).T
    D1 = np.column_stack((x * x, x * y, y * y))      # column_stack: np.c_ costs ~20 us a call
    D2 = np.column_stack((x, y, np.ones_like(x)))
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
    except np.linalg.LinAlgError:
        return None
    Mm = S1 + S2 @ T
    Mm = np.array([Mm[2] / 2, -Mm[1], Mm[0] / 2])  # inv(C1) @ M for the constraint 4ac - b^2 = 1
    w, V = np.linalg.eig(Mm)
    V = np.real(V)
    cond = 4 * V[0] * V[2] - V[1] ** 2
    idx = np.flatnonzero(cond > 0)
    if len(idx) == 0:
        return None
    a1 = V[:, idx[0]]
    A, B, Cc = a1
    Dd, E, F = T @ a1
    Cn = np.array([[A, B / 2, Dd / 2], [B / 2, Cc, E / 2], [Dd / 2, E / 2, F]])
    # Undo the conditioning: q = (p - o) / s  ->  C_p = N^T C_q N
    N = np.array([[1 / s, 0, -o[0] / s], [0, 1 / s, -o[1] / s], [0, 0, 1]])
    C = N.T @ Cn @ N
    return C / np.linalg.norm(C)


def ellipse_distance(e, pts) -> np.ndarray:
    """Approximate geometric distance (px) of points to an ellipse (Sampson-like, first order)."""
    xc, yc, a, b, th = e
    c, s = math.cos(math.radians(th)), math.sin(math.radians(th))
    ia, ib = 1.0 / a ** 2, 1.0 / b ** 2
    # The conic's quadratic form about the centre, written out (called thousands of times per
    # photo: no 3x3 conic, homogeneous copy or einsum).
    m00, m01, m11 = c * c * ia + s * s * ib, c * s * (ia - ib), s * s * ia + c * c * ib
    p = np.asarray(pts, float).reshape(-1, 2)
    dx, dy = p[:, 0] - xc, p[:, 1] - yc
    g0 = m00 * dx + m01 * dy
    g1 = m01 * dx + m11 * dy
    f = dx * g0 + dy * g1 - 1.0
    return f / np.maximum(2 * np.hypot(g0, g1), 1e-12)


def _rotation_to_z(n) -> np.ndarray:
    """The smallest rotation R with R n = (0, 0, 1)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    s, c = np.linalg.norm(v), float(n @ z)
    if s < 1e-12:
        return np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s ** 2)


def circle_poses(C_img, K) -> list[dict]:
    """The (one or two) plane orientations that make the image conic a circle.

    Returns dicts with ``normal`` (unit, camera frame, pointing away from the camera),
    ``tilt_deg`` (angle to the optical axis), ``R_virtual`` (camera -> virtual camera looking
    along the normal), ``center_virtual`` (u, v) and ``radius_virtual`` rho (normalised virtual
    image; rho = radius / distance), and ``H_circle_from_img``: undistorted px -> circle frame in
    circle radii (centre at the origin, axes those of the virtual view).
    """
    K = np.asarray(K, float)
    Q = K.T @ np.asarray(C_img, float) @ K
    Q = 0.5 * (Q + Q.T)
    lam, V = np.linalg.eigh(Q)
    lam, V = lam[::-1], V[:, ::-1]        # l1 >= l2 >= l3
    if lam[0] - lam[2] <= 0:
        return []
    s1 = math.sqrt(max(0.0, (lam[0] - lam[1]) / (lam[0] - lam[2])))
    s3 = math.sqrt(max(0.0, (lam[1] - lam[2]) / (lam[0] - lam[2])))
    out = []
    normals = [s1 * V[:, 0] + s3 * V[:, 2], -s1 * V[:, 0] + s3 * V[:, 2]]
    if s1 < 1e-9:
        normals = normals[:1]
    Kinv = np.linalg.inv(K)
    for n in normals:
        n = n / np.linalg.norm(n)
        if n[2] < 0:
            n = -n
        R = _rotation_to_z(n)
        Qv = R @ Q @ R.T
        if abs(Qv[0, 0]) < 1e-300:
            continue
        Qv = Qv / Qv[0, 0]
        u, v = -Qv[0, 2], -Qv[1, 2]
        rho2 = u * u + v * v - Qv[2, 2]
        if not rho2 > 0:
            continue
        rho = math.sqrt(rho2)
        S = np.array([[1 / rho, 0, -u / rho], [0, 1 / rho, -v / rho], [0, 0, 1.0]])
        H = S @ R @ Kinv
        out.append({"normal": n, "tilt_deg": math.degrees(math.acos(min(1.0, n[2]))), "R_virtual": R,
                    "center_virtual": (u, v), "radius_virtual": rho, "H_circle_from_img": H / H[2, 2],
                    "circularity": float(abs(Qv[1, 1] - 1) + abs(Qv[0, 1]))})
    return out


# ------------------------------------------------------------------ concentric circles (no camera)
#
# Two concentric circles of radii 1 and rho are diag(1, 1, -1) and diag(1, 1, -rho^2) =
# diag(1, 1, -1) + (1 - rho^2) l l^T with l = (0, 0, 1) the line at infinity. Conics map as
# H^-T C H^-1 and lines as H^-T l, so in a photo every circle concentric with the rim is
# C_rim + beta l l^T with l the plate plane's vanishing line (the pencil's degenerate member,
# the line counted twice), beta = 1 - rho^2 for C_rim scaled to -1 at its centre. The centre's
# image is the pole C_rim^-1 l; l meets C_rim in the imaged circular points (Hartley &
# Zisserman, 2nd ed., 2.7 and 8.6).


def _conditioning(C_rim):
    """T (px -> conditioned: rim ellipse centre at the origin, unit mean semi-axis) and C_rim in
    that frame scaled to -1 at the origin (negative inside the rim); None for no ellipse."""
    e = ellipse_from_conic(C_rim)
    if e is None:
        return None
    s = 0.5 * (e[2] + e[3])
    T = np.array([[1 / s, 0, -e[0] / s], [0, 1 / s, -e[1] / s], [0, 0, 1.0]])
    Ti = np.linalg.inv(T)
    Cq = Ti.T @ np.asarray(C_rim, float) @ Ti
    if not Cq[2, 2] < 0:
        Cq = -Cq
    return T, Cq / -Cq[2, 2]


def vanishing_line_from_concentric(C_rim, circles_pts, iters: int = 8):
    """The plate plane's vanishing line from the rim's conic and points on circles concentric
    with it (list of (N_k, 2) arrays, px; at least one circle of >= 5 points).

    Each circle is {p: p^T C p + beta_k (l^T p)^2 = 0}, i.e. l^T p = s(p) / sqrt(beta_k) with
    s(p) = sqrt(-p^T C p) (C negative inside the rim): linear in l for each circle, the circles
    sharing l and each having its own scale, solved by alternating least squares on conditioned
    points. Returns dict(line (3,) px frame, unit norm, sign: positive over the plate),
    beta (per circle, 1 - rho^2 for a true circle), rms (algebraic residual, conditioned units),
    rms_px (its first-order distance in px), cov_line (3 x 3 covariance of the conditioned line
    from the residuals, independent points assumed), T) or None when the points give none.
    """
    cond = _conditioning(C_rim)
    if cond is None:
        return None
    T, Cq = cond
    P, S, K = [], [], []
    for k, pts in enumerate(circles_pts):
        p = np.asarray(pts, float).reshape(-1, 2)
        if len(p) < 5:
            continue
        ph = np.column_stack((p, np.ones(len(p)))) @ T.T
        v = -np.sum((ph @ Cq) * ph, axis=1)
        keep = v > 0                               # inside the rim
        if keep.sum() < 5:
            continue
        P.append(ph[keep])
        S.append(np.sqrt(v[keep]))
        K.append(np.full(int(keep.sum()), len(K)))
    if not P:
        return None
    P, S, K = np.vstack(P), np.concatenate(S), np.concatenate(K)
    nk = int(K.max()) + 1
    # Start: the line at infinity of a frontal view (every circle's l^T p constant).
    m = np.array([0.0, 0.0, 1.0])
    t = np.array([np.mean(S[K == k]) for k in range(nk)])
    for _ in range(iters):
        A = P * t[K][:, None]
        m, *_ = np.linalg.lstsq(A, S, rcond=None)
        lp = P @ m
        t = np.array([float(lp[K == k] @ S[K == k]) / max(float(lp[K == k] @ lp[K == k]), 1e-300)
                      for k in range(nk)])
        # Fix the split of scale between m and t: t of the first circle = 1 keeps them bounded.
        m, t = m * t[0], t / t[0]
    A = P * t[K][:, None]
    r = A @ m - S
    dof = max(len(S) - 3 - (nk - 1), 1)
    sig2 = float(r @ r) / dof
    try:
        cov_q = sig2 * np.linalg.inv(A.T @ A)
    except np.linalg.LinAlgError:
        return None
    # The residual's first-order distance: over |grad (t m^T p - s(p))|, grad s = -(C p)_xy / s.
    g = t[K][:, None] * m[:2] + (P @ Cq)[:, :2] / np.maximum(S, 1e-9)[:, None]
    rms_px = float(np.sqrt(np.mean((r / np.maximum(np.hypot(*g.T), 1e-9)) ** 2)) / T[0, 0])
    lp = P @ m
    # sqrt(beta_k) l = t_k m with l scaled to 1 at the rim's centre (l_3 = 1, conditioned).
    beta = (t * m[2]) ** 2
    line = T.T @ m                              # lines map as T^T l (px frame)
    nrm = float(np.linalg.norm(line))
    if not np.all(np.isfinite(line)) or nrm == 0:
        return None
    if float(lp.mean()) < 0:
        line = -line
    return {"line": line / nrm, "line_cond": m, "beta": [float(b) for b in beta], "rms": float(np.sqrt(sig2)),
            "rms_px": rms_px, "cov_line": cov_q, "T": T, "n_points": int(len(S)), "n_circles": nk}


def centre_from_line(C_rim, line) -> tuple | None:
    """The image of the circle's centre: the pole C^-1 l of the vanishing line (px), or None."""
    try:
        c = np.linalg.solve(np.asarray(C_rim, float), np.asarray(line, float))
    except np.linalg.LinAlgError:
        return None
    if abs(c[2]) < 1e-12 * np.linalg.norm(c):
        return None
    return float(c[0] / c[2]), float(c[1] / c[2])


def rectify_from_line(C_rim, line) -> np.ndarray | None:
    """px -> circle frame (radii, centre at the origin) from the rim's conic and the vanishing
    line alone (no camera): H_p sends the line to infinity (an affine image of the plate is
    left), then the affine map of the rim's ellipse onto the unit circle. Orientation preserving
    (the frame's rotation is the ellipse's; align it as needed). None when the line cuts the rim."""
    cond = _conditioning(C_rim)
    if cond is None:
        return None
    T, Cq = cond
    lq = np.linalg.inv(T).T @ np.asarray(line, float)        # the line in the conditioned frame
    if abs(lq[2]) < 1e-12:
        return None
    lq = lq / lq[2]
    # The rim's ellipse centre is inside the plate: the line must not meet the rim (real circle
    # points would mean a hyperbola after H_p).
    Hp = np.array([[1.0, 0, 0], [0, 1.0, 0], lq])
    Hpi = np.linalg.inv(Hp)
    e = ellipse_from_conic(Hpi.T @ Cq @ Hpi)
    if e is None:
        return None
    xc, yc, a, b, th = e
    c, s_ = math.cos(math.radians(th)), math.sin(math.radians(th))
    A = np.diag([1.0 / a, 1.0 / b, 1.0]) @ np.array([[c, s_, 0], [-s_, c, 0], [0, 0, 1.0]]) \
        @ np.array([[1, 0, -xc], [0, 1, -yc], [0, 0, 1.0]])
    H = A @ Hp @ T
    return H / H[2, 2]


def circular_points(C_rim, line):
    """The two (complex conjugate) points where the line meets the conic, homogeneous (3,)
    complex vectors; None when they are real (the line cuts the conic)."""
    l = np.asarray(line, float)
    _, _, Vt = np.linalg.svd(l[None, :])
    a, b = Vt[1], Vt[2]                      # two points spanning the line
    C = np.asarray(C_rim, float)
    qa, qab, qb = a @ C @ a, a @ C @ b, b @ C @ b
    disc = qab * qab - qa * qb
    if disc >= 0 or qb == 0:
        return None
    t = (-qab + 1j * math.sqrt(-disc)) / qb
    I = a + t * b
    return I, np.conj(I)


def focal_from_line(C_rim, line, principal_point) -> tuple:
    """(f px, inconsistency) of a pinhole with square pixels and this principal point for which
    the circular points lie on the image of the absolute conic, w = diag(1, 1, f^2) about the
    principal point: x^2 + y^2 + f^2 w^2 = 0 (complex: two equations for f^2, least squares).
    inconsistency = |imaginary part| / |real part| of that equation at the solution (0 for an
    exact view; large when the line is not the plane's). (None, None) when undetermined (the
    circular points real, or at infinity: a frontal view)."""
    pts = circular_points(C_rim, line)
    if pts is None:
        return None, None
    I = pts[0]
    cx, cy = principal_point
    x, y, w = I[0] - cx * I[2], I[1] - cy * I[2], I[2]
    u, v = x * x + y * y, w * w
    if abs(v) < 1e-300:
        return None, None
    f2 = -float(np.real(np.conj(v) * u)) / float(abs(v) ** 2)
    if not f2 > 0:
        return None, None
    res = u + f2 * v
    return math.sqrt(f2), float(abs(res) / max(abs(u), 1e-300))
