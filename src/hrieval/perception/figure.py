"""The stage-time figure (like the paper's Fig. 9): median time per stage with its 95th percentile, one
panel per run (e.g. the depth and the point-cloud input), written as PNG and SVG. matplotlib (Agg) only.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hrieval.perception.sense import SenseReport

#: The paper's PCL stage times, ms (Fig. 9), shown for reference on point-cloud panels.
PAPER_PCL_MS = {"crop box": 2.05, "type conversion": 32.43, "voxel grid": 286.65}


def write_stage_figure(reports: Sequence[SenseReport], path: str | Path, *, paper: bool = True) -> list[Path]:
    """Write ``path`` with suffixes .png and .svg; returns the two paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, axes = plt.subplots(1, len(reports), figsize=(5.2 * len(reports), 3.8), squeeze=False)
    for ax, rep in zip(axes[0], reports, strict=True):
        stages = [s for s in rep.stages if s.stage != "total"]
        names = [s.stage for s in stages]
        med = [s.median_ms for s in stages]
        err = [max(s.p95_ms - s.median_ms, 0.0) for s in stages]
        ax.barh(names, med, xerr=[[0] * len(err), err], color="#4c72b0", capsize=3, label="median (bar to p95)")
        if paper and rep.input == "pointcloud":
            ax.barh(list(PAPER_PCL_MS), list(PAPER_PCL_MS.values()), color="#dd8452", alpha=0.7, label="paper (PCL)")
            ax.set_xscale("log")
        ax.invert_yaxis()
        ax.set_xlabel("time per frame (ms)")
        ax.set_title(f"{rep.input}: {rep.update_rate_hz:.0f} Hz ({rep.source})", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    out = [path.with_suffix(".png"), path.with_suffix(".svg")]
    path.parent.mkdir(parents=True, exist_ok=True)
    for p in out:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    return out
