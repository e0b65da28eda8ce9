"""Progress of a long job, on a terminal or in a log.

On a terminal a progress bar (tqdm) redraws in place. When the output is not a terminal
(``make run > log 2>&1``, CI, a batch job) a bar would write nothing readable until the end,
so the job prints a plain line every ``interval`` seconds instead::

    train: 1,200,000/5,000,000 steps (24%), 8,100 steps/s, 7 min 49 s left; eval itae 158.5

and one when it ends. Both go to stderr, so that a command's stdout (JSON, a summary) stays
clean.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_duration"]

LOG_INTERVAL = 30.0  # s between plain lines in a log


def format_duration(seconds: float) -> str:
    """``"7 min 49 s"``, ``"1 h 05 min"``, ``"12 s"``."""
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, s = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {s} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Progress:
    """``update(n)``, ``note(text)``, ``close()``; a bar on a terminal, lines in a log.

    Parameters
    ----------
    total : int
        Units of work in the job, in the unit the job's budget counts (a training run: control
        steps, up to the step it ends at, see :func:`agents.hyperparams.steps_run`).
    desc : str
        What the job is (the line's first word).
    unit : str
        What a unit is ("steps": control steps of dt = 0.05 s, whatever the action repeat;
        "episodes").
    enabled : bool
        False: show nothing.
    stream : file, optional
        Where to write; stderr by default. Its ``isatty()`` chooses bar or lines.
    interval : float
        Seconds between plain lines.
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str,
        *,
        enabled: bool = True,
        stream=None,
        interval: float = LOG_INTERVAL,
        initial: int = 0,
        clock=time.monotonic,
    ):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.done = self.start = int(initial)
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.interval = float(interval)
        self._clock = clock
        self._t0 = self._last = clock()
        self._note = ""
        self._bar = None
        if enabled and _isatty(self.stream):
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=self.total, initial=self.done, desc=desc, unit=unit, file=self.stream
            )

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.set(self.done + n)

    def set(self, done: int) -> None:
        """``done`` units done in all."""
        done = int(done)
        if self._bar is not None:
            self._bar.update(done - self.done)
        self.done = done
        if self.enabled and self._bar is None and self._clock() - self._last >= self.interval:
            self._line()

    def message(self, text: str) -> None:
        """Print ``text`` once, on a line of its own (above the bar on a terminal)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def note(self, text: str) -> None:
        """What the job is doing or found last (shown after the figures)."""
        self._note = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def line(self) -> str:
        """The plain line for the present state."""
        elapsed = self._clock() - self._t0
        rate = (self.done - self.start) / elapsed if elapsed > 0 else 0.0
        share = f" ({100 * self.done / self.total:.0f}%)" if self.total else ""
        text = f"{self.desc}: {self.done:,}/{self.total:,} {self.unit}{share}"
        if rate > 0:
            text += f", {rate:,.1f} {self.unit}/s" if rate < 100 else f", {rate:,.0f} {self.unit}/s"
            if self.done < self.total:
                text += f", {format_duration((self.total - self.done) / rate)} left"
            else:
                text += f", done in {format_duration(elapsed)}"
        elif elapsed >= 1:  # nothing done yet: how long it has run
            text += f", {format_duration(elapsed)} in"
        if self._note:
            text += f"; {self._note}"
        return text

    def _line(self) -> None:
        print(self.line(), file=self.stream, flush=True)
        self._last = self._clock()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled:
            self._line()
        self.enabled = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
