"""Shape diagnostics of a deformed shell (no forms compiled: all from deformed node positions).

For waves started at a point p₀ of a closed surface the natural frame is the axis through
the centroid and p₀. Nodes are binned by their *reference* polar angle θ about that axis;
per bin we keep the mean deformed distance ρ from the axis and the mean height z along it
(an axisymmetric profile), and the spread of the deformed radial distance |x - centre|
around the axis (the deviation from rotational symmetry). The mean curvature of the
profile surface of revolution follows from the meridian curve (ρ(s), z(s)):

    κ₁ = ρ' z'' - z' ρ'',   κ₂ = z' / ρ   (s the arc length),   H = (κ₁ + κ₂)/2,

radius of mean curvature r_H = 1/H (= R on the undeformed sphere of radius R).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from scipy.signal import savgol_filter


def owned_nodes(V, u=None) -> tuple[np.ndarray, np.ndarray]:
    """Reference and deformed coordinates of the owned nodes of a vector space V."""
    n = V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n]
    x = X if u is None else X + u.x.array.reshape(-1, 3)[:n]
    return X, x


def centroid(x: np.ndarray, comm=MPI.COMM_WORLD) -> np.ndarray:
    s = comm.allreduce(x.sum(axis=0))
    return s / comm.allreduce(len(x))


def _allreduce(a: np.ndarray, op, comm) -> np.ndarray:
    # element-wise (the pickling allreduce would compare whole arrays for MIN/MAX)
    a = np.ascontiguousarray(a, dtype=float).copy()
    comm.Allreduce(MPI.IN_PLACE, a, op=op)
    return a


def box_centre(x: np.ndarray, comm=MPI.COMM_WORLD) -> np.ndarray:
    """Centre of the bounding box (exact only as far as the extreme nodes sit on it)."""
    lo = _allreduce(x.min(axis=0, initial=np.inf), MPI.MIN, comm)
    hi = _allreduce(x.max(axis=0, initial=-np.inf), MPI.MAX, comm)
    return 0.5 * (lo + hi)


def polar_frame(p0: np.ndarray, centre: np.ndarray):
    """Unit axis from the centre to p₀ and two unit vectors orthogonal to it."""
    e = (np.asarray(p0, float) - centre)
    e /= np.linalg.norm(e)
    t = np.array([1.0, 0.0, 0.0]) if abs(e[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e, t)
    e1 /= np.linalg.norm(e1)
    return e, e1, np.cross(e, e1)


def axisymmetric_profile(X: np.ndarray, x: np.ndarray, p0, *, nbins: int, comm=MPI.COMM_WORLD,
                         centre_ref=None) -> dict:
    """Binned meridian profile of the deformed nodes, θ measured on the reference surface.

    ``centre_ref``: the reference surface's centre (the built-in meshes are centred at the
    origin; default: the bounding-box centre of X, which is only as exact as the extreme nodes).

    Returns per bin: θ (bin centre), ρ, z (deformed, in the frame of the deformed centroid
    with the reference axis, about the reference centre moved by the mean displacement, so
    that a rigid translation drops out), r_spread (max over the bin's nodes of | |x - c| - r̄(θ) |, r̄
    the profile interpolated at the node's θ, relative to the reference size), count.
    """
    c_ref = box_centre(X, comm) if centre_ref is None else np.asarray(centre_ref, float)
    e, _, _ = polar_frame(p0, c_ref)
    c_def = c_ref + centroid(x, comm) - centroid(X, comm)  # the mean displacement
    Xr = X - c_ref
    theta = np.arccos(np.clip((Xr @ e) / np.linalg.norm(Xr, axis=1), -1.0, 1.0))
    xr = x - c_def
    z = xr @ e
    rho = np.linalg.norm(xr - np.outer(z, e), axis=1)
    r = np.linalg.norm(xr, axis=1)
    k = np.minimum((theta / np.pi * nbins).astype(int), nbins - 1)
    cnt = comm.allreduce(np.bincount(k, minlength=nbins))
    sums = [comm.allreduce(np.bincount(k, weights=w, minlength=nbins)) for w in (rho, z, r)]
    with np.errstate(invalid="ignore", divide="ignore"):
        rho_m, z_m, r_m = (s / cnt for s in sums)
    centres = (np.arange(nbins) + 0.5) * np.pi / nbins
    ok = cnt > 0
    # deviation of each node from the profile at its own θ (so a steep profile inside a
    # bin does not count as asymmetry), max over the nodes of each bin, relative to ℓ
    dev = np.abs(r - np.interp(theta, centres[ok], r_m[ok]))
    dmax = np.zeros(nbins)
    np.maximum.at(dmax, k, dev)
    dmax = _allreduce(dmax, MPI.MAX, comm)
    ell = comm.allreduce(float(np.max(np.linalg.norm(Xr, axis=1), initial=0.0)), op=MPI.MAX)
    return {"theta": centres, "rho": rho_m, "z": z_m, "r": r_m, "r_spread": dmax / ell, "count": cnt}


# A node farther than this (relative to the reference size) from the profile at its θ: the
# shape is not a surface of revolution any more, and a meridian profile (kymograph) of it is
# a bin average of different meridians. Above what the coupled oocytes reach before they
# refocus or buckle (docs/notes-runs.md, docs/results.md "Coupled runs").
ASYMMETRY_LIMIT = 0.05


def symmetry_lost(profile: dict, limit: float = ASYMMETRY_LIMIT) -> tuple[float, float] | None:
    """(largest r_spread, its bin's θ) of an ``axisymmetric_profile`` when it exceeds ``limit``, else None."""
    spread = np.nan_to_num(profile["r_spread"], nan=0.0)
    k = int(np.argmax(spread))
    return (float(spread[k]), float(profile["theta"][k])) if spread[k] > limit else None


def mean_curvature_radius(rho: np.ndarray, z: np.ndarray, window: int = 7) -> np.ndarray:
    """r_H = 1/H of the surface of revolution through the profile points (ρ_i, z_i), ordered
    from the origin's pole to the opposite one; derivatives by Savitzky–Golay (cubic) in the
    arc length, which smooths the scatter of the binned nodes. Bins without a node (NaN, on a
    mesh coarse for its bin count) are skipped and get the value interpolated from their
    neighbours; NaN everywhere when fewer than 5 bins have nodes."""
    ok = np.isfinite(rho) & np.isfinite(z)
    if not ok.all():
        idx = np.arange(len(rho))
        if ok.sum() < 5:
            return np.full(len(rho), np.nan)
        return np.interp(idx, idx[ok], mean_curvature_radius(rho[ok], z[ok], window))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(rho), np.diff(z)))])
    ds = s[-1] / (len(s) - 1)
    # resample uniformly in s, then differentiate
    su = np.linspace(0.0, s[-1], len(s))
    R, Z = np.interp(su, s, rho), np.interp(su, s, z)
    w = max(5, window | 1)
    w = min(w, len(s) - (1 - len(s) % 2))  # savgol's window fits the profile (odd, >= 5 here)
    R1, Z1 = (savgol_filter(a, w, 3, deriv=1, delta=ds, mode="interp") for a in (R, Z))
    R2, Z2 = (savgol_filter(a, w, 3, deriv=2, delta=ds, mode="interp") for a in (R, Z))
    norm = np.hypot(R1, Z1)
    k1 = (R1 * Z2 - Z1 * R2) / norm**3
    with np.errstate(divide="ignore", invalid="ignore"):
        k2 = -Z1 / (norm * R)   # z decreases from the origin pole: outward normal convention
    near_axis = R < 0.05 * np.max(R)
    k2[near_axis] = -k1[near_axis]  # on the axis the surface of revolution is umbilic (0/0 above)
    H = 0.5 * (-k1 + k2)
    with np.errstate(divide="ignore"):
        rH = np.interp(s, su, 1.0 / H)
    return rH


