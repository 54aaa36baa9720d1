"""The package's layers import one way only (config → geometry → physics → solvers → coupling →
driver → analysis → verify → cli), and the configuration layer loads without DOLFINx or gmsh."""

import ast
import subprocess
import sys
from pathlib import Path


PKG = Path(__file__).resolve().parents[1] / "shellwave"
ORDER = ["errors", "config", "geometry", "physics", "solvers", "coupling", "driver", "analysis", "verify", "cli"]


def layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "shellwave" and len(parts) > 1 else None


def imports(path: Path):
    """Every shellwave module a file imports, at any depth (lazy imports count too)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            if node.module == "shellwave":
                yield from (f"shellwave.{a.name}" for a in node.names)
            else:
                yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_every_module_is_in_a_layer():
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue  # the public API on top
        assert rel.parts[0].removesuffix(".py") in ORDER, f"{rel} is in no layer"


def test_imports_go_one_way():
    bad = []
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG)
        if len(rel.parts) == 1 and rel.name == "__init__.py":
            continue
        own = ORDER.index(rel.parts[0].removesuffix(".py"))
        for mod in imports(path):
            lay = layer(mod)
            if lay is None:
                continue
            if lay not in ORDER:
                bad.append(f"{rel}: imports {mod}, not in a layer")
            elif ORDER.index(lay) > own:
                bad.append(f"{rel} ({ORDER[own]}) imports {mod} ({lay})")
    assert not bad, "imports against the layering:\n" + "\n".join(sorted(bad))


def test_the_import_check_sees_a_violation(tmp_path):
    bad = tmp_path / "x.py"
    bad.write_text("def f():\n    from shellwave.driver import io\n")
    assert "shellwave.driver" in list(imports(bad))


def test_configuration_loads_without_dolfinx_or_gmsh():
    code = ("import sys; import shellwave.config.scenes as s; s.load('starfish'); "
            "bad = sorted(m for m in ('dolfinx', 'gmsh', 'petsc4py', 'ufl') if m in sys.modules); "
            "print(bad); sys.exit(1 if bad else 0)")
    # the package __init__ imports dolfinx (MPI order, JIT timeout): load config/ without it
    stub = ("import sys, types, importlib.util, pathlib; p = pathlib.Path(%r); "
            "m = types.ModuleType('shellwave'); m.__path__ = [str(p)]; sys.modules['shellwave'] = m; " % str(PKG))
    r = subprocess.run([sys.executable, "-c", stub + code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
