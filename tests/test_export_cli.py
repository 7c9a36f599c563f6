"""``python -m baselines.export``'s command line without onnx: help, and clear errors for a
bad --format, a named policy and a missing onnx."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest

from baselines import export

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = os.path.join(ROOT, "results", "triangle", "ppo_plain_s0")


def test_help_works():
    proc = subprocess.run([sys.executable, "-m", "baselines.export", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False,
                          env={**os.environ, "PYTHONPATH": ROOT})
    assert proc.returncode == 0, proc.stderr
    assert "--format {onnx}" in proc.stdout and "--policy" in proc.stdout


def test_bad_format_is_a_one_line_error(tmp_path, capsys):
    code = export.main(["--policy", RUN, "--format", "tflite", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: argument --format: invalid choice: 'tflite'")
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("policy, message", [
    ("expert", "the expert is not a network; use --format robotarium"),
    ("random", "'random' is not a network"),
])
def test_named_policies_are_refused(tmp_path, capsys, policy, message):
    out = tmp_path / "p.onnx"
    assert export.main(["--policy", policy, "--scenario", "triangle", "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()
    with pytest.raises(ValueError, match="the expert is not a network"):
        export.export_onnx("expert", None, out)


def test_missing_policy_file(tmp_path, capsys):
    code = export.main(["--policy", str(tmp_path / "nothing"), "--out", str(tmp_path / "p")])
    assert code == 2 and "no such file" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("onnx") is not None, reason="onnx is installed")
def test_without_onnx_the_error_names_the_extra(tmp_path, capsys):
    out = tmp_path / "p.onnx"
    assert export.main(["--policy", RUN, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "pip install 'formation-envs[robotarium]'" in err and not out.exists()
