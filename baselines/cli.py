"""What every ``python -m baselines.*`` command shares: argument parsing that fails in
one line, and the translation of user errors into ``error: <message>`` and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from gymnasium.error import DependencyNotInstalled

#: Exit status of a command refused because of its input.
EXIT_USAGE = 2

#: Exceptions that mean "bad input" (reported in one line), not a bug (traceback).
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, OSError, ImportError, DependencyNotInstalled,
)


class UsageError(ValueError):
    """A command-line argument could not be parsed."""


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors raise :class:`UsageError` instead of exiting
    with a two-line usage message."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def one_line(exc: BaseException) -> str:
    """The exception's message on a single line."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def run(main: Callable[[argparse.Namespace], int | None], parser: ArgumentParser,
        argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and call ``main``; user errors print ``error: ...`` and return 2.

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
    except USER_ERRORS as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def _int_at_least(low: int):
    """An argparse type: an integer >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value

    return parse


#: argparse types: an integer >= 1, an integer >= 0.
positive_int = _int_at_least(1)
nonnegative_int = _int_at_least(0)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value
