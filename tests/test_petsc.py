"""PETSc options checked on probe solvers before a run creates anything (solvers.petsc.check_options).

Options are put into this process's database and removed again by each test."""

import pytest
from petsc4py import PETSc

from shellwave.config import scenes
from shellwave.driver.build import check_petsc_options
from shellwave.errors import InputError
from shellwave.solvers import petsc as sp


@pytest.fixture
def database():
    """The options database as the test found it, whatever the test put into it."""
    opts = PETSc.Options()
    before = opts.getAll()
    used = set(sp.USED_OPTIONS)
    yield opts
    for k in opts.getAll():
        if k not in before:
            opts.delValue(k)
    sp.USED_OPTIONS.clear()
    sp.USED_OPTIONS.update(used)


@pytest.mark.parallel
@pytest.mark.parametrize("scene, overrides, cmdline, match", [
    # read at the first factorisation inside the first step: a traceback after output was written
    ("telegraph-sphere", [], {"chem_pc_factor_mat_solver_type": "nonsense"},
     r"^PETSc option -chem_pc_factor_mat_solver_type nonsense: PETSc refuses it: Could not locate solver type nonsense"),
    ("telegraph-sphere", [], {"chem_mat_mumps_icntl_14": "abc"},
     r"^PETSc option -chem_mat_mumps_icntl_14 abc: PETSc refuses it: Input string abc has no integer value"),
    ("telegraph-sphere", ["petsc.chem_mat_mumps_icntl_14='abc'"], {},
     r"^PETSc option petsc.chem_mat_mumps_icntl_14 = 'abc': PETSc refuses it: Input string abc"),
    ("telegraph-sphere", ["petsc.chem_pc_factor_mat_solver_type='nonsense'"], {},
     r"^PETSc option petsc.chem_pc_factor_mat_solver_type = 'nonsense': PETSc refuses it"),
    # the solver type is fine, its option is not: the option PETSc's message names
    ("telegraph-sphere", [], {"chem_ts_type": "bdf", "chem_ts_bdf_order": "abc"},
     r"^PETSc option -chem_ts_bdf_order abc: PETSc refuses it: Input string abc has no integer value"),
    ("fhn-sphere", [], {"chem_mat_mumps_icntl_14": "abc"}, r"^PETSc option -chem_mat_mumps_icntl_14 abc"),  # IMEX KSP
    ("starfish", [], {"shell_pc_factor_mat_solver_type": "nonsense"},
     r"^PETSc option -shell_pc_factor_mat_solver_type nonsense"),
    ("starfish", ["petsc.shell_mat_mumps_icntl_14='abc'"], {}, r"^PETSc option petsc.shell_mat_mumps_icntl_14 = 'abc'"),
    ("starfish", ["petsc.shell_sm_pc_type='nonsense'"], {}, r"^PETSc option petsc.shell_sm_pc_type = 'nonsense'"),
])
def test_refused_options_are_named(database, scene, overrides, cmdline, match):
    """Collective: every rank raises the same one-line InputError (no hang on 2 ranks)."""
    s = scenes.load(scene, overrides)
    for k, v in cmdline.items():
        database[k] = v
    with pytest.raises(InputError, match=match) as e:
        check_petsc_options(s)
    assert "\n" not in str(e.value)


def test_good_options_pass_and_stay_unread(database):
    """The probe reads what the run's solvers will, then clears the flags: an option is still
    reported as unused only if the run itself does not read it."""
    database["chem_ts_type"] = "beuler"
    database["chem_ts_typo"] = "1"
    database["chem_ksp_monitor"] = ""  # printing options are not probed (nothing printed)
    s = scenes.load("telegraph-sphere", ["petsc.chem_mat_mumps_icntl_14=20"])
    used_before = set(sp.USED_OPTIONS)  # what earlier runs of this process read
    check_petsc_options(s)
    assert not database.used("chem_ts_type") and not database.used("chem_ts_typo")
    assert database.getAll()["chem_ksp_monitor"] in ("", None) and "chem_mat_mumps_icntl_14" not in database.getAll()
    assert sp.USED_OPTIONS == used_before  # the probe's reads are not the run's
    # leapfrog builds no PETSc solver: nothing to probe, nothing refused
    database["chem_pc_factor_mat_solver_type"] = "nonsense"
    check_petsc_options(scenes.load("telegraph-sphere", ["chemistry.scheme=leapfrog", "chemistry.degree=1"]))
