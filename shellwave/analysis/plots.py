"""One overview figure of a finished run, drawn from its own output files (serial, no solver).

    shellwave plot results/starfish-001            # -> results/starfish-001/overview.png
    shellwave run --plot                           # run, then draw it (``make demo``)

Panels, each only where the run wrote the file it needs: first arrival of the wave against
the distance from the origin (arrival.h5; measured as the run's initial data was),
max c over time (diagnostics.csv), the kymograph of the mean-curvature radius along the
meridian (kymograph.csv), the volume error and largest displacement (shape.csv), and for a
shell on the ground the distance walked and normal force / weight (locomotion.csv).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shellwave.errors import InputError


def _csv(path: Path) -> tuple[list[str], np.ndarray] | None:
    if not path.is_file():
        return None
    with path.open() as f:
        head = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return (head, data) if data.size else None


def _distance(X: np.ndarray, summary: dict) -> tuple[np.ndarray, str]:
    """Distance of the nodes X from the run's origin on its reference surface, as the run's
    initial data measured it (shellwave.geometry.geodesics: great circle on a sphere, exact geodesic on a
    sharp cube or prism), else the chord."""
    from types import SimpleNamespace

    from shellwave.geometry.geodesics import distance_function, resolve_method
    from shellwave.config.geometry import KINDS

    p0 = np.asarray(summary["chemistry"]["origin"], float)
    mesh = summary.get("mesh", {})
    if mesh.get("kind") in KINDS:  # summary.json's params: the Surface's, defaults filled in
        surface = SimpleNamespace(kind=mesh["kind"], params=mesh.get("params", {}))
        method = resolve_method(surface, "auto")
        if method != "euclidean":
            label = "great-circle" if surface.kind == "sphere" else "geodesic"
            return distance_function(surface, p0, method)(X.T), f"{label} distance from the origin"
    return np.linalg.norm(X - p0, axis=1), "distance from the origin (chord)"


def overview(run: str | Path, png: str | Path | None = None, *, overwrite: bool = False) -> tuple[Path, list[str]]:
    """Draw ``png`` (default RUN/overview.png) from the files of the finished run in ``run``;
    returns its path and the panels drawn."""
    run = Path(run)
    summary_path = run / "summary.json"
    if not summary_path.is_file():
        raise InputError(f"plot: '{run}' is not a finished run (no summary.json)")
    png = Path(png) if png else run / "overview.png"
    if png.suffix != ".png":
        raise InputError(f"--output: '{png}' must end in .png")
    if png.exists() and not overwrite:
        raise InputError(f"--output: '{png}' exists; pass --overwrite to replace it")
    from shellwave.driver.io import read_summary
    summary = read_summary(run)  # a resumed run: its last part's (t_final of the whole run)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shellwave.driver.io import read_series

    panels = []
    if (run / "arrival.h5").is_file():
        X, _, values = read_series(run / "arrival.h5", "arrival_crossing")
        a = values[-1].ravel()
        d, label = _distance(X, summary)
        ok = np.isfinite(a) & (a >= 0)  # never reached: -1
        panels.append(("arrival", (d[ok], a[ok], label)))
    if (diag := _csv(run / "diagnostics.csv")) is not None:
        panels.append(("max_c", diag))
    if (kymo := _csv(run / "kymograph.csv")) is not None and len(kymo[1]) > 1:
        panels.append(("kymograph", kymo))
    if (shape := _csv(run / "shape.csv")) is not None:
        panels.append(("shape", shape))
    if (loco := _csv(run / "locomotion.csv")) is not None:
        panels.append(("walking", loco))
    if (run / "fields.h5").is_file():
        import h5py
        with h5py.File(run / "fields.h5", "r") as f:
            cells = f["Mesh/mesh/topology"][:] if "u" in f.get("Function", {}) else None
        if cells is not None:
            X, times, U = read_series(run / "fields.h5", "u")
            panels.append(("outline", (X, cells, times, U)))

    n = len(panels)
    cols = 2 if n == 4 else min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.8 * cols, 3.8 * rows), squeeze=False)
    for ax, (kind, data) in zip(axes.flat, panels):
        if kind == "arrival":
            d, a, label = data
            ax.plot(d, a, ".", ms=2)
            ax.set(xlabel=label, ylabel="first arrival time (c = threshold)", title="wave front")
        elif kind == "max_c":
            head, v = data
            ax.plot(v[:, 0], v[:, head.index("max_c")])
            ax.set(xlabel="t", ylabel="max c", title="activation")
        elif kind == "kymograph":
            head, v = data
            nb = v.shape[1] - 1
            theta = (np.arange(nb) + 0.5) / nb
            r = v[:, 1:]
            im = ax.pcolormesh(theta, v[:, 0], r, shading="auto", cmap="viridis",
                               vmin=np.nanpercentile(r, 2), vmax=np.nanpercentile(r, 98))
            fig.colorbar(im, ax=ax, label="r_H")
            ax.set(xlabel="reference polar angle θ/π from the origin", ylabel="t",
                   title="radius of mean curvature (kymograph)")
        elif kind == "shape":
            head, v = data
            ax.plot(v[:, 0], v[:, head.index("max_abs_u")], label="max |u|")
            ax.set(xlabel="t", ylabel="max |u|", title="deformation")
            vol = v[:, head.index("volume_rel_error")]
            if np.isfinite(vol).any():
                ax2 = ax.twinx()
                ax2.plot(v[:, 0], vol, "C1", label="V/V̄ − 1")
                ax2.set_ylabel("V/V̄ − 1", color="C1")
        elif kind == "walking":
            head, v = data
            ax.plot(v[:, 0], v[:, head.index("distance")])
            ax.set(xlabel="t", ylabel="distance walked along the wave (ℓ)", title="locomotion")
            ax2 = ax.twinx()
            ax2.plot(v[:, 0], v[:, head.index("normal_force_over_weight")], "C1", lw=0.8)
            ax2.set_ylabel("normal force / weight", color="C1")
        elif kind == "outline":
            _outline(ax, *data, np.asarray(summary["chemistry"]["origin"], float))
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    scene = summary.get("scene", {})
    fig.suptitle(f"{scene.get('name', run.name)}: {summary.get('mesh', {}).get('cells', '?')} cells, "
                 f"t = 0 … {summary.get('t_final', float('nan')):.4g}", fontsize=11)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png, [kind for kind, _ in panels]


def plane_cut(X: np.ndarray, x: np.ndarray, cells: np.ndarray, c: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Segments (k, 2, 3) where the plane through ``c`` with normal ``n`` cuts the reference
    surface (nodes X, triangles ``cells`` of 3 or 6 nodes), placed on the deformed nodes ``x``:
    the material curve the plane cuts out of the reference, as it is deformed."""
    from shellwave.driver.io import linear_triangles
    tri = linear_triangles(cells)
    d = ((X - c) @ n)[tri]
    side = d >= 0.0
    cut = side.any(axis=1) & ~side.all(axis=1)
    tri, d, side = tri[cut], d[cut], side[cut]
    pts = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        crosses = side[:, i] != side[:, j]
        w = np.where(crosses, d[:, i] / np.where(crosses, d[:, i] - d[:, j], 1.0), 0.0)
        pts.append((crosses, x[tri[:, i]] + w[:, None] * (x[tri[:, j]] - x[tri[:, i]])))
    # a cut triangle has exactly two edges whose ends lie on different sides
    mask = np.stack([m for m, _ in pts], axis=1)
    P = np.stack([q for _, q in pts], axis=1)
    return P[mask].reshape(-1, 2, 3)


