"""``shellwave verify``: run cases, print a table, write JSON and the work–precision report."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from shellwave.errors import InputError
from shellwave.verify import REGISTRY, load_all
from shellwave.verify.report import write_report


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def main(args, comm) -> int:
    cases = load_all()
    if args.list:
        if comm.rank == 0:
            for c in cases.values():
                print(f"{c.name:28s} {c.description}" + ("  [sweep]" if c.sweep else ""))
        return 0
    names = args.cases or list(cases)
    for n in names:
        if n not in cases:
            raise InputError(f"verify: unknown case '{n}'; see shellwave verify --list")
    # the outputs' folders first: a sweep takes minutes, and its results must have somewhere to go
    _writable(Path(args.report) if args.report else None, Path(args.json).parent if args.json else None, comm=comm)
    if args.report:
        out = Path(args.report)
        swept = [n for n in names if cases[n].sweep]
        if not swept:
            raise InputError("verify --report: none of the selected cases has a refinement sweep")
        samples = {}
        for n in swept:
            if comm.rank == 0:
                print(f"sweep {n} ...", flush=True)
            samples[n] = cases[n].sweep(args.level)
        if comm.rank == 0:
            write_report(out, samples)
            print(f"report: {out}/report.md")
        return 0
    results = []
    if comm.rank == 0:
        print(f"{'case':28s} {'error':>10s} {'tol':>10s} {'order':>7s} {'expect':>7s} {'wall[s]':>8s}  result")
    for n in names:
        r = cases[n].run(args.level)
        results.append(r)
        if comm.rank == 0:
            print(f"{r.name:28s} {_fmt(r.error):>10s} {_fmt(r.tolerance):>10s} {_fmt(r.order):>7s} "
                  f"{_fmt(r.expected_order):>7s} {r.wall:8.2f}  {'PASS' if r.passed else 'FAIL'}", flush=True)
    if args.json and comm.rank == 0:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({"level": args.level, "ranks": comm.size,
                                 "cases": [r.as_dict() for r in results]}, indent=2, default=float) + "\n")
        print(f"json: {p}")
    failed = [r.name for r in results if not r.passed]
    if failed and comm.rank == 0:
        print(f"FAILED: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


def _writable(*folders: Path | None, comm) -> None:
    err = None
    if comm.rank == 0:
        for d in folders:
            if d is None:
                continue
            try:
                d.mkdir(parents=True, exist_ok=True)
                if not os.access(d, os.W_OK):
                    raise PermissionError(13, "not writable")
            except OSError as e:
                err = f"verify: cannot write into '{d}': {e.strerror}"
                break
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)


__all__ = ["main", "REGISTRY"]
