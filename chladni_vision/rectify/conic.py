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
