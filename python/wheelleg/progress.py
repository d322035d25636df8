"""A tiny text progress bar for the command line (no third-party dependency)."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["ProgressBar", "is_terminal"]


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an open terminal, where a bar redrawn with ``\\r`` belongs.

    A file, a pipe or a closed stream is not: a log would get one line per redraw.
    """
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed file
        return False


class ProgressBar:
    """A one-line progress bar redrawn in place with carriage returns.

    It draws only when ``total`` is known (> 0) and redraws at most once per per-mille step, so a
    long video costs at most ~1000 writes. Use it as a context manager, or call :meth:`close`.
    """

    def __init__(
        self, total: int | None, *, stream: TextIO | None = None, width: int = 30, label: str = ""
    ) -> None:
        self.total = total if total is not None and total > 0 else None
        self.count = 0
        self.stream = sys.stderr if stream is None else stream
        self.width = max(1, width)
        self.label = label
        self._last_step = -1
        self._drawn = False

    @property
    def enabled(self) -> bool:
        """Whether the bar draws at all (the total is known)."""
        return self.total is not None

    def render(self) -> str:
        """The bar's text for the current count, e.g. ``label [#####.....]  50/100  50%``."""
        if self.total is None:
            return ""
        done = min(self.count, self.total)
        filled = self.width * done // self.total
        bar = "#" * filled + "." * (self.width - filled)
        percent = 100 * done // self.total
        digits = len(str(self.total))
        prefix = f"{self.label} " if self.label else ""
        return f"{prefix}[{bar}] {done:>{digits}}/{self.total} {percent:3d}%"

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` items and redraw when the bar visibly changed."""
        self.count += n
        if self.total is None:
            return
        step = 1000 * min(self.count, self.total) // self.total
        if step != self._last_step:
            self._last_step = step
            self.stream.write("\r" + self.render())
            self.stream.flush()
            self._drawn = True

    def clear(self) -> None:
        """Erase the bar's line so that other output can be printed; the next update redraws."""
        if self._drawn:
            self.stream.write("\r" + " " * len(self.render()) + "\r")
            self.stream.flush()
            self._drawn = False
            self._last_step = -1

    def close(self) -> None:
        """End the bar's line (if anything was drawn)."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
