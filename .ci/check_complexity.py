#!/usr/bin/env python3
"""No function of the library above cyclomatic complexity 15 without a comment saying why (run by .ci/run).

Complexity is radon's (``radon cc``: one plus the branches, loops, boolean operators and comprehension
conditions of a block). A function or method above :data:`LIMIT` passes only when a comment
``# complexity: <why>`` stands on one of the lines from just above its ``def`` (or its decorators) to the
end of its signature and docstring, e.g. a numba kernel whose loops cannot be split without a call per
state, or a table of message fields checked one after the other. Exit 1 with one line per offender
(``path:line name complexity``), 0 when every one is split or explained.

Usage: ``python .ci/check_complexity.py [ROOT] [--list]`` (ROOT: the repository, default the parent of
``.ci``; ``--list`` prints every block above the limit with its comment, and exits 0).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

from radon.complexity import cc_visit

LIMIT = 15
MARK = "# complexity:"


def _header_lines(node: ast.AST) -> tuple[int, int]:
    """1-based first and last line of a function's decorators, signature and docstring."""
    assert isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)]) - 2
    body = node.body[0]
    last = body.end_lineno if isinstance(body, ast.Expr) and isinstance(body.value, ast.Constant) else body.lineno
    return max(first, 1), int(last or body.lineno)


def offenders(root: Path) -> list[tuple[str, int, str, int, str | None]]:
    """(path, line, name, complexity, reason or None) of every function above the limit under ``src/``."""
    found = []
    for path in sorted((root / "src").rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        defs = {n.lineno: n for n in ast.walk(ast.parse(text)) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)}
        blocks = []
        for block in cc_visit(text):
            blocks.append(block)
            blocks.extend(getattr(block, "methods", []))
            blocks.extend(getattr(block, "closures", []))
        seen = set()
        for block in blocks:
            if block.complexity <= LIMIT or block.lineno not in defs or block.lineno in seen:
                continue
            seen.add(block.lineno)
            first, last = _header_lines(defs[block.lineno])
            reason = next((ln.split(MARK, 1)[1].strip() for ln in lines[first - 1 : last] if MARK in ln), None)
            name = f"{block.classname}.{block.name}" if getattr(block, "classname", None) else block.name
            found.append((str(path.relative_to(root)), block.lineno, name, block.complexity, reason))
    return found


def main(argv: list[str]) -> int:
    args = [a for a in argv if a != "--list"]
    root = Path(args[0]) if args else Path(__file__).resolve().parents[1]
    found = offenders(root)
    if "--list" in argv:
        for path, line, name, cc, reason in sorted(found, key=lambda f: -f[3]):
            print(f"{cc:3d} {path}:{line} {name}  {reason or '(no comment)'}")
        return 0
    bad = [f for f in found if f[4] is None]
    for path, line, name, cc, _ in bad:
        print(f"{path}:{line} {name} has complexity {cc} (> {LIMIT}): split it, or say why with '{MARK} ...'")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
