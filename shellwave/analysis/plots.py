"""One overview figure of a finished run, drawn from its own output files (serial, no solver).

    shellwave plot results/starfish-001            # -> results/starfish-001/overview.png
    shellwave run --plot                           # run, then draw it (``make demo``)

Panels, each only where the run wrote the file it needs, lengths in the scene's ℓ (sphere R,
cube L, prism edge a) and times in ℓ/γ (t/T on the ground where a period is resolved): first
arrival of the wave against the distance from the origin (arrival.xdmf; measured as the run's
initial data was) with the Eikonal line t = (d − d₀)/γ (FHN: the front speed γ(1 − 2ν)/√2),
max c over time (diagnostics.csv), the kymograph of the mean-curvature radius along the meridian
in the run's own bins (kymograph.csv; not on the ground), the volume error and largest
displacement (shape.csv), for a shell on the ground the distance walked, N/W and the
penetration/h (locomotion.csv), and deformed cross-sections. Beside it ``snapshots.png``: the
deformed shell coloured by c at 4 output times (fields.xdmf). A pulse or period the run does not
resolve (``resolution_warnings``) is named in the title, logged and returned.
"""

from __future__ import annotations

import os
from pathlib import Path

import logging
import numpy as np

from shellwave.errors import InputError

log = logging.getLogger(__name__)


