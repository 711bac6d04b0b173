"""The CI check .ci/check_private.py: a private name of one package used by another package or a test is found."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / ".ci" / "check_private.py"


@pytest.fixture(scope="module")
def check():
    spec = importlib.util.spec_from_file_location("check_private", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_private"] = module
    spec.loader.exec_module(module)
    return module.check


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


OWNER = """
class Context:
    def __init__(self):
        self._ik = 1

    def _diagnose(self):
        return ""


def _helper():
    return 0
"""


def test_private_names_used_across_packages_or_by_tests_are_found(tmp_path, check):
    root = _tree(
        tmp_path,
        {
            "src/hrieval/__init__.py": "",
            "src/hrieval/planning/__init__.py": "",
            "src/hrieval/planning/backend.py": OWNER,
            "src/hrieval/planning/other.py": "def f(c):\n    return c._ik + c._diagnose()\n",  # its own package
            "src/hrieval/campaign/__init__.py": "",
            "src/hrieval/campaign/worker.py": "def f(c):\n    return c._ik\n",
            "src/hrieval/live/__init__.py": "",
            "src/hrieval/live/loop.py": "import sys\n\n\ndef f(c):\n"
            "    return getattr(c, '_diagnose'), sys._getframe\n",
            "tests/test_x.py": "from hrieval.planning.backend import _helper\nimport hrieval.metrics._validate\n",
        },
    )
    problems = sorted(check(root))
    assert problems == [
        "src/hrieval/campaign/worker.py:2: uses ._ik, private to hrieval.planning",
        "src/hrieval/live/loop.py:5: uses the attribute '_diagnose', private to hrieval.planning",
        "tests/test_x.py:1: imports the private name _helper from hrieval.planning.backend (hrieval.planning)",
        "tests/test_x.py:2: imports the private module hrieval.metrics._validate",
    ]  # a library's private (sys._getframe) and a package's own privates are not its business


def test_a_clean_tree_passes(tmp_path, check):
    root = _tree(
        tmp_path,
        {
            "src/hrieval/__init__.py": "",
            "src/hrieval/planning/__init__.py": "",
            "src/hrieval/planning/backend.py": OWNER,
            "tests/test_y.py": "class Fake:\n    def __init__(self):\n        self._ik = 2\n\n\ndef test():\n"
            "    assert Fake()._ik == 2\n",  # a test's own private attribute
        },
    )
    assert check(root) == []
