"""Shared by the work–precision benchmarks (coupled_precision.py, walking_precision.py): the
arrival times of a run and the plot of error against wall time."""

from pathlib import Path

import numpy as np


def arrival(out: Path) -> np.ndarray:
    """The peak's arrival time at every node (serial runs on one mesh: the same node order)."""
    import h5py
    with h5py.File(Path(out) / "arrival.h5") as f:
        return f["arrival_peak"][...].ravel()


def plot(rows: list[dict], path, title: str, panels: list[tuple[str, str]]) -> None:
    """One panel per (row key, axis label): the error against the loop's wall time, one line per
    chemistry dt through its shell_every (k)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4.2), layout="constrained")
    for ax, (key, label) in zip(np.atleast_1d(axes), panels):
        for dt in sorted({r["dt"] for r in rows}):
            rr = sorted((r for r in rows if r["dt"] == dt), key=lambda r: r["shell_every"])
            y = [max(r[key], 1e-12) for r in rr]  # (an error of exactly 0 on a log axis)
            line, = ax.loglog([r["loop_s"] for r in rr], y, "o-", label=f"Δt = {dt:g}")
            for r, yy in zip(rr, y):
                ax.annotate(f"k={r['shell_every']}", (r["loop_s"], yy), textcoords="offset points",
                            xytext=(4, 4), fontsize=8, color=line.get_color())
        ax.set_xlabel("wall time of the coupled loop (s)")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(title="chemistry step Δt; k: the shell\nsolved every k steps", fontsize=8,
                                  title_fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=150)
