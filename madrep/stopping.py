"""Stopping is a feature: SIGINT / SIGTERM finish the current update, write a checkpoint and exit 130 / 143.

Every long command (trainers, agents, learning collectors) runs its loop inside :class:`GracefulStop`
and asks it, once per update, whether to checkpoint and whether to stop::

    with GracefulStop(every_s=config.checkpoint_every) as stop:
        for step in range(start + 1, total + 1):
            update()
            if stop.checkpoint_due(step == total):
                save_checkpoint(step)        # atomic (madrep.atomic / RunDir.save_checkpoint)
            stop.raise_if_requested(step, total, save_checkpoint)

- The first signal only sets a flag: the update in progress finishes, ``raise_if_requested`` writes a
  checkpoint of that step and raises :class:`Stopped`; the CLI prints
  ``stopped at step N of M; continue with --resume`` and exits 128 + the signal number.
- A second signal stops at once (``SystemExit`` from the handler): the last checkpoint on disk is
  whole, because checkpoints are renamed into place.
- Checkpoints are due every ``every_s`` seconds of wall clock (``checkpoint_option``, declared here
  once), so their cost is a fixed fraction of a run whatever the speed of its steps.
"""
from __future__ import annotations

import signal
import threading
import time
from typing import Any, Callable

from madrep.config import option

CHECKPOINT_EVERY_HELP = ("Seconds between resumable checkpoints (written atomically; a stopped or killed run "
                         "continues from the last one with --resume).")


def checkpoint_option(default: float = 60.0) -> Any:
    """The ``--checkpoint-every`` field (seconds) of every resumable command, declared once."""
    return option(default, CHECKPOINT_EVERY_HELP, minimum=0.0)


class Stopped(Exception):
    """A run stopped on a signal after writing its checkpoint; ``madrep.cli.main`` turns it into one line
    and exit status 128 + ``signum``."""

    def __init__(self, step: int, total: int, signum: int, what: str = "step") -> None:
        self.step, self.total, self.signum, self.what = int(step), int(total), int(signum), what
        super().__init__(f"stopped at {what} {self.step} of {self.total}; continue with --resume")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class GracefulStop:
    """Context manager: SIGINT / SIGTERM handlers for one long loop (module docstring).

    Outside the main thread (where Python cannot install handlers) it installs nothing and only keeps the
    checkpoint clock. ``every_s <= 0`` checkpoints only at the end and on a stop.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, every_s: float = 60.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.every_s, self.clock = float(every_s), clock
        self.signum: int | None = None
        self._old: dict[int, Any] = {}
        self._last = clock()

    # -- signals
    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # second signal: stop now, the last checkpoint on disk stays whole
            raise SystemExit(128 + signum)
        self.signum = signum

    def __enter__(self) -> "GracefulStop":
        self._last = self.clock()
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    @property
    def requested(self) -> bool:
        """A signal arrived: finish the current update, checkpoint, stop."""
        return self.signum is not None

    # -- checkpoints
    def checkpoint_due(self, final: bool = False) -> bool:
        """True at the end, on a stop, and when ``every_s`` seconds passed since the last checkpoint (then the clock restarts)."""
        now = self.clock()
        if final or self.requested or (self.every_s > 0 and now - self._last >= self.every_s):
            self._last = now
            return True
        return False

    def raise_if_requested(self, step: int, total: int, save: Callable[[int], None] | None = None, what: str = "step") -> None:
        """After an update: on a pending signal, write the checkpoint of ``step`` (when ``save`` is given) and raise :class:`Stopped`."""
        if self.signum is None:
            return
        if save is not None:
            save(step)
        raise Stopped(step, total, self.signum, what)