def polar_radial_displacement(X: np.ndarray, x: np.ndarray, p0, *, centre_ref=None):
    """(θ, φ, u_r) of each node: reference polar and azimuthal angle about the axis through the
    centre and p₀, and the radial displacement with the mean displacement removed (serial)."""
    c_ref = np.zeros(3) if centre_ref is None else np.asarray(centre_ref, float)
    e, e1, e2 = polar_frame(p0, c_ref)
    Xr = X - c_ref
    r0 = np.linalg.norm(Xr, axis=1)
    u = (x - X) - (x - X).mean(axis=0)
    return (np.arccos(np.clip((Xr @ e) / r0, -1.0, 1.0)), np.arctan2(Xr @ e2, Xr @ e1),
            np.einsum("ij,ij->i", u, Xr / r0[:, None]))


def azimuthal_pattern(X: np.ndarray, x: np.ndarray, p0, *, width: float, mmax: int = 12,
                      thetas: np.ndarray | None = None, centre_ref=None) -> list[dict]:
    """Azimuthal Fourier modes of the radial displacement on rings of the reference surface
    about the axis through its centre and p₀ (serial: all nodes on one rank).

    The mean displacement is removed first (a translation along the axis is m = 0, a
    sideways one would read as m = 1). A ring takes the nodes within ``width`` of its
    reference polar angle θ and at most (its node count)/3 modes, so a sparse ring cannot
    alias a short wave into a long one. Returns per ring θ, nodes, |c_0| … |c_M|
    (least-squares amplitudes) and the dominant m ≥ 1."""

    theta, phi, ur = polar_radial_displacement(X, x, p0, centre_ref=centre_ref)
    rings = []
    for th in (np.linspace(0.05, 0.95, 37) * np.pi if thetas is None else thetas):
        sel = np.abs(theta - th) < width
        m = min(mmax, int(sel.sum()) // 3)
        if m < 2:
            continue
        c = angular_modes(phi[sel], ur[sel], m)
        rings.append({"theta": float(th), "nodes": int(sel.sum()), "modes": c,
                      "dominant": int(np.argmax(c[1:]) + 1)})
    return rings


def angular_modes(phi: np.ndarray, values: np.ndarray, mmax: int = 6) -> np.ndarray:
    """|c_m|, m = 0..mmax, of the least-squares fit values ≈ Σ a_m cos mφ + b_m sin mφ."""
    cols = [np.ones_like(phi)]
    for m in range(1, mmax + 1):
        cols += [np.cos(m * phi), np.sin(m * phi)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), values, rcond=None)
    return np.concatenate([[abs(coef[0])], np.hypot(coef[1::2], coef[2::2])])
