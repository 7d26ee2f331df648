"""The options of ``huron-data view`` (:func:`huron_data.viewers.rerun.run_view`), declared once
(:mod:`huron_data.options`): what to show (the episodes and the :class:`~huron_data.viewers.window.SceneWindow`
every viewer shares) and how (where the recording goes, the ports, the workers).

Nothing here imports Rerun, numpy or pyarrow: the command line builds ``--help`` from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from huron_data.options import Choice, option
from huron_data.stage import how
from huron_data.viewers.window import SceneWindow, is_whole

MAX_PORT = 65535


class Sink(Choice):
    """Where a view goes: a desktop viewer, a saved ``.rrd`` recording, or the web viewer on localhost."""

    SPAWN = "spawn"
    SAVE = "save"
    WEB = "web"


@dataclass(frozen=True)
class ViewOptions(SceneWindow):
    """What to show: ``episodes`` (default: the current episode of ``chain``) and the scene window
    (:class:`~huron_data.viewers.window.SceneWindow`: the chained pair, ``[start_s, end_s)``, ``images``,
    ``trail_s``, ``panorama``).

    How: ``sink`` ``spawn`` (a desktop viewer on ``port``), ``save`` (``out``: a ``.rrd`` file for one episode,
    a directory of ``<episode>.rrd`` for several) or ``web`` (the web viewer on ``web_port``, data on ``port``,
    loopback only); ``workers`` episodes at once."""

    episodes: tuple[str, ...] = option(
        (),
        flag="--episode",
        multiple=True,
        metavar="E",
        help="Episode to view; repeat for several (one recording each). Default: the chain's current episode.",
    )
    sink: Sink = how(Sink.SAVE)
    out: Path | None = how(
        None,
        flag="--output",
        short="-o",
        metavar="PATH",
        help="Save a recording: FILE.rrd (one episode) or a directory of <episode>.rrd (several).",
    )
    port: int = how(9876, minimum=1, maximum=MAX_PORT, help="Port of the viewer's data (gRPC) server.")
    web_port: int = how(9090, minimum=1, maximum=MAX_PORT, help="Port of the web viewer page (--web).")
    workers: int = how(1, short="-j", minimum=1, help="Episodes logged at once (saving several).")

    def __post_init__(self) -> None:
        if isinstance(self.episodes, str):
            object.__setattr__(self, "episodes", (self.episodes,))
        object.__setattr__(self, "episodes", tuple(self.episodes))
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))
        super().__post_init__()

    def validate(self) -> None:
        if not all(isinstance(e, str) and e for e in self.episodes):
            self.fail("episodes", f"must be episode ids, not {self.episodes!r}")
        if not self.episodes and self.chain is None:
            self.fail("episodes", "name at least one episode to view (or a chain, whose current episode is shown)")
        super().validate()
        if self.sink == Sink.SAVE and self.out is None:
            self.fail("out", "saving needs a .rrd file (one episode) or a directory (several episodes)")
        if self.sink == Sink.SAVE and len(self.episodes) > 1 and self.out is not None and self.out.suffix == ".rrd":
            self.fail(
                "out",
                f"{len(self.episodes)} episodes are saved one .rrd each into a directory; "
                f"give a directory, not {self.out}",
            )
        for name in ("port", "web_port"):
            value = getattr(self, name)
            if not is_whole(value) or not 1 <= value <= MAX_PORT:
                self.fail(name, f"must be a TCP port in 1..{MAX_PORT}, not {value!r}")
        if self.sink == Sink.WEB and self.port == self.web_port:
            self.fail("web_port", f"must differ from port ({self.port}): one serves the page, the other the data")
        if not is_whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")


__all__ = ["Sink", "ViewOptions"]
