"""``shellwave paraview DIR [--png PNG]``: a ParaView pipeline for a run's fields.xdmf.

Writes ``DIR/paraview-pipeline.py``, a pvpython script: the Xdmf3 reader on fields.xdmf, "Warp By
Vector" with u (when the run wrote u), coloured by c, at the last output time, the P2 cells
drawn curved. With a PNG path it renders off-screen and saves the picture. The script runs
where ``pvpython`` is installed (under ``xvfb-run -a`` when there is no display); elsewhere the
command prints how to run it. In the ParaView GUI: ``paraview --script=DIR/paraview-pipeline.py``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from shellwave.errors import InputError, ShellwaveError

SCRIPT = '''\
# The fields of a shellwave run in ParaView (written by `shellwave paraview`):
#   pvpython paraview-pipeline.py [PNG]         (xvfb-run -a pvpython ... without a display)
#   paraview --script=paraview-pipeline.py      (the same pipeline in the GUI)
import os
import sys

from paraview.simple import (ColorBy, GetActiveViewOrCreate, GetAnimationScene, GetColorTransferFunction,
                             Render, SaveScreenshot, Show, WarpByVector, Xdmf3ReaderS)

RUN = {run!r}
PNG = {png!r}
if "__file__" in globals():  # the script beside its run folder's files, wherever that folder moved
    RUN = os.path.dirname(os.path.abspath(__file__))
if len(getattr(sys, "argv", [])) > 1 and sys.argv[1].endswith(".png"):
    PNG = os.path.abspath(sys.argv[1])

fields = Xdmf3ReaderS(registrationName="fields.xdmf", FileName=[os.path.join(RUN, "fields.xdmf")])
fields.UpdatePipelineInformation()
times = list(fields.TimestepValues or [0.0])
scene = GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = times[-1]
fields.UpdatePipeline(times[-1])
names = list(fields.PointData.keys())
shown = fields
if "u" in names:
    shown = WarpByVector(registrationName="Warp By Vector (u)", Input=fields)
    shown.Vectors = ["POINTS", "u"]
    shown.ScaleFactor = 1.0
view = GetActiveViewOrCreate("RenderView")
display = Show(shown, view)
display.NonlinearSubdivisionLevel = 2  # P2 cells (Triangle_6) drawn curved
colour = "c" if "c" in names else (names[0] if names else None)
if colour:
    ColorBy(display, ("POINTS", colour))
    display.RescaleTransferFunctionToDataRange(False, True)
    GetColorTransferFunction(colour).ApplyPreset("Viridis (matplotlib)", True)
    display.SetScalarBarVisibility(view, True)
# from the side, z up (the built-in scenes' waves start at the north pole), a little from above
view.CameraFocalPoint, view.CameraPosition, view.CameraViewUp = [0, 0, 0], [0.3, -3.0, 0.9], [0, 0, 1]
view.OrientationAxesVisibility = 1
view.ResetCamera()
Render(view)
print("fields.xdmf: %d output times (t = %g ... %g), fields %s; shown: t = %g, %s, coloured by %s"
      % (len(times), times[0], times[-1], ", ".join(names), times[-1],
         "warped by u" if shown is not fields else "not warped (no u)", colour))
if PNG:
    SaveScreenshot(PNG, view, ImageResolution=[1200, 900])
    print("picture: " + PNG)
'''


def write_script(run: str | Path, png: str | Path | None = None) -> Path:
    """``run``/paraview-pipeline.py (the pipeline; ``png``: where it saves the picture)."""
    run = Path(run)
    if not (run / "fields.xdmf").is_file():
        raise InputError(f"paraview: '{run}' has no fields.xdmf (not a run folder, or output.xdmf = false)")
    if png is not None:
        png = Path(png).resolve()
        if png.suffix != ".png":
            raise InputError(f"--png: '{png}' must end in .png")
        if not png.parent.is_dir() or not os.access(png.parent, os.W_OK):
            raise InputError(f"--png: cannot write into '{png.parent}' (no such folder, or not writable)")
    path = run / "paraview-pipeline.py"  # not paraview.py: in its folder that shadows the paraview package
    try:
        path.write_text(SCRIPT.format(run=str(run.resolve()), png=str(png) if png else None))
    except OSError as e:
        raise InputError(f"paraview: cannot write '{path}': {e.strerror}") from None
    return path


def pvpython_command() -> list[str] | None:
    """How to start pvpython here (off-screen under xvfb-run when there is no display), or None."""
    pv = shutil.which("pvpython")
    if pv is None:
        return None
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") and shutil.which("xvfb-run"):
        return ["xvfb-run", "-a", pv]
    return [pv]


def pvpython(args: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    """Run pvpython with ``args``. Under ``xvfb-run -a`` a new X server sometimes is not there yet
    when pvpython connects ("bad X server connection"; docs/notes-runs.md): such a start is
    tried again, up to 3 times."""
    cmd = pvpython_command()
    if cmd is None:
        raise ShellwaveError("paraview: pvpython not found")
    for attempt in range(3):
        r = subprocess.run(cmd + args, capture_output=True, text=True, timeout=timeout)
        if r.returncode == 0 or cmd[0] != "xvfb-run" or "bad X server connection" not in r.stderr:
            return r
        time.sleep(1.0 + attempt)
    return r


def run_script(script: Path, timeout: float = 600) -> str:
    """Run ``script`` in pvpython; its output. ShellwaveError (with pvpython's last lines) if it fails."""
    try:
        r = pvpython([str(script)], timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ShellwaveError(f"paraview: pvpython {script} did not finish within {timeout:.0f} s") from None
    if r.returncode != 0:
        tail = " | ".join((r.stderr or r.stdout).strip().splitlines()[-3:])
        raise ShellwaveError(f"paraview: pvpython {script} failed (status {r.returncode}): {tail}")
    return r.stdout


def main(run: str | Path, png: str | Path | None = None) -> str:
    """The ``shellwave paraview`` command: write the script, run it where pvpython exists; what to print."""
    script = write_script(run, png)
    if pvpython_command() is None:
        return (f"wrote {script}; pvpython (ParaView) is not installed here: run it with "
                f"'pvpython {script}' (xvfb-run -a pvpython without a display) or open it in the GUI with "
                f"'paraview --script={script}'")
    out = run_script(script)
    return f"wrote {script}\n" + out.strip()
