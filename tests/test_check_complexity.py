"""The CI check .ci/check_complexity.py: a function above complexity 15 needs a split or a '# complexity:' reason."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / ".ci" / "check_complexity.py"


@pytest.fixture(scope="module")
def module():
    spec = importlib.util.spec_from_file_location("check_complexity", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["check_complexity"] = mod
    spec.loader.exec_module(mod)
    return mod


def _branchy(name: str, n: int, comment: str = "", method: bool = False) -> str:
    pad = "    " if method else ""
    args = "self, x" if method else "x"
    body = "".join(f"{pad}    if x == {i}:\n{pad}        return {i}\n" for i in range(n))
    return f'{pad}def {name}({args}):\n{pad}    """Doc."""{comment}\n{body}{pad}    return -1\n'


def _write(root: Path, text: str) -> Path:
    (root / "src" / "pkg").mkdir(parents=True)
    (root / "src" / "pkg" / "m.py").write_text(text)
    return root


def test_a_function_above_the_limit_without_a_reason_fails(module, tmp_path, capsys):
    root = _write(tmp_path, _branchy("small", 14) + _branchy("big", 16))
    assert module.main([str(root)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out == ["src/pkg/m.py:32 big has complexity 17 (> 15): split it, or say why with '# complexity: ...'"]


def test_a_reason_in_the_header_lets_it_pass(module, tmp_path):
    root = _write(tmp_path, _branchy("big", 16, comment="  # complexity: one table of cases"))
    assert module.main([str(root)]) == 0
    [(path, line, name, cc, reason)] = module.offenders(root)
    assert (name, cc, reason) == ("big", 17, "one table of cases")


def test_methods_are_checked_once_with_their_class_name(module, tmp_path, capsys):
    root = _write(tmp_path, "class C:\n" + _branchy("big", 20, method=True))
    assert module.main([str(root)]) == 1
    assert capsys.readouterr().out.count("C.big has complexity 21") == 1


def test_a_comment_in_the_body_does_not_count(module, tmp_path):
    text = _branchy("big", 16).replace("    return -1\n", "    # complexity: too late\n    return -1\n")
    assert module.main([str(_write(tmp_path, text))]) == 1
