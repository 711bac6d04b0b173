"""The paper's Fig. 11 (depth image, occupancy map, overlay on the camera image) of a live run's frames.

:class:`LiveFigures` listens to the loop's events (:class:`~hrieval.live.loop.LiveEvent`) and draws, with
:meth:`hrieval.live.perception_scene.PerceptionScene.write_figure` (which is
:func:`hrieval.perception.fig11.write_frame_figure`), the frame the scene held at that moment:

- ``plan000``: the frame the run's first plan was made from (its ``execute`` event, or its ``plan`` event
  when it was not executed: the loop plans on the latest frame and planning costs no scene time);
- ``planNNN``: with ``every=N`` also every N-th plan's frame the same way;
- ``stopNNN_K``: the frame on which the person stepped into the move of plan NNN (its ``stop`` event; K
  counts the stops of that plan);
- ``last``: the run's last frame (:meth:`LiveFigures.finish`).

Only the perception inputs have frames: a scene without ``write_figure`` (the ground truth) is refused.
Drawing takes about a second of wall time per figure (matplotlib); with the simulated clock it costs no
scene time, with the wall clock (``realtime``) the loop waits meanwhile.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hrieval.errors import HrievalError

if TYPE_CHECKING:
    from hrieval.live.loop import LiveEvent
    from hrieval.perception.fig11 import FrameFigure


class LiveFigures:
    """Fig. 11 of the frames of one live run into ``out_dir`` (``fig11_<label>_<which>.png``).

    Args:
        scene: the loop's scene source (a :class:`~hrieval.live.perception_scene.PerceptionScene`).
        out_dir: folder for the PNG files (created).
        label: what the files and titles are named after (e.g. ``E2-RRTConnect-depth``).
        every: also draw every ``every``-th plan's frame (0: only the first plan's).
        on_event: the next listener; every event is handed on to it.
    """

    def __init__(
        self,
        scene: Any,
        out_dir: str | Path,
        *,
        label: str = "live",
        every: int = 0,
        on_event: Callable[[LiveEvent], None] | None = None,
    ) -> None:
        if not callable(getattr(scene, "write_figure", None)):
            raise HrievalError(
                f"Fig. 11 draws the perception's frames; the {getattr(scene, 'input', 'given')} scene has none "
                "(use a depth, pointcloud or raw_pointcloud input)"
            )
        if isinstance(every, bool) or not isinstance(every, int) or every < 0:
            raise HrievalError(f"the figure interval must be a whole number of plans >= 0; got {every!r}")
        self.scene = scene
        self.out_dir = Path(out_dir)
        try:  # before the run: a folder that cannot be made is refused before the first plan
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise HrievalError(
                f"cannot create the figure folder {out_dir} ({exc.strerror}); give a writable one"
            ) from exc
        self.label = label
        self.every = every
        self.on_event = on_event
        self.written: list[FrameFigure] = []
        """The figures written so far, in order."""
        self._drawn: set[int] = set()  # plans whose frame is drawn
        self._stops: dict[int, int] = {}  # plan -> stops drawn

    def __call__(self, event: LiveEvent) -> None:
        kind, data = event.kind, event.data
        if kind == "execute":
            self._plan_frame(int(data["sequence"]))
        elif kind == "plan" and data["record"].outcome == "not_executed":
            self._plan_frame(int(data["record"].sequence))
        elif kind == "stop":
            seq = int(data["sequence"])
            k = self._stops.get(seq, 0) + 1
            self._stops[seq] = k
            self._write(f"stop{seq:03d}_{k}", f"the frame that stopped plan {seq}")
        if self.on_event is not None:
            self.on_event(event)

    def _plan_frame(self, sequence: int) -> None:
        if sequence in self._drawn:
            return
        first = not self._drawn
        if first or (self.every and sequence % self.every == 0):
            self._drawn.add(sequence)
            self._write(f"plan{sequence:03d}", f"the frame plan {sequence} was made from")

    def finish(self) -> FrameFigure | None:
        """Draw the run's last frame (None when no frame arrived)."""
        return self._write("last", "the run's last frame")

    def _write(self, which: str, what: str) -> FrameFigure | None:
        path = self.out_dir / f"fig11_{self.label}_{which}"
        try:
            fig = self.scene.write_figure(path, title=f"{self.label}: {what}")
        except OSError as exc:
            raise HrievalError(f"cannot write Fig. 11 to {path}.png ({exc.strerror}); give a writable folder") from exc
        if fig is not None:
            self.written.append(fig)
        return fig