def _csv(path: Path) -> tuple[list[str], np.ndarray] | None:
    if not path.is_file():
        return None
    try:
        with path.open() as f:
            head = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise InputError(f"plot: cannot read '{path}' ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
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


class Overview(tuple):
    """``(png, panels)`` of :func:`overview`, with ``.snapshots`` (the 3-D snapshot figure's
    path, or None) and ``.warnings`` (what the run did not resolve, also in the figure's title)."""
    snapshots: Path | None
    warnings: list[str]


def scales(summary: dict) -> dict:
    """The run's units: its length ℓ (sphere R, cube L, prism edge a: the scene's ``length``),
    the time unit ℓ/γ, and the front speed the Eikonal line uses (telegraph: γ; FHN: the
    bistable front's γ(1 − 2ν)/√2 at w = 0)."""
    mesh = summary.get("mesh", {})
    params = {**summary.get("scene", {}).get("mesh", {}), **mesh.get("params", {})}
    ell, name = 1.0, "ℓ"
    for key in ("R", "L", "a"):
        if params.get(key):
            ell, name = float(params[key]), key
            break
    ch = summary.get("scene", {}).get("chemistry", {})
    gamma = float(ch.get("gamma") or 1.0)
    if ch.get("model") == "fhn":
        speed, speed_label = gamma * (1 - 2 * float(ch.get("nu", 0.0))) / np.sqrt(2), "v = γ(1−2ν)/√2"
    else:
        speed, speed_label = gamma, "γ"
    return {"ell": ell, "name": name, "gamma": gamma, "tau": ell / gamma, "tname": f"{name}/γ",
            "speed": speed, "speed_label": speed_label}


def resolution_warnings(run: Path, summary: dict) -> list[str]:
    """What the run's mesh and time step do not resolve: fewer than diagnostics.MIN_CELLS cells (mesh h_max)
    across the pulse (telegraph: the initial Gaussian's full width at half maximum 2.355 σ) or
    the front (FHN: its 10–90 % width 2 ln 9 √2 γ of the bistable front), and for a walking run
    firings fewer than locomotion.MIN_STEPS time steps apart (locomotion.firing_warnings)."""
    from shellwave.driver.diagnostics import pulse_resolution
    ch = summary.get("scene", {}).get("chemistry", {})
    h = summary.get("mesh", {}).get("h_max")
    out = pulse_resolution(ch, h) if h and ch else []
    if summary.get("locomotion") and (run / "locomotion.csv").is_file():
        from shellwave.driver.locomotion import run_firing_warnings
        out += run_firing_warnings(run, summary)
    return out


def _snapshot_path(png: Path) -> Path:
    return png.with_name("snapshots.png" if png.name == "overview.png" else f"{png.stem}-snapshots.png")


def overview(run: str | Path, png: str | Path | None = None, *, overwrite: bool = False,
             snapshots: bool = True) -> Overview:
    """Draw ``png`` (default RUN/overview.png) from the files of the finished run in ``run``, and
    (``snapshots``, when fields.xdmf holds c) the 3-D views of the shell coloured by c beside it
    (snapshots.png, or PNG-snapshots.png); returns ``(png, panels)`` with ``.snapshots`` and
    ``.warnings`` (:class:`Overview`). A resumed run: the csv files and fields.xdmf hold the whole
    run, the summary is its last part's."""
    run = Path(run)
    summary_path = run / "summary.json"
    if not summary_path.is_file():
        raise InputError(f"plot: '{run}' is not a finished run (no summary.json)")
    png = Path(png) if png else run / "overview.png"
    if png.suffix != ".png":
        raise InputError(f"--output: '{png}' must end in .png")
    snap = _snapshot_path(png)
    for p in (png, snap) if snapshots else (png,):
        if p.exists() and not overwrite:
            raise InputError(f"--output: '{p}' exists; pass --overwrite to replace it")
    if not png.parent.is_dir() or not os.access(png.parent, os.W_OK):
        raise InputError(f"--output: cannot write into '{png.parent}' (no such folder, or not writable)")
    from shellwave.driver.io import read_summary
    summary = read_summary(run)  # a resumed run: its last part's (t_final of the whole run)
    sc = scales(summary)
    ell, L, tau, TL = sc["ell"], sc["name"], sc["tau"], sc["tname"]
    walking = bool(summary.get("locomotion"))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shellwave.driver.io import field_names, read_mesh, read_series, read_static

    warnings = resolution_warnings(run, summary)
    panels = []
    if (run / "arrival.xdmf").is_file():
        X, a = read_static(run / "arrival.xdmf", "arrival_crossing")
        d, label = _distance(X, summary)
        ok = np.isfinite(a) & (a >= 0)  # never reached: NaN (-1 in runs written before NaN)
        panels.append(("arrival", (d[ok], a[ok], label)))
    if (diag := _csv(run / "diagnostics.csv")) is not None:
        panels.append(("max_c", diag))
    if not walking and (kymo := _csv(run / "kymograph.csv")) is not None and len(kymo[1]) > 1:
        panels.append(("kymograph", kymo))  # on the ground the meridian's curvature is the contact's
    if (shape := _csv(run / "shape.csv")) is not None:
        panels.append(("shape", shape))
    loco = _csv(run / "locomotion.csv") if walking else None
    if loco is not None:
        panels += [("walking", loco), ("contact", loco)]
    fields = run / "fields.xdmf"
    names = field_names(fields) if fields.is_file() else []
    if "u" in names:
        X, times, U = read_series(fields, "u")
        panels.append(("outline", (X, read_mesh(fields)[1], times, U)))

    # walking runs: t in units of the measured period T where it is resolved (Fig. 3a)
    T = (summary.get("locomotion") or {}).get("period")
    period_ok = walking and T and not any(w.startswith("period") for w in warnings)
    tunit, tlabel = (T, "t / T") if period_ok else (tau, f"t / ({TL})")

    n = len(panels)
    cols = 2 if n == 4 else min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.8 * cols, 3.8 * rows), squeeze=False)
    for ax, (kind, data) in zip(axes.flat, panels):
        if kind == "arrival":
            d, a, label = data
            ax.plot(d / ell, a / tau, ".", ms=2, label="first arrival (c = threshold)")
            if len(d):
                # the Eikonal front t = (d − d₀)/speed, d₀ the initial data's threshold radius
                # (the farthest node above the threshold at t = 0)
                d0 = float(d[a <= 0].max()) if (a <= 0).any() else 0.0
                dd = np.linspace(d0, d.max(), 50)
                ax.plot(dd / ell, (dd - d0) / sc["speed"] / tau, "k--", lw=1,
                        label=f"Eikonal t = (d − d₀)/{sc['speed_label']}, d₀ = {d0 / ell:.2g} {L}")
                ax.legend(fontsize=7)
            ax.set(xlabel=f"{label} / {L}", ylabel=f"first arrival t / ({TL})", title="wave front")
        elif kind == "max_c":
            head, v = data
            ax.plot(v[:, 0] / tunit, v[:, head.index("max_c")])
            ax.set(xlabel=tlabel, ylabel="max c", title="activation")
        elif kind == "kymograph":
            head, v = data
            nb = v.shape[1] - 1  # the run's bins: max(16, π ℓ / mesh.size)
            theta = (np.arange(nb) + 0.5) / nb
            r = v[:, 1:] / ell
            im = ax.pcolormesh(theta, v[:, 0] / tau, r, shading="nearest", cmap="viridis",
                               vmin=np.nanpercentile(r, 2), vmax=np.nanpercentile(r, 98))
            fig.colorbar(im, ax=ax, label=f"radius of mean curvature r_H / {L}")
            ax.set(xlabel="reference polar angle θ/π from the origin", ylabel=f"t / ({TL})",
                   title=f"kymograph ({nb} bins)")
        elif kind == "shape":
            head, v = data
            ax.plot(v[:, 0] / tunit, v[:, head.index("max_abs_u")] / ell, label="max |u|")
            ax.set(xlabel=tlabel, ylabel=f"max |u| / {L}", title="deformation")
            vol = v[:, head.index("volume_rel_error")]
            if np.isfinite(vol).any():
                ax2 = ax.twinx()
                ax2.plot(v[:, 0] / tunit, vol, "C1", label="V/V̄ − 1")
                ax2.set_ylabel("V/V̄ − 1", color="C1")
        elif kind == "walking":
            head, v = data
            ax.plot(v[:, 0] / tunit, v[:, head.index("distance")])  # locomotion.csv: already over ℓ
            ax.set(xlabel=tlabel, ylabel=f"distance walked along the wave / {L}",
                   title="locomotion" + (f" (T = {T:.4g})" if period_ok else " (no resolved period)"))
        elif kind == "contact":
            head, v = data
            ax.plot(v[:, 0] / tunit, v[:, head.index("normal_force_over_weight")], lw=0.8)
            ax.set(xlabel=tlabel, ylabel="normal force / weight N/W", title="ground contact")
            h = summary.get("scene", {}).get("shell", {}).get("h")
            if h:
                ax2 = ax.twinx()
                ax2.plot(v[:, 0] / tunit, v[:, head.index("max_penetration")] / h, "C1", lw=0.8)
                ax2.set_ylabel("max penetration / h", color="C1")
        elif kind == "outline":
            _outline(ax, *data, np.asarray(summary["chemistry"]["origin"], float), ell, L, tau, TL)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    title = _title(run, summary, sc)
    if warnings:
        title += "\nWARNING: " + "; ".join(w.split(":")[0] for w in warnings) + " (see the log)"
    fig.suptitle(title, fontsize=11, color="C3" if warnings else "k")
    fig.tight_layout()
    try:
        fig.savefig(png, dpi=120)
    except OSError as e:
        raise InputError(f"--output: cannot write '{png}': {e.strerror or e}") from None
    finally:
        plt.close(fig)
    made = None
    if snapshots and "c" in names:
        made = snapshot_figure(run, snap, summary, title)
    for w in warnings:
        log.warning("warning: %s: %s", run, w)
    result = Overview((png, [kind for kind, _ in panels]))
    result.snapshots, result.warnings = made, warnings
    return result


