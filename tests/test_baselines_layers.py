"""The layers of ``baselines/``: no import cycle among its modules (imports at module level
and inside functions alike), the run layer imports no framework, the frameworks not each
other, and the core package ``formation_envs`` never imports ``baselines``. The files are
parsed with ``ast``, not imported."""

from __future__ import annotations

import ast
import os
from collections.abc import Iterator

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = "baselines"

#: The run layer and the registry of policies: they serve both frameworks, so they
#: import neither framework's module nor a command.
SHARED = ("runs", "training_config", "vecnormalize", "policies")
FRAMEWORK_MODULES = ("sb3_train", "rllib_train")
COMMANDS = ("train", "evaluate", "compare")


def _modules(package_dir: str) -> dict[str, str]:
    """``module name -> path`` of the ``.py`` files of a package (``__init__`` included;
    subpackages as dotted names)."""
    out = {}
    for folder, _, files in os.walk(package_dir):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, package_dir)[:-3].replace(os.sep, ".")
                out[rel] = path
    return out


def _imported(tree: ast.AST, module: str, package: str) -> Iterator[str]:
    """Absolute dotted names each import statement of ``tree`` (anywhere: module level,
    functions, classes, ``try`` blocks) refers to, plus ``importlib.import_module("...")``
    calls with a constant name. ``from X import a`` yields ``X.a`` (``a`` may be a
    submodule) and ``X`` unless ``X`` is the package itself (``from . import runs`` needs
    the submodule, not the package's ``__init__``)."""
    here = [package, *module.split(".")][:-1]  # the package the module is in
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - (node.level - 1)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            if target != package:
                yield target
            yield from (f"{target}.{alias.name}" for alias in node.names)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            name = node.args[0].value
            if name.startswith("."):
                pkg = node.args[1].value if len(node.args) > 1 and isinstance(
                    node.args[1], ast.Constant) else ".".join(here)
                name = pkg + name
            yield name


def import_graph(package_dir: str, package: str = PACKAGE) -> dict[str, set[str]]:
    """``module -> modules of the same package it imports`` (``__init__`` is the package
    itself: ``import baselines`` or ``from . import NAME`` of a name that is no module)."""
    modules = _modules(package_dir)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read(), filename=path)
        for name in _imported(tree, module, package):
            if name != package and not name.startswith(package + "."):
                continue
            rest = name[len(package) + 1:]
            # the longest module the dotted name reaches (a submodule, else the package)
            target = next((rest.rsplit(".", k)[0] for k in range(rest.count(".") + 1)
                           if rest.rsplit(".", k)[0] in modules), None) if rest else None
            if target is None:
                target = "__init__"
                if rest and "." not in rest and f"{rest}.__init__" in modules:
                    target = f"{rest}.__init__"
            if target != module:
                graph[module].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]``, or ``None``."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return [*path[path.index(dep):], dep]
            if dep not in state:
                found = visit(dep)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for dep in graph.get(todo.pop(), ()):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(os.path.join(ROOT, PACKAGE))


def test_the_graph_sees_function_level_imports(graph):
    # imports inside functions count: train dispatches to both frameworks lazily, the
    # frameworks run the final evaluation lazily, policies imports ray only when used
    assert {"sb3_train", "rllib_train", "training_config"} <= graph["train"]
    assert "evaluate" in graph["sb3_train"] and "evaluate" in graph["rllib_train"]
    assert "policies" in graph["__init__"]
    assert {"runs", "vecnormalize", "algos"} <= graph["policies"]


def test_no_import_cycle_in_baselines(graph):
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle in baselines/: " + " -> ".join(cycle)


def test_the_run_layer_imports_no_framework_and_no_command(graph):
    for module in SHARED:
        bad = reachable(graph, module) & {*FRAMEWORK_MODULES, *COMMANDS}
        assert not bad, f"baselines.{module} reaches {sorted(bad)}"
    for a in FRAMEWORK_MODULES:
        for b in FRAMEWORK_MODULES:
            assert a == b or b not in reachable(graph, a), f"{a} imports {b}"


def test_one_module_per_framework_and_one_registry_of_policies():
    names = set(_modules(os.path.join(ROOT, PACKAGE)))
    # the pieces that used to be duplicated or split live in one module each
    assert {"runs", "training_config", "vecnormalize", "policies", "sb3_train",
            "rllib_train"} <= names
    assert not names & {"hyperparams", "checkpoints", "callbacks"}


def test_the_checker_finds_a_function_level_cycle(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import f\n")
    (pkg / "b.py").write_text("def f():\n    from pkg import c\n")
    (pkg / "c.py").write_text("import importlib\n\ndef g():\n"
                              "    return importlib.import_module('pkg.a')\n")
    cyclic = import_graph(str(pkg), "pkg")
    assert cyclic["b"] == {"c"} and cyclic["c"] == {"a"}
    assert find_cycle(cyclic) == ["a", "b", "c", "a"]
    (pkg / "c.py").write_text("X = 1\n")
    assert find_cycle(import_graph(str(pkg), "pkg")) is None


def test_formation_envs_never_imports_baselines():
    offenders = []
    for module, path in _modules(os.path.join(ROOT, "formation_envs")).items():
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read(), filename=path)
        for name in _imported(tree, module, "formation_envs"):
            if name == PACKAGE or name.startswith(PACKAGE + "."):
                offenders.append(f"formation_envs.{module} imports {name}")
    assert not offenders, offenders
