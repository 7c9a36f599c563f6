"""Command lines: program names, help with defaults, where figures go, and which errors
become one line (user errors) and which keep their traceback (bugs)."""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys

import numpy as np
import pytest

from formation_envs import scenarios

PARSERS = {
    "python -m formation_envs": ("formation_envs.__main__", "build_parser"),
    "python -m formation_envs.figures": ("formation_envs.figures", "build_parser"),
    "python -m baselines.evaluate": ("baselines.evaluate", "build_parser"),
    "python -m baselines.train": ("baselines.train", "build_parser"),
    "python -m baselines.compare": ("baselines.compare", "build_parser"),
}


def _parser(prog: str) -> argparse.ArgumentParser:
    if prog.startswith("python -m baselines"):
        pytest.importorskip("stable_baselines3")
    module, name = PARSERS[prog]
    return getattr(importlib.import_module(module), name)()


@pytest.mark.parametrize("prog", list(PARSERS))
def test_program_name_in_usage(prog):
    parser = _parser(prog)
    assert parser.prog == prog
    assert parser.format_usage().startswith(f"usage: {prog} ")


@pytest.mark.parametrize("prog", list(PARSERS))
def test_every_flag_has_help_and_defaults_are_shown(prog):
    parser = _parser(prog)
    text = " ".join(parser.format_help().split())
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{action.option_strings or action.dest} has no help"
        d = action.default
        if d is None or d is False or (isinstance(d, list) and not d):
            continue
        assert f"(default: {d})" in text, f"{action.dest}: default {d!r} not shown"


@pytest.mark.parametrize("module", ["formation_envs", "formation_envs.figures"])
def test_python_dash_m_names_the_program(module):
    out = subprocess.run([sys.executable, "-m", module, "--no-such-flag"], capture_output=True,
                         text=True)
    assert out.returncode == 2
    assert f"usage: python -m {module} " in out.stderr
    assert "__main__.py" not in out.stderr and "figures.py" not in out.stderr


def test_figures_print_absolute_paths(tmp_path, monkeypatch, capsys):
    pytest.importorskip("matplotlib")
    from formation_envs import __main__ as cli_main

    monkeypatch.chdir(tmp_path)
    cli_main.main(["--scenario", "triangle", "--out", "figs"])
    written = [line.removeprefix("wrote ") for line in capsys.readouterr().out.splitlines()
               if line.startswith("wrote ")]
    assert written == [str(tmp_path / "figs" / "fig1_triangle.png")]
    assert all(os.path.isabs(p) and os.path.isfile(p) for p in written)


# -- user errors and bugs ------------------------------------------------------------------


@pytest.fixture()
def cli():
    pytest.importorskip("stable_baselines3")
    from baselines import cli

    return cli


def _run(cli, body):
    parser = cli.ArgumentParser(prog="python -m baselines.test")
    return cli.run(lambda _args: body(), parser, [])


def test_config_validation_is_a_one_line_user_error(cli, capsys):
    assert _run(cli, lambda: scenarios.get("triangle", dt=-1.0)) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("error: dt: ") and err.count("\n") == 1


def _raise(exc):
    raise exc


def _stats_on_bad_data():
    from baselines import stats

    return stats.summarize(["not a number"])  # float() fails on a line of baselines code


def _open_missing():
    with open(os.path.join("no", "such", "file.json")):
        pass


@pytest.mark.parametrize("body", [
    lambda: np.zeros(3) + np.zeros(4),            # raised inside numpy's C code
    lambda: np.linspace(0.0, 1.0, num=-1),        # a raise statement of numpy's
    _stats_on_bad_data,                           # no raise statement: a bug in the caller
    lambda: importlib.import_module("formation_envs.no_such_module"),  # our own import bug
    lambda: _raise(RuntimeError("bug")),
])
def test_internal_errors_keep_their_traceback(cli, body):
    with pytest.raises((ValueError, ImportError, RuntimeError)):
        _run(cli, body)


@pytest.mark.parametrize("body", [
    lambda: _raise(__import__("baselines.cli").cli.UserError("thing: bad")),
    _open_missing,
    lambda: importlib.import_module("surely_not_installed_package_xyz"),
])
def test_user_errors_are_one_line(cli, body, capsys):
    assert _run(cli, body) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_a_command_reports_a_bad_override_in_one_line(cli, capsys):
    from baselines import evaluate

    assert evaluate.main(["--episodes", "1", "--set", "dt=-1", "--quiet"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("error: dt: ") and err.count("\n") == 1
    assert evaluate.main(["--episodes", "0"]) == cli.EXIT_USAGE
    assert "python -m baselines.evaluate --help" in capsys.readouterr().err


def test_checkpoint_callback_does_not_shadow_sb3s():
    pytest.importorskip("stable_baselines3")
    from baselines import sb3_train

    assert not hasattr(sb3_train, "CheckpointCallback")
    assert issubclass(sb3_train.AtomicCheckpointCallback, sb3_train.BaseCallback)
