#!/usr/bin/env python3
"""No private name of one hrieval package used outside it (run by .ci/run; exit 1 with one line per use).

A name is private when it starts with one underscore (``_x``, not ``__x__``). The packages are the
subpackages of ``hrieval`` (``hrieval.planning``, ``hrieval.live``, ...; the top-level modules
``hrieval.cli`` and ``hrieval.errors`` count as packages of their own), and ``tests/``, ``benchmarks/``
and ``scripts/``, which have to go through the public API like any other user. A module breaks the rule when it

- imports a private name or module of another package: ``from hrieval.robot.model import _parse``,
  ``from hrieval.metrics import _validate``, ``import hrieval.metrics._validate``;
- reads or sets an attribute whose name is private to another package: ``context._ik`` outside
  ``hrieval.planning`` when ``_ik`` is defined only there; also ``getattr(x, "_ik")`` and
  ``monkeypatch.setattr(x, "_ik", ...)`` with the name as a string.

Which package owns a private attribute name is found by parsing the sources: every ``_x`` a package
(or ``tests/``) defines (a function, a class, a module or class variable, an assignment to ``self._x``
or ``cls._x``, an import alias) belongs to it. An attribute access ``._x`` in package P is fine when P
defines ``_x`` itself (its own objects, or a name that happens to be private in two packages) or no
hrieval package does (a library's private, e.g. ``sys._getframe``, is not this check's business).

Usage: ``python .ci/check_private.py [ROOT]`` (ROOT: the repository, default the parent of ``.ci``).
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


USERS = ("tests", "benchmarks", "scripts")


def package_of(module: str) -> str:
    """``hrieval.planning.backend`` -> ``hrieval.planning``; ``hrieval.cli`` -> ``hrieval.cli``;
    ``tests.test_x`` -> ``tests`` (and ``benchmarks``, ``scripts``)."""
    parts = module.split(".")
    if parts[0] != "hrieval":
        return parts[0]
    return ".".join(parts[:2]) if len(parts) > 1 else "hrieval"


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root)
    if rel.parts[0] == "src":
        parts = list(rel.with_suffix("").parts[1:])
        if parts[-1] == "__init__":
            parts.pop()
        return ".".join(parts)
    return ".".join(rel.with_suffix("").parts)


def _files(root: Path) -> Iterator[tuple[str, Path, ast.Module]]:
    for base in (root / "src" / "hrieval", *(root / u for u in USERS)):
        for path in sorted(base.rglob("*.py")):
            if "node_modules" in path.parts:
                continue
            yield _module_name(root, path), path, ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _defined(tree: ast.Module) -> set[str]:
    """The private names a module defines: functions, classes, variables, ``self._x`` attributes, aliases."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                out.add(node.attr)  # an attribute of its own objects (not ``other._x = ...``)
        elif isinstance(node, ast.alias):
            out.add((node.asname or node.name).split(".")[0])
    return {n for n in out if _private(n)}


def _string_attr(node: ast.Call) -> str | None:
    """The attribute named by a string in getattr / setattr / hasattr / delattr / monkeypatch.setattr."""
    f = node.func
    name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
    if name not in ("getattr", "setattr", "hasattr", "delattr") or len(node.args) < 2:
        return None
    arg = node.args[1]
    return arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str) else None


def check(root: Path) -> list[str]:
    files = list(_files(root))
    owners: dict[str, set[str]] = defaultdict(set)
    for module, _, tree in files:
        for name in _defined(tree):
            owners[name].add(package_of(module))
    problems: list[str] = []
    for module, path, tree in files:
        pkg = package_of(module)
        rel = path.relative_to(root)

        def report(node: ast.AST, what: str) -> None:
            problems.append(f"{rel}:{getattr(node, 'lineno', 0)}: {what}")  # noqa: B023 - used at once

        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                src = node.module
                if not src.startswith("hrieval"):
                    continue
                target_pkg = package_of(src)
                if target_pkg == pkg:
                    continue
                if any(_private(p) for p in src.split(".")):
                    report(node, f"imports the private module {src} of {target_pkg}")
                for a in node.names:
                    if _private(a.name):
                        report(node, f"imports the private name {a.name} from {src} ({target_pkg})")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    theirs = a.name.startswith("hrieval") and package_of(a.name) != pkg
                    if theirs and any(_private(p) for p in a.name.split(".")):
                        report(node, f"imports the private module {a.name}")
            elif isinstance(node, ast.Attribute) and _private(node.attr):
                others = {p for p in owners.get(node.attr, ()) if p.startswith("hrieval")}
                if others and pkg not in owners.get(node.attr, set()):
                    report(node, f"uses .{node.attr}, private to {', '.join(sorted(others))}")
            elif isinstance(node, ast.Call):
                name = _string_attr(node)
                if name and _private(name):
                    others = {p for p in owners.get(name, ()) if p.startswith("hrieval")}
                    if others and pkg not in owners.get(name, set()):
                        report(node, f"uses the attribute {name!r}, private to {', '.join(sorted(others))}")
    return problems


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent.parent
    problems = check(root)
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} use(s) of another package's private names (see .ci/check_private.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
