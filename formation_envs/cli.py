"""What every command line shares (``python -m formation_envs``, ``python -m
formation_envs.figures`` and the ``python -m baselines.*`` commands): help that shows
each flag's default, and argparse types that refuse bad numbers in one line.
"""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with ``(default: ...)`` after every flag that has a default.

    As :class:`argparse.ArgumentDefaultsHelpFormatter`, without the noise of
    ``(default: None)``, ``(default: False)`` (switches) and ``(default: [])``
    (repeatable flags).
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        quiet = (default is None or default is False or default is argparse.SUPPRESS
                 or (isinstance(default, list) and not default))
        if quiet or "%(default)" in text:
            return text
        return super()._get_help_string(action)


def int_at_least(low: int):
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

    parse.__name__ = f"integer >= {low}"  # argparse names the type in its messages
    return parse


#: argparse types: an integer >= 1, an integer >= 0.
positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value
