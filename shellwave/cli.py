"""The ``shellwave`` command line.

    shellwave run [SCENE|FILE] [--set section.key=value ...] [--out DIR] [-- PETSc options]
    shellwave run --resume DIR [--set time.t_end=T]   (continue, or extend a finished run)
    shellwave scenes [--show NAME] [--doc]
    shellwave plot DIR [-o PNG] [--overwrite]        (overview figure of a finished run)
    shellwave paraview DIR [--png PNG]              (DIR/paraview-pipeline.py; runs it in pvpython)
    shellwave mesh KIND --size H [--order 2] [--R ...] -o meshes/NAME.msh
    shellwave verify [CASE ...] [--list] [--level test|full] [--json FILE] [--report DIR]

Under MPI: ``mpiexec -n 2 shellwave run``. Input errors print one line naming the key and
exit with status 2; solver failures print PETSc's reason and exit with status 3.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import textwrap


def _split_petsc(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    """Everything after ``--`` is PETSc options: ``-key value`` or a bare ``-flag``."""
    if "--" not in argv:
        return argv, {}
    i = argv.index("--")
    own, rest = argv[:i], argv[i + 1:]
    opts: dict[str, str] = {}
    key = None
    for tok in rest:
        if re.match(r"^-[A-Za-z_]", tok):
            key = tok[1:]
            opts[key] = ""
        elif key is not None and opts[key] == "":
            opts[key] = tok
        else:
            raise _ArgumentError(f"PETSc option value {tok!r} after -- has no -key before it "
                                 "(PETSc options are -key value or -flag)")
    return own, opts


class _ArgumentError(Exception):
    """A malformed command line found before argparse (exit status 2, like argparse's)."""


def one_line(message: str) -> str:
    """An error message as one line: a newline or other control character a user typed (in a
    --set value, a file name) is shown escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(message))


def _levels(default) -> argparse.ArgumentParser:
    """-q/-v, before the subcommand (``default`` False) and after it (SUPPRESS: not given there
    keeps what was given before)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("-q", "--quiet", action="store_true", default=default, help="only warnings and errors")
    p.add_argument("-v", "--verbose", action="store_true", default=default,
                   help="also solver debug lines (fallbacks between solver attempts, relaxation steps)")
    return p


def _run_epilog() -> str:
    try:
        from shellwave.config import scenes
        names = ", ".join(scenes.BUILTIN)
        default = scenes.DEFAULT_SCENE
    except Exception:  # the help must show even if the catalogue cannot be read
        names, default = "(shellwave scenes)", "starfish"
    names = textwrap.fill(f"built-in scenes (shellwave scenes; shellwave scenes --show NAME prints one): {names}. "
                          f"Default: {default}.", 100)
    return f"""\
{names}
Every key with its unit, default and range: docs/scenes.md (shellwave scenes --doc).

examples:
  shellwave run                                    the default scene; prints its output folder
  shellwave run -v cube-vertex --set mesh.size=0.05 --set time.crossings=0.5
  shellwave run my.toml --out results/mine --plot  a scene file (shellwave scenes --show starfish > my.toml)
  shellwave run --resume results/starfish-001 --set time.t_end=3000
  mpiexec -n 2 .venv/bin/shellwave run walking-sphere
  shellwave run telegraph-sphere -- -chem_ts_type bdf -chem_ts_bdf_order 2

PETSc options: everything after -- goes to PETSc's options database; the chemistry's TS, SNES, KSP
and PC have the prefix chem_, the shell's SNES shell_ (-- -shell_snes_monitor). A scene's [petsc]
table sets defaults the command line overrides; an option no solver used is named in a warning.
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="shellwave", description="Chemical waves on active deformable shells.",
                                parents=[_levels(False)])
    sub = p.add_subparsers(dest="command", required=True)
    after = [_levels(argparse.SUPPRESS)]

    r = sub.add_parser("run", help="run a scene (default: the built-in default scene)", parents=after,
                       description="Run a scene: a built-in name or a TOML file, with --set overrides.",
                       epilog=_run_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter,
                       usage="shellwave run [-h] [-q] [-v] [SCENE|FILE.toml] [--set SECTION.KEY=VALUE ...] "
                             "[--out DIR] [--overwrite] [--resume DIR] [--plot] [-- PETSc options]")
    r.add_argument("scene", nargs="?", default=None, help="built-in scene name or TOML file")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="change one key for this run (a TOML value; repeatable), e.g. --set time.dt=0.02")
    r.add_argument("--out", default=None, metavar="DIR", help="output folder (default: results/<scene>-NNN)")
    r.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out folder")
    r.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its last checkpoint (on any number of ranks)")
    r.add_argument("--plot", action="store_true", help="draw DIR/overview.png when the run has finished")

    pl = sub.add_parser("plot", help="draw the overview figure of a finished run", parents=after)
    pl.add_argument("run", help="a run folder (with summary.json)")
    pl.add_argument("-o", "--output", default=None, help="PNG path (default: RUN/overview.png)")
    pl.add_argument("--overwrite", action="store_true")

    pv = sub.add_parser("paraview", help="write RUN/paraview-pipeline.py (warp by u, colour by c); run it in pvpython",
                        parents=after)
    pv.add_argument("run", help="a run folder (with fields.xdmf)")
    pv.add_argument("--png", default=None, help="render off-screen to this PNG")

    s = sub.add_parser("scenes", help="list the built-in scenes (the files of scenes/)", parents=after)
    s.add_argument("--show", default=None, metavar="NAME", help="print the scene file of NAME (a start for your own)")
    s.add_argument("--doc", action="store_true", help="print the reference of every scene key (docs/scenes.md)")

    m = sub.add_parser("mesh", help="write a gmsh surface mesh file", parents=after)
    m.add_argument("kind")
    m.add_argument("--size", type=float, required=True, help="target element size")
    m.add_argument("--order", type=int, default=2, help="geometry order (1 or 2)")
    for key in ("R", "L", "a", "b", "c", "length", "rounding", "angle", "hole", "Ri", "Ro"):
        m.add_argument(f"--{key}", type=float, default=None)
    m.add_argument("--quarter", type=int, choices=(0, 1), default=None)
    m.add_argument("-o", "--output", required=True, help="output .msh path (a .json sidecar is written beside it)")
    m.add_argument("--overwrite", action="store_true")

    v = sub.add_parser("verify", help="run verification cases against exact/reference solutions", parents=after)
    v.add_argument("cases", nargs="*", help="case names (default: all)")
    v.add_argument("--list", action="store_true", help="list the cases and exit")
    v.add_argument("--level", choices=("test", "full"), default="full")
    v.add_argument("--json", default=None, help="write per-case results to this JSON file")
    v.add_argument("--report", default=None, metavar="DIR",
                   help="run the work–precision sweeps and write CSV, PNG and a markdown table to DIR")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        own, petsc_opts = _split_petsc(argv)
    except _ArgumentError as e:
        print(f"shellwave: error: {one_line(e)}", file=sys.stderr)
        return 2
    args = _parser().parse_args(own)

    import shellwave  # noqa: F401  (MPI before PETSc)
    from mpi4py import MPI
    from petsc4py import PETSc

    from shellwave.errors import InputError, Interrupted, ShellwaveError, SolverError

    comm = MPI.COMM_WORLD
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level if comm.rank == 0 else logging.WARNING, format="%(message)s", stream=sys.stdout)
    opts = PETSc.Options()
    for k, val in petsc_opts.items():
        opts[k] = val
    try:
        if args.command == "run":
            from shellwave.config import scenes
            from shellwave.driver import dispatch
            scene = None
            refused = False
            try:
                if args.resume:
                    if args.scene or args.out:
                        raise InputError("--resume: give only the run folder (the scene is stored in its checkpoint)")
                    out = dispatch.run(None, resume=args.resume, comm=comm, extend=args.overrides or None)
                else:
                    scene = scenes.load(args.scene, args.overrides)
                    out = dispatch.run(scene, args.out, overwrite=args.overwrite, comm=comm)
            except InputError:
                refused = True  # no solver ran: "not used" would be noise next to the one-line error
                raise
            finally:
                if not refused:
                    _warn_unused(petsc_opts, comm, scene.petsc if scene is not None else {})
            if comm.rank == 0:
                print(f"output: {out}")
            if args.plot:
                # the run replaced (--overwrite) or extended (--resume) what an earlier figure showed
                _plot(out, None, overwrite=args.overwrite or bool(args.resume), comm=comm)
        elif args.command == "plot":
            _plot(args.run, args.output, overwrite=args.overwrite, comm=comm)
        elif args.command == "paraview":
            from shellwave.analysis import paraview
            if comm.rank == 0:
                print(paraview.main(args.run, args.png))
        elif args.command == "scenes":
            from shellwave.config import scenes
            if args.doc:
                from shellwave.config import reference
                if comm.rank == 0:
                    sys.stdout.write(reference.markdown())
            elif args.show is not None:
                text = scenes.BUILTIN.path(args.show).read_text(encoding="utf-8")
                if comm.rank == 0:
                    print(text, end="")
            elif comm.rank == 0:
                for name, data in scenes.BUILTIN.items():
                    mark = " (default)" if name == scenes.DEFAULT_SCENE else ""
                    print(f"{name}{mark}: {data['description']}")
        elif args.command == "mesh":
            _mesh(args, comm)
        elif args.command == "verify":
            from shellwave.verify import runner
            return runner.main(args, comm)
    except InputError as e:
        if comm.rank == 0:
            from shellwave.driver import io
            io.remove_empty_created()
            print(f"shellwave: error: {one_line(e)}", file=sys.stderr)
        return 2
    except SolverError as e:
        if comm.rank == 0:
            print(f"shellwave: solver failed: {one_line(e)}", file=sys.stderr)
        return 3
    except Interrupted as e:
        if comm.rank == 0:
            print(f"shellwave: {one_line(e)}", file=sys.stderr)
        return 130
    except ShellwaveError as e:
        if comm.rank == 0:
            print(f"shellwave: error: {one_line(e)}", file=sys.stderr)
        return 1
    # a second Ctrl-C / SIGTERM: abort now, without a checkpoint (inside a Python callback of a
    # PETSc solve the KeyboardInterrupt arrives as the cause of a PETSc.Error)
    except (KeyboardInterrupt, PETSc.Error) as e:
        if not _interrupted(e):
            raise
        print("shellwave: aborted (second interrupt); the last checkpoint, if any, is kept", file=sys.stderr)
        return 130
    return 0


def _interrupted(e: BaseException) -> bool:
    while e is not None:
        if isinstance(e, KeyboardInterrupt):
            return True
        e = e.__cause__ or e.__context__
    return False


def _warn_unused(petsc_opts: dict[str, str], comm, scene_opts: dict | None = None) -> None:
    """PETSc ignores an option no solver asks for (a typo: -shell_snes_rtoll): say so, for the
    command line's and for the scene's [petsc] keys (those are in the database only while a
    solver is set up or solves: timestepping.scoped_options records what was read)."""
    from petsc4py import PETSc

    from shellwave.solvers.petsc import USED_OPTIONS

    opts = PETSc.Options()
    unused = [k for k in petsc_opts if not opts.used(k)]
    if unused and comm.rank == 0:
        print(f"shellwave: warning: PETSc option(s) {' '.join('-' + k for k in unused)} not used by any solver "
              "(misspelt, or for a solver this scene does not build; prefixes: chem_, shell_)", file=sys.stderr)
    unused = [k for k in scene_opts or {} if k not in USED_OPTIONS and k not in petsc_opts]
    if unused and comm.rank == 0:
        print(f"shellwave: warning: the scene's [petsc] option(s) {', '.join(unused)} not used by any solver "
              "(misspelt, or for a solver this scene does not build)", file=sys.stderr)


def _plot(run, png, *, overwrite: bool, comm) -> None:
    """Rank 0 draws; an input error there reaches every rank (all exit with status 2)."""
    from shellwave.errors import InputError, ShellwaveError

    err = path = snapshots = None
    if comm.rank == 0:
        from shellwave.analysis import plots
        try:
            drawn = plots.overview(run, png, overwrite=overwrite)
            path, snapshots = drawn[0], drawn.snapshots
        except ShellwaveError as e:  # unreadable files, an unwritable figure: one line, status 2
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    if comm.rank == 0:
        print(f"figure: {path}" + (f" and {snapshots}" if snapshots else ""))


def _mesh(args, comm) -> None:
    import os
    from pathlib import Path

    from shellwave.geometry import meshes
    from shellwave.errors import InputError, ShellwaveError

    out = Path(args.output)
    if out.suffix != ".msh":
        raise InputError(f"--output: '{out}' must end in .msh")
    if out.exists() and not args.overwrite:
        raise InputError(f"--output: '{out}' exists; pass --overwrite to replace it")
    if not out.parent.is_dir() or not os.access(out.parent, os.W_OK):
        raise InputError(f"--output: cannot write into '{out.parent}' (no such folder, or not writable)")
    from shellwave.config.scenes import GEOMETRY_KEYS

    geometry = {k: getattr(args, k) for k in GEOMETRY_KEYS if getattr(args, k) is not None}
    try:
        path = meshes.write_msh(args.kind, out, size=args.size, order=args.order, comm=comm, **geometry)
    except ValueError as e:
        raise InputError(f"mesh: {e}") from None
    except RuntimeError as e:  # gmsh could not mesh or write it (e.g. --output under /proc)
        raise ShellwaveError(f"mesh: {e}") from None
    surf = meshes.read_msh(path, comm)
    cells = surf.mesh.topology.index_map(2).size_global
    if comm.rank == 0:
        print(f"wrote {path} ({args.kind}, {cells} triangles, order {args.order})")


if __name__ == "__main__":
    sys.exit(main())
