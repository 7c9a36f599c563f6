"""What every ``python -m baselines.*`` command shares: argument parsing that fails in
one line, help that shows the defaults, and the translation of user errors (and only
those) into ``error: <message>`` and exit code 2.
"""

from __future__ import annotations

import argparse
import linecache
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from gymnasium.error import DependencyNotInstalled

from formation_envs.cli import HelpFormatter, nonnegative_int, positive_float, positive_int

__all__ = [
    "EXIT_USAGE",
    "ArgumentParser",
    "UsageError",
    "UserError",
    "is_user_error",
    "nonnegative_int",
    "one_line",
    "positive_float",
    "positive_int",
    "run",
]

#: Exit status of a command refused because of its input.
EXIT_USAGE = 2

#: Modules whose ``raise ValueError(...)`` statements validate user input (configs,
#: scenario overrides, files, flags): the project's convention is a message that names
#: the field and the allowed range. The simulator and the env views are not listed: a
#: ValueError they raise while a command runs means the command fed them bad data.
VALIDATING_MODULES = (
    "formation_envs.validation", "formation_envs.config", "formation_envs.scenarios",
    "formation_envs.formations", "formation_envs.paths", "formation_envs.procedural",
    "formation_envs.registration", "baselines",
)

#: Top-level packages of this project (a missing module of theirs is a bug, not a
#: missing optional dependency).
OWN_PACKAGES = ("formation_envs", "baselines")


class UserError(ValueError):
    """Bad input to a command: reported as ``error: <message>`` (exit 2), no traceback."""


class UsageError(UserError):
    """A command-line argument could not be parsed."""


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors raise :class:`UsageError` instead of exiting
    with a two-line usage message, and whose help shows each flag's default."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def one_line(exc: BaseException) -> str:
    """The exception's message on a single line."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _raised_by_validation(exc: BaseException) -> bool:
    """Whether ``exc`` left a ``raise`` statement of one of :data:`VALIDATING_MODULES`."""
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    frame = tb.tb_frame
    module = frame.f_globals.get("__name__", "")
    if not any(module == m or module.startswith(m + ".") for m in VALIDATING_MODULES):
        return False
    line = linecache.getline(frame.f_code.co_filename, tb.tb_lineno).strip()
    return line.startswith("raise ") or line == "raise"


def is_user_error(exc: BaseException) -> bool:
    """Whether ``exc`` means bad input (one line) rather than a bug (traceback kept).

    User errors: :class:`UserError` (argument parsing included); an ``OSError`` (a
    missing file, a permission, a full disk: the message names the file); a missing
    optional dependency (``DependencyNotInstalled``, a ``ModuleNotFoundError`` of a
    package outside this project, or this project's ``pip install ...`` hints); a file
    that is not text (``UnicodeDecodeError``); and a ``ValueError`` raised by a
    ``raise`` statement of the validating code (:data:`VALIDATING_MODULES`: config and
    scenario validation, the baselines' checks of flags, config files, results and
    models). Anything else, e.g. a ``ValueError`` from inside numpy, torch or SB3, or
    one the simulator raises at a step, is a bug and keeps its traceback.
    """
    if isinstance(exc, (UserError, OSError, DependencyNotInstalled, UnicodeDecodeError)):
        return True
    if isinstance(exc, ModuleNotFoundError):
        top = (exc.name or "").split(".")[0]
        return bool(top) and top not in OWN_PACKAGES
    if isinstance(exc, ImportError):
        return "pip install" in str(exc)
    if isinstance(exc, ValueError):
        return _raised_by_validation(exc)
    return False


def run(main: Callable[[argparse.Namespace], int | None], parser: ArgumentParser,
        argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and call ``main``; user errors print ``error: ...`` and return 2.

    Other exceptions propagate with their traceback (see :func:`is_user_error`).

    Args:
        main: The command, given the parsed arguments; returns an exit code or ``None`` (0).
        parser: The command's parser.
        argv: Arguments (``None``: ``sys.argv[1:]``).

    Returns:
        The exit code: 0, ``main``'s code, 2 for bad input, 130 when interrupted.
    """
    try:
        args = parser.parse_args(argv)
        return int(main(args) or 0)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not is_user_error(exc):
            raise
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
