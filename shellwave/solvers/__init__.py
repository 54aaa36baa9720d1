"""PETSc machinery: options, time steppers, the chemistry's and the shell's solvers, spectra."""
