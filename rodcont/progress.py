"""Progress of long work: a live line on a terminal, plain log lines otherwise.

:class:`RunProgress` follows a run's branches (it is the ``listener`` of a
:class:`~rodcont.results.ResultWriter`): on a terminal one line per branch, rewritten in place
while the branch grows and kept when it ends; elsewhere a log line per branch every
``interval`` seconds. :class:`SweepProgress` does the same for the runs of a sweep. The CLI's
``-q`` uses neither.
"""

from __future__ import annotations

import logging
import shutil
import sys
import time
from typing import IO, Any

log = logging.getLogger("rodcont.progress")


class LiveLine:
    """The last line of a terminal stream, rewritten in place; log records printed through
    :class:`LiveLogHandler` appear above it."""

    def __init__(self, stream: IO[str] | None = None):
        self.stream = stream or sys.stderr
        self.text = ""

    def _write(self, s: str) -> None:
        try:
            self.stream.write(s)
            self.stream.flush()
        except (OSError, ValueError):  # closed or broken stream: progress is not worth a crash
            pass

    def show(self, text: str) -> None:
        width = shutil.get_terminal_size((100, 20)).columns - 1
        self.text = text if len(text) <= width else text[: width - 1] + "…"
        self._write("\r\033[K" + self.text)

    def clear(self) -> None:
        if self.text:
            self._write("\r\033[K")

    def redraw(self) -> None:
        if self.text:
            self._write(self.text)

    def keep(self, text: str) -> None:
        """Write ``text`` as a finished line; the live line is empty afterwards."""
        self._write("\r\033[K" + text + "\n")
        self.text = ""


class LiveLogHandler(logging.StreamHandler):
    """A stream handler that lifts the live line out of the way of each record."""

    def __init__(self, live: LiveLine):
        super().__init__(live.stream)
        self.live = live

    def emit(self, record: logging.LogRecord) -> None:
        self.live.clear()
        super().emit(record)
        self.live.redraw()


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _clock(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class RunProgress:
    """Listener of a run's :class:`~rodcont.results.ResultWriter`: where each branch is.

    Parameters
    ----------
    live
        The terminal line, or None for plain log lines.
    monitor
        The monitor shown beside the continuation parameter (default: the first one).
    interval
        Seconds between log lines of a branch when not on a terminal (the terminal line is
        redrawn at most every 0.1 s).
    """

    def __init__(
        self, live: LiveLine | None = None, monitor: str | None = None, interval: float = 5.0
    ):
        self.live, self.monitor, self.interval = live, monitor, interval
        self._state: dict[int, dict[str, Any]] = {}

    def __call__(self, event: str, br, pt=None) -> None:
        now = time.perf_counter()
        if event == "open":
            self._state[br.id] = {
                "n": 0,
                "labels": [],
                "pt": None,
                "shown": now,
                "t0": now,
                "first": None,
            }
            return
        st = self._state.get(br.id)
        if st is None:
            return
        if event == "point":
            st["n"] += 1
            st["pt"] = pt
            if st["first"] is None:
                st["first"] = pt.params.get(br.parameter)
        elif event == "special":
            st["labels"].append(pt.label)
        if event == "close":
            self._state.pop(br.id)
            if self.live is not None:
                self.live.keep(self._line(br, st, final=True))
            return
        due = now - st["shown"] >= (0.1 if self.live is not None else self.interval)
        if due or (event == "special" and self.live is not None):
            st["shown"] = now
            if self.live is not None:
                self.live.show(self._line(br, st))
            else:
                log.info("%s", self._line(br, st))

    def _line(self, br, st: dict, final: bool = False) -> str:
        head = f"branch {br.id}" + (f" (from {br.parent})" if br.parent else "")
        pt = st["pt"]
        where = ""
        if pt is not None:
            par = pt.params.get(br.parameter)
            mon = (
                self.monitor
                if self.monitor in {**pt.params, **pt.monitors}
                else next(iter(pt.monitors), None)
            )
            if final and st["first"] is not None:
                where = f", {br.parameter} {_fmt(st['first'])} → {_fmt(par)}"
            else:
                where = f", {br.parameter} = {_fmt(par)}"
            if mon is not None and not final:
                where += f", {mon} = {_fmt({**pt.params, **pt.monitors}[mon])}"
        labels = f" [{' '.join(st['labels'])}]" if st["labels"] else ""
        tail = f", stopped: {br.stop_reason}" if final and br.stop_reason else ""
        elapsed = f" ({time.perf_counter() - st['t0']:.1f} s)"
        return f"{head}: {st['n']} points{where}{labels}{tail}{elapsed}"


class SweepProgress:
    """Runs done / running / failed and the elapsed time of a sweep.

    Called as ``progress(counts, elapsed)`` by :func:`rodcont.sweep.run_sweep`; on a
    terminal the line is rewritten (at most every 0.5 s), otherwise a log line is written
    whenever a count changes and every ``interval`` seconds."""

    def __init__(self, live: LiveLine | None = None, interval: float = 30.0):
        self.live, self.interval = live, interval
        self._last: tuple | None = None
        self._shown = -1e9

    @staticmethod
    def line(c: dict[str, int], elapsed: float) -> str:
        done = c["ok"] + c["failed"]
        extra = f", {c['interrupted']} interrupted" if c["interrupted"] else ""
        return (
            f"sweep: {done}/{c['total']} done, {c['running']} running, {c['failed']} "
            f"failed{extra}, {_clock(elapsed)} elapsed"
        )

    def __call__(self, counts: dict[str, int], elapsed: float) -> None:
        key = tuple(sorted(counts.items()))
        now = time.perf_counter()
        if self.live is not None:
            if key != self._last or now - self._shown >= 0.5:
                self.live.show(self.line(counts, elapsed))
                self._shown = now
        elif key != self._last or now - self._shown >= self.interval:
            log.info("%s", self.line(counts, elapsed))
            self._shown = now
        self._last = key

    def finish(self, counts: dict[str, int], elapsed: float) -> None:
        if self.live is not None:
            self.live.keep(self.line(counts, elapsed))
        else:
            log.info("%s", self.line(counts, elapsed))
