"""SIGINT/SIGTERM as a flag, for processes that run rclpy with its own signal handlers off.

rclpy's handlers shut the context down from inside the signal handler and raise
``KeyboardInterrupt`` wherever the main thread happens to be, so whatever the process does on
its way out (a summary logged, a node destroyed, a bag closed) runs on a dead context (``Failed
to publish log message to rosout: publisher's context is invalid``) or is cut by a traceback.
With ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)`` and a :class:`StopFlag`, a
signal only sets the flag; the loop that polls it closes in order, then shuts the context down.

That last part, the middleware's teardown (an executor shut down, a node destroyed, a context
shut down), can wait on DDS threads for as long as they take. :func:`bounded_teardown` runs it in a
thread and gives up after a time limit, so that a process whose own work is done (its data
written and closed) ends on time whatever the middleware does; :func:`end_now` then ends it
without the interpreter's own teardown, which would wait on the same objects.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import os
import signal
import sys
import threading
import time
from typing import Any, Final, NoReturn, Optional

from pam_interfaces.runtime.discovery import release_claims

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
TEARDOWN_LIMIT_S: Final[float] = 5.0
"""Longest wait [s] for the middleware's teardown once a process's own work is done."""


class StopFlag:
    """Counts SIGINT/SIGTERM from the moment it is made until :meth:`restore`.

    Attributes
    ----------
    signal : int or None
        The first stop signal received.
    count : int
        Stop signals received so far (a second one asks to end at once).
    wall_ns : int or None
        ``time.time_ns()`` [ns] when the first one was handled.
    """

    def __init__(self) -> None:
        self.signal: Optional[int] = None
        self.count = 0
        self.wall_ns: Optional[int] = None
        self._previous = {s: signal.signal(s, self._handle) for s in STOP_SIGNALS}
        # a parent may start this process with the signals blocked (pam-arm up does), so that a
        # stop during its imports waits for this flag instead of a KeyboardInterrupt traceback
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)

    def _handle(self, signum: int, _frame: Any) -> None:
        if self.signal is None:
            self.signal, self.wall_ns = signum, time.time_ns()
        self.count += 1

    @property
    def name(self) -> str:
        """``SIGINT`` or ``SIGTERM`` (empty before a signal)."""
        return signal.Signals(self.signal).name if self.signal is not None else ""

    def restore(self) -> None:
        """Reinstall the handlers that were there before."""
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def ignore(self) -> None:
        """Ignore further stop signals, for a process on its way out.

        Python puts its own handlers back to the default at exit, so a late Ctrl-C would still kill
        the interpreter's teardown.
        """
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)


def bounded_teardown(steps: Sequence[Callable[[], object]], limit_s: float = TEARDOWN_LIMIT_S) -> bool:
    """Run ``steps`` in order in a daemon thread; return whether they all ended within ``limit_s`` [s].

    A step that raises ends only itself (the next one runs). Where they did not end in time the
    thread is left to the process's end (:func:`end_now`).
    """
    done = threading.Event()

    def run() -> None:
        for step in steps:
            try:
                step()
            except Exception:  # noqa: BLE001, S110 - on the way out: the next step must still run
                pass
        done.set()

    threading.Thread(target=run, name="teardown", daemon=True).start()
    return done.wait(limit_s)


def end_now(code: int) -> NoReturn:
    """End the process with exit status ``code`` at once, after flushing stdout and stderr.

    For a process whose middleware teardown did not end (:func:`bounded_teardown`): the
    interpreter's own exit would wait on the same objects. Its participant ids are given back
    first (:func:`~pam_interfaces.runtime.discovery.release_claims`, otherwise an ``atexit`` job).
    """
    release_claims()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more can be said
            pass
    os._exit(code)