def _title(run: Path, summary: dict, sc: dict) -> str:
    scene = summary.get("scene", {})
    resumed = f", resumed at step {summary['resumed_from_step']}" if summary.get("resumed_from_step") else ""
    return (f"{scene.get('name', run.name)}: {summary.get('mesh', {}).get('cells', '?')} cells, "
            f"t = 0 … {summary.get('t_final', float('nan')) / sc['tau']:.3g} {sc['tname']}{resumed}")


def snapshot_figure(run: Path, png: Path, summary: dict, title: str = "", count: int = 4) -> Path | None:
    """The deformed shell (X + u; the reference where no u was written) coloured by c at
    ``count`` output times spread over the run (Fig. 1a,b), equal aspect, one colour bar."""
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from shellwave.driver.io import field_names, linear_triangles, read_mesh, read_series

    fields = run / "fields.xdmf"
    X, times, C = read_series(fields, "c")
    cells = read_mesh(fields)[1]
    if len(C[0]) != len(X):
        return None  # c not on the mesh's nodes
    U = read_series(fields, "u")[2] if "u" in field_names(fields) else None
    tri = linear_triangles(cells) if len(cells) * 4 <= 60_000 else cells[:, :3]  # split P2 cells when cheap
    sc = scales(summary)
    ell, tau = sc["ell"], sc["tau"]
    pick = np.unique(np.linspace(0, len(times) - 1, min(count, len(times))).round().astype(int))
    cmin = min(float(C[i].min()) for i in pick)
    cmax = max(float(C[i].max()) for i in pick)
    norm = colors.Normalize(vmin=min(cmin, 0.0), vmax=max(cmax, 1e-12))
    cmap = plt.get_cmap("inferno")
    pts = [(X + (U[i] if U is not None else 0.0)) / ell for i in pick]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max() * 1.02
    fig = plt.figure(figsize=(3.6 * len(pick) + 1.0, 4.2))
    for k, (i, x) in enumerate(zip(pick, pts)):
        ax = fig.add_subplot(1, len(pick), k + 1, projection="3d")
        face = C[i][tri].mean(axis=1)
        fc = cmap(norm(face))
        poly = Poly3DCollection(x[tri], facecolors=fc, edgecolors=fc, linewidths=0.2,
                                shade=True, lightsource=colors.LightSource(azdeg=315, altdeg=45))
        ax.add_collection3d(poly)
        ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
               zlim=(mid[2] - half, mid[2] + half))
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=15, azim=-60)
        ax.set_axis_off()  # equal axes, the box's side in the suptitle
        ax.set_title(f"t = {times[i] / tau:.3g} {sc['tname']}", fontsize=10)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=fig.axes, shrink=0.7, pad=0.02, label="c")
    what = "deformed shell (displacement not exaggerated)" if U is not None else "surface"
    fig.suptitle((title + "\n" if title else "") + f"{what} coloured by c; equal axes, box side "
                 f"{2 * half:.3g} {sc['name']}, seen from azimuth −60°, elevation 15°", fontsize=10)
    try:
        fig.savefig(png, dpi=110, bbox_inches="tight")
    except OSError as e:
        raise InputError(f"--output: cannot write '{png}': {e.strerror or e}") from None
    finally:
        plt.close(fig)
    return png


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


def _outline(ax, X: np.ndarray, cells: np.ndarray, times: list[float], U: list[np.ndarray], p0: np.ndarray,
             ell: float = 1.0, L: str = "ℓ", tau: float = 1.0, TL: str = "ℓ/γ") -> None:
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
        seg = (plane_cut(X, X + U[i], cells, c, n) - c) / ell
        ax.add_collection(LineCollection(np.stack([seg @ e1, seg @ e2], axis=-1), colors=f"C{k}", lw=1))
        ax.plot([], [], f"C{k}", lw=1, label=f"t = {times[i] / tau:.3g} {TL}")
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set(xlabel=f"towards the origin / {L}", ylabel=f"/ {L}", title="deformed cross-section")
    ax.legend(fontsize=7, loc="center")  # inside the section: the outlines run round it
