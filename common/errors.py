"""The exceptions library code raises for things a user can fix.

Only the CLI turns them into a message and an exit code (2 for a usage or
input error, 1 for a run that failed); library code never ends the process.
Each is also the built-in exception it refines (``ValueError``,
``RuntimeError``, ``FileNotFoundError``), so callers that caught those keep
working.
"""

from __future__ import annotations


class CuriosityMapperError(Exception):
    """Base of every error that carries a message meant for the user."""

    exit_code = 2


class ConfigError(CuriosityMapperError, ValueError):
    """A flag, a config value or a combination of them that cannot work."""


class SpecMismatch(ConfigError):
    """Two sides disagree about the observation layout (see ``common/spec.py``)."""


class PolicyFileError(CuriosityMapperError, ValueError):
    """A policy file or checkpoint that is missing or unreadable."""


class PolicyFileMissing(PolicyFileError, FileNotFoundError):
    """No file at the path given for a policy or checkpoint."""


class RunFailed(CuriosityMapperError, RuntimeError):
    """A run that started but could not finish (a role died, no peer answered)."""

    exit_code = 1


class Stopped(CuriosityMapperError):
    """Asked to stop (SIGINT, SIGTERM) before there was anything to do: a role
    still waiting for its router. Nothing is lost; the exit is clean."""

    exit_code = 0