def _outline(ax, X: np.ndarray, cells: np.ndarray, times: list[float], U: list[np.ndarray], p0: np.ndarray) -> None:
    """Deformed cross-sections in the plane through the centre, the origin and the z axis (x if
    the origin is on it), at up to 5 output times (``plane_cut``)."""
    from matplotlib.collections import LineCollection

    c = 0.5 * (X.min(axis=0) + X.max(axis=0))
    e1 = p0 - c
    e1 /= np.linalg.norm(e1)
    up = np.array([0.0, 0.0, 1.0]) if abs(e1[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e2 = up - (up @ e1) * e1
    e2 /= np.linalg.norm(e2)
    n = np.cross(e1, e2)
    for k, i in enumerate(np.unique(np.linspace(0, len(times) - 1, min(5, len(times))).astype(int))):
        seg = plane_cut(X, X + U[i], cells, c, n) - c
        ax.add_collection(LineCollection(np.stack([seg @ e1, seg @ e2], axis=-1), colors=f"C{k}", lw=1))
        ax.plot([], [], f"C{k}", lw=1, label=f"t={times[i]:.3g}")
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set(xlabel="towards the origin", ylabel="", title="deformed cross-section")
    ax.legend(fontsize=7, loc="center")  # inside the section: the outlines run round it
