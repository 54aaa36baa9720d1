"""Errors a user can act on; the CLI prints them as one line and exits non-zero."""


class ShellwaveError(Exception):
    """Base class: the message is complete and fit for a one-line report."""


class InputError(ShellwaveError, ValueError):
    """A scene, option or mesh value is invalid (the message names the key and allowed range)."""


class SolverError(ShellwaveError, RuntimeError):
    """A solver stopped; the message carries PETSc's converged reason."""


class Interrupted(ShellwaveError):
    """SIGINT/SIGTERM stopped a run between steps; its files are closed and a checkpoint kept."""


class OutputError(ShellwaveError, OSError):
    """Output could not be written (disk full, no permission); the message names the file."""
