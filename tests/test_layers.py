"""The import graph holds the layers of docs/architecture.md and has no cycle.

Every ``import`` and ``from ... import`` statement (and ``importlib.import_module("...")``
call) of every module of ``formation_envs/`` and ``baselines/`` is read with :mod:`ast`
(module level, inside functions and classes, and under ``if TYPE_CHECKING``), resolved
to the module it loads (``from pkg import name`` is an import of ``pkg.name`` when that
is a module, else of ``pkg``), and checked against
the layer table that docs/architecture.md states: no module may import a module of a
higher layer, and the graph of all imports among the package's modules has no cycle.
Within ``baselines/`` the shared run layer and the registry of policies reach neither
training framework nor a command, and the two frameworks do not import each other.
"""

from __future__ import annotations

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("formation_envs", "baselines")


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _known(name: str) -> str | None:
    """The longest prefix of ``name`` that is one of the package's modules."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in MODULES:
            return candidate
        parts.pop()
    return None


def imports_of(module: str) -> list[tuple[str, int]]:
    """``(imported module, line)`` of every import statement in ``module``."""
    path = MODULES[module]
    return imports_in(path.read_text(), module, is_package=path.name == "__init__.py")


def imports_in(source: str, module: str, is_package: bool = False) -> list[tuple[str, int]]:
    """``(imported module, line)`` of every import statement in ``source``, the text of
    ``module`` (relative imports resolve against it)."""
    tree = ast.parse(source)
    package = module.split(".") if is_package else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "import_module" and node.args
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            target = _known(node.args[0].value)  # importlib.import_module("pkg.mod")
            if target:
                out.append((target, node.lineno))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                target = _known(alias.name)
                if target:
                    out.append((target, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                target = _known(f"{source}.{alias.name}")
                if target is None or target != f"{source}.{alias.name}":
                    target = _known(source)
                if target:
                    out.append((target, node.lineno))
    return out


def layer_table() -> dict[str, int]:
    """``module -> layer`` from the table of docs/architecture.md (baselines: every module)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("<!-- layers:", 1)[1].split("\n\n", 1)[0]
    layers: dict[str, int] = {}
    for row in table.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].isdigit():
            continue
        level = int(cells[0])
        for name in re.findall(r"`([^`]+)`", cells[2]):
            if name == "baselines":
                for module in MODULES:
                    if module.split(".")[0] == "baselines":
                        layers[module] = level
            elif name == "formation_envs":
                layers["formation_envs"] = level
            else:
                layers[f"formation_envs.{name}"] = level
    return layers


LAYERS = layer_table()
GRAPH = {module: imports_of(module) for module in MODULES}


def test_every_module_has_a_layer():
    missing = sorted(set(MODULES) - set(LAYERS))
    unknown = sorted(set(LAYERS) - set(MODULES))
    assert not missing, f"modules without a layer in docs/architecture.md: {missing}"
    assert not unknown, f"docs/architecture.md names modules that do not exist: {unknown}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_of_a_higher_layer(module):
    level = LAYERS[module]
    upward = [f"{target} (layer {LAYERS[target]}, line {line})"
              for target, line in GRAPH[module] if LAYERS.get(target, -1) > level]
    assert not upward, (f"{module} (layer {level}) imports higher layers: {upward}; move the "
                        "code to the layer where it belongs (docs/architecture.md)")


def find_cycle(graph: dict[str, list[tuple[str, int]]]) -> list[str] | None:
    """One cycle of ``graph`` (a list of modules, first = last), or ``None``."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target, _ in graph.get(node, ()):
            if target == node:
                continue
            if state.get(target) == 1:
                return [*stack[stack.index(target):], target]
            if target not in state:
                found = visit(target)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_import_graph_has_no_cycle():
    cycle = find_cycle(GRAPH)
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def test_the_checks_catch_what_they_look_for():
    """Not vacuous: a deferred upward import and a cycle written here are found."""
    deferred = "import math\n\ndef f():\n    from .envs.gym_env import FormationGymEnv\n"
    found = imports_in(deferred, "formation_envs.sim")
    assert found == [("formation_envs.envs.gym_env", 4)]
    assert LAYERS["formation_envs.envs.gym_env"] > LAYERS["formation_envs.sim"]
    typed = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import rollout\n"
    assert imports_in(typed, "formation_envs.metrics") == [("formation_envs.rollout", 3)]
    assert imports_in("from . import jit as j\n", "formation_envs.paths") == [
        ("formation_envs.jit", 1)]
    graph = {"a": [("b", 1)], "b": [("c", 1)], "c": [("a", 1)], "d": [("a", 1)]}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": [("b", 1)], "b": []}) is None
    dynamic = "import importlib\n\ndef g():\n    return importlib.import_module('baselines.train')\n"
    assert imports_in(dynamic, "baselines.runs") == [("baselines.train", 4)]


#: The run layer and the registry of policies serve both frameworks: they reach neither
#: framework's module nor a command.
SHARED = ("runs", "training_config", "vecnormalize", "policies")
FRAMEWORKS = ("sb3_train", "rllib_train")
COMMANDS = ("train", "evaluate", "compare")


def reachable(start: str) -> set[str]:
    """Every module ``start`` imports, directly or not."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for target, _ in GRAPH.get(todo.pop(), ()):
            if target not in seen:
                seen.add(target)
                todo.append(target)
    return seen


def test_baselines_run_layer_reaches_no_framework_and_no_command():
    trainers = {f"baselines.{m}" for m in (*FRAMEWORKS, *COMMANDS)}
    for module in SHARED:
        bad = reachable(f"baselines.{module}") & trainers
        assert not bad, f"baselines.{module} reaches {sorted(bad)}"
    for a in FRAMEWORKS:
        for b in FRAMEWORKS:
            assert a == b or f"baselines.{b}" not in reachable(f"baselines.{a}"), f"{a} -> {b}"
    assert {"baselines.runs", "baselines.training_config", "baselines.policies"} <= set(MODULES)
