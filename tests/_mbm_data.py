"""Where the MotionBenchMaker data of the tests lives (../shared/data/mbm beside the repository)."""

from __future__ import annotations

import tarfile
from functools import cache
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[1]
#: ../shared/data/mbm beside the repository (a worktree under /work/wt/<name> looks one level further up).
MBM = next(
    (
        p / "shared" / "data" / "mbm"
        for p in (_REPO.parent, _REPO.parent.parent)
        if (p / "shared" / "data" / "mbm").is_dir()
    ),
    _REPO.parent / "shared" / "data" / "mbm",
)
SCENARIOS = ("table_pick", "table_under_pick", "box", "bookshelf_small", "bookshelf_tall", "bookshelf_thin", "cage")


def robot_dir(robot: str) -> Path:
    d = MBM / robot
    if not (d / f"{robot}.urdf").is_file():
        pytest.skip(f"MotionBenchMaker data not found at {d} (VAMP's resources/{robot}; docs/robots.md)")
    return d


@cache
def problem_texts(robot: str, index: int = 1) -> dict[str, tuple[str, str]]:
    """scenario -> (scene YAML text, request YAML text) of problem ``index`` of every scenario."""
    out = {}
    with tarfile.open(robot_dir(robot) / "problems.tar.bz2") as tar:
        for scenario in SCENARIOS:
            base = f"problems/{scenario}_{robot}"
            out[scenario] = tuple(
                tar.extractfile(f"{base}/{kind}{index:04d}.yaml").read().decode() for kind in ("scene", "request")
            )
    return out
