"""The runtime every pam_arm node shares: executor loop, exit codes, steady clock.

:func:`run_node` is the body of every node's ``main()``: it turns an invalid
parameter into one clear line on stderr and exit code 2 *before* the node creates
any publisher (destroying the part of the node its constructor had built), checks the
node's peers for incompatible QoS and types from the graph instead of rclpy's
per-endpoint event handlers (:mod:`pam_interfaces.runtime.endpoint_watch`), moves every
object that exists once the node is built into the garbage
collector's permanent generation (``gc.freeze``), requests the node's ``realtime_priority``
(:mod:`pam_interfaces.runtime.scheduling`), or else, for a node with per-period work, a short time
slice (:mod:`pam_interfaces.runtime.latency`), turns the
node's per-period entities apart from its housekeeping (:class:`~pam_interfaces.runtime.step_loop.StepLoop`
over a ``SingleThreadedExecutor``), survives a callback that raises
(logged rate-limited, that message dropped), and shuts down cleanly on
SIGINT/SIGTERM or when the node says it has finished (:class:`ManagedNode`). rclpy's own signal
handlers are off: a signal only sets a :class:`~pam_interfaces.runtime.stop_signal.StopFlag`, so the node's
``close`` (its outputs made safe, its summary logged) and ``destroy_node`` run on a live context and
the context is shut down last; a second signal during that close changes nothing (no
``KeyboardInterrupt`` traceback, no ``Failed to publish log message to rosout``). The middleware
teardown after ``close`` (``destroy_node``, the context's shutdown) gets at most
:data:`~pam_interfaces.runtime.stop_signal.TEARDOWN_LIMIT_S`: where it takes longer, the node says
so in one line and exits with its status without it.

rclpy is imported lazily (inside :func:`run_node`), so this module imports without ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import contextlib
import gc
import sys
import time
from typing import Any, Final, Protocol

from pam_interfaces.params import PRIORITY_PARAMETER
from pam_interfaces.runtime.discovery import use_discovery_profile
from pam_interfaces.runtime.endpoint_watch import watch_endpoints
from pam_interfaces.runtime.latency import request_slice
from pam_interfaces.runtime.rate_limit import RateLimiter
from pam_interfaces.runtime.scheduling import request_fifo
from pam_interfaces.runtime.step_loop import StepLoop
from pam_interfaces.runtime.stop_signal import TEARDOWN_LIMIT_S, StopFlag, bounded_teardown, end_now

__all__ = [
    "EXIT_FAILURE",
    "EXIT_INVALID",
    "EXIT_OK",
    "ManagedNode",
    "run_node",
    "steady_clock",
]

EXIT_OK: Final[int] = 0
EXIT_FAILURE: Final[int] = 1
"""A node failed while running (e.g. a hardware backend raised)."""
EXIT_INVALID: Final[int] = 2
"""Invalid parameter or configuration at start (same code as ``pam-arm``'s invalid config)."""

_SLEEP_POLL_S: Final[float] = 0.1
_LINGER_S: Final[float] = 3.0
"""A node that finished serves its readers up to this long [s] until every one acknowledged its
publishers' samples: a recorder that fell behind is repaired from the writers' history, which goes
with the process (``test_record_load``). A reader that died without leaving keeps it that long."""
_LINGER_MIN_S: Final[float] = 0.2
"""... and at least this long [s], for the best-effort samples (``/clock``), which nothing acknowledges."""
_ACK_POLL_S: Final[float] = 0.02


def steady_clock() -> float:
    """Seconds of the monotonic clock used by watchdogs and pacing (never jumps).

    Returns
    -------
    float
        ``time.monotonic()`` [s]; only differences are meaningful.
    """
    return time.monotonic()


def _linger(node: Any, loop: StepLoop, stop: StopFlag) -> None:
    """Serve a finished node until its samples are acknowledged, a signal, or ``_LINGER_S`` (at least 0.2 s)."""
    import rclpy
    from rclpy.duration import Duration

    now = Duration(nanoseconds=0)
    pending = list(node.publishers)
    start = time.monotonic()
    while rclpy.ok() and stop.signal is None and time.monotonic() - start < _LINGER_S:
        pending = [pub for pub in pending if not pub.wait_for_all_acked(now)]
        if not pending and time.monotonic() - start >= _LINGER_MIN_S:
            return
        loop.turn(_ACK_POLL_S)


class ManagedNode(Protocol):
    """What :func:`run_node` needs from a node besides ``rclpy.node.Node``."""

    finished: bool
    """Set by the node when its work is done (e.g. the simulated duration is over)."""
    exit_code: int
    """Process exit code to return once ``finished`` (0 = success)."""

    def close(self) -> None:
        """Bring outputs to a safe state before the node is destroyed."""


def _startup_errors() -> tuple[type[BaseException], ...]:
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )

    # ValueError covers ParameterError, ConfigError and MessageError.
    return (ValueError, InvalidParameterTypeException, InvalidParameterValueException, ParameterException)


