"""The Python entry point: ``shellwave.run(scene, **sections)`` and the finished run it returns."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.errors import InputError
from shellwave.driver import dispatch, io


@dataclass(frozen=True)
class Run:
    """A finished (or stopped-and-saved) run: its output folder and what it wrote there."""

    path: Path

    @cached_property
    def summary(self) -> dict:
        """summary.json (of the last resumed part, for a resumed run)."""
        return io.read_summary(self.path)

    def fields(self, name: str = "c") -> tuple[np.ndarray, list[float], list[np.ndarray]]:
        """(node coordinates, output times, values at each time) of one written field (``c``,
        the second chemical field ``v``/``w``, or the displacement ``u``)."""
        index = self.path / "fields.xdmf"
        if not index.is_file():
            raise InputError(f"{index}: no field output (output.xdmf = false?)")
        return io.read_series(index, name)  # a scalar field: one value per node, a vector: one row

    def last(self, name: str = "c") -> np.ndarray:
        """The values of ``name`` at the last output time, one per written node (a vector field:
        one row per node)."""
        return self.fields(name)[2][-1]


def _overrides(sections: dict) -> list[str]:
    """``mesh={"size": 0.3}`` → ``["mesh.size=0.3"]`` (values as TOML, the CLI's --set form)."""
    out = []
    for section, table in sections.items():
        if not isinstance(table, dict):
            raise InputError(f"{section}: pass a dict of keys, e.g. {section}={{'key': value}}")
        for key, value in table.items():
            out.append(f"{section}.{key}={_toml(value)}")
    return out


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def run(scene: str | Path | scenes.Scene | None = None, *, out: str | Path | None = None,
        overwrite: bool = False, comm=MPI.COMM_WORLD, **sections) -> Run:
    """Run a scene and return the finished :class:`Run`.

    ``scene``: a built-in name (``shellwave scenes`` lists them), a TOML file, or a
    :class:`~shellwave.config.scenes.Scene`; None is the default scene. ``sections`` override
    keys by section, e.g. ``run("starfish", mesh={"size": 0.3}, time={"t_end": 0.5})`` (the
    command line's ``--set mesh.size=0.3 --set time.t_end=0.5``). ``out``: the output folder
    (default: a fresh ``results/NAME-NNN``). Collective under MPI."""
    if isinstance(scene, scenes.Scene):
        if sections:
            scene = scenes.from_dict(scenes.apply_overrides(scene.as_dict(), _overrides(sections)))
    else:
        scene = scenes.load(None if scene is None else str(scene), _overrides(sections))
    return Run(Path(dispatch.run(scene, out, overwrite=overwrite, comm=comm)))