def _apply_priority(node: Any, per_period: bool) -> None:
    """Request the node's ``realtime_priority`` (if it declares one > 0) and log the outcome.

    Threads left at normal priority of a node with ``per_period`` work get a short time slice
    (:func:`~pam_interfaces.runtime.latency.request_slice`), logged once.
    """
    log = node.get_logger()
    priority = node.get_parameter(PRIORITY_PARAMETER).value if node.has_parameter(PRIORITY_PARAMETER) else 0
    if priority > 0:
        outcome = request_fifo(priority)
        (log.info if outcome.granted else log.warning)(outcome.message)
        if outcome.granted:
            return
    if per_period:
        log.info(request_slice().message)


def _dropped_reporter(node: Any) -> Callable[[Exception], None]:
    """Build a callback that logs an exception of a node callback, rate-limited (1/s): message dropped."""
    errors = RateLimiter(1.0)

    def dropped(exc: Exception) -> None:
        allowed, suppressed = errors.check(time.monotonic())
        if allowed:
            extra = f" ({suppressed} more suppressed)" if suppressed else ""
            node.get_logger().error(f"callback failed, message dropped: {type(exc).__name__}: {exc}{extra}")

    return dropped


def _build(node_class: type) -> Any:
    """Return ``node_class()``; where its constructor raises, destroy the part it had built first.

    An invalid parameter is found after the rclpy node exists (with its parameter services,
    rosout publisher and time source). Left to the collector, that node would be destroyed at
    interpreter exit, after the context is shut down; a middleware teardown in that order can
    hang (rclpy and launch report the same), and an exit that hangs is not "one line and exit 2".
    """
    node = node_class.__new__(node_class)
    try:
        node.__init__()
    except BaseException:
        with contextlib.suppress(Exception):  # it failed before rclpy's part was complete
            node.destroy_node()
        raise
    return node


def run_node(factory: type, name: str, args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build a node, spin it and shut down cleanly.

    Parameters
    ----------
    factory : type
        The node class (a ``rclpy.node.Node`` following :class:`ManagedNode`), built
        without arguments. It must validate every parameter before creating publishers,
        so that an invalid start moves nothing; what it had built is destroyed when it raises.
    name : str
        Node name used in the start-up error message.
    args : sequence of str, optional
        Command-line arguments (``--ros-args ...``); default ``sys.argv``.

    Returns
    -------
    int
        :data:`EXIT_INVALID` on invalid arguments, parameters or configuration, the node's
        ``exit_code`` when it finished, :data:`EXIT_OK` after SIGINT/SIGTERM.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.signals import SignalHandlerOptions

    use_discovery_profile()
    stop = StopFlag()
    try:
        rclpy.init(args=list(sys.argv if args is None else args), signal_handler_options=SignalHandlerOptions.NO)
    except rclpy_implementation.RCLError as exc:  # e.g. an unparsable -p override
        print(f"{name}: invalid command-line arguments: {exc}", file=sys.stderr, flush=True)
        return EXIT_INVALID
    node = loop = None
    code = EXIT_INVALID  # the status the teardown ends with, should it not end in time
    try:
        try:
            node = _build(factory)
        except _startup_errors() as exc:
            print(f"{name}: invalid parameter or configuration: {exc}", file=sys.stderr, flush=True)
            return EXIT_INVALID
        watch_endpoints(node)
        dropped = _dropped_reporter(node)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        loop = StepLoop(node, executor, dropped)  # per-period entities apart from the housekeeping
        # what exists now (modules, the node, its buffers) is moved out of the collector's
        # reach: a full collection over it took 38 ms (a slow machine), 8 periods at 200 Hz
        gc.freeze()
        _apply_priority(node, loop.lean)
        code = EXIT_OK
        try:
            while rclpy.ok() and not node.finished and stop.signal is None:
                try:
                    loop.turn(_SLEEP_POLL_S)
                except (KeyboardInterrupt, ExternalShutdownException):
                    raise
                except Exception as exc:  # noqa: BLE001 - a callback raised (e.g. rclpy's own
                    # time source on a /clock message with negative seconds): one bad message
                    # must not kill the node; its timers (watchdog) keep running
                    dropped(exc)
            if node.finished:
                _linger(node, loop, stop)
        except (KeyboardInterrupt, ExternalShutdownException):
            return EXIT_OK
        code = int(node.exit_code) if node.finished else EXIT_OK
        return code
    finally:
        if loop is not None:
            loop.close()
        if node is not None:
            node.close()
        if not bounded_teardown(([node.destroy_node] if node is not None else []) + [rclpy.try_shutdown]):
            print(f"{name}: the ROS teardown did not end within {TEARDOWN_LIMIT_S:g} s; exiting without it",
                  file=sys.stderr, flush=True)
            end_now(code)
        stop.ignore()  # a terminal's Ctrl-C and pam-arm up's own SIGINT both reach a node
