"""The per-period path of a node, apart from its housekeeping.

A node's executor turn rebuilds a wait set from every entity of the node: the parameter and
node services, the ``~/estop`` and ``~/reset`` services, the diagnostics, graph and watchdog
timers. A control period needs one or two of them. :class:`StepLoop` therefore splits a node in
two paths:

* **per period** (the calling thread): a wait set built once, holding only the node's
  per-period subscriptions (created in its :func:`step_group`), a wake-up guard condition and
  SIGINT's, with the deadline the node names (:meth:`StepNode.step_deadline`: the next pacing
  tick, the watchdog) as timeout. A ready subscription is taken by the loop itself
  (``take_message``; raw bytes when created with ``raw=True``) and its callback called at once.
  The wait for a deadline ends :data:`SPIN_S` early and spins on the steady clock for the rest
  (unless something became ready), with a 1 ns timer slack for the thread
  (:func:`~pam_interfaces.runtime.latency.fine_timer_slack`): a timed wait alone ends 20–100 µs
  late, by a varying amount that shows as tick jitter.
* **housekeeping** (one thread): the node's executor, waiting on everything else (services,
  parameters, timers, the other subscriptions) and running what is ready as soon as it is ready.

Both paths run their callbacks under one lock, so a node's callbacks never overlap, as with a
single-threaded executor; a housekeeping callback then wakes the per-period wait, so a deadline
it moved (an e-stop starts pacing) takes effect at once. The housekeeping holds the lock for the
callback only: its take and deserialization (a ``desired_trajectory`` segment: about 1.7 ms under
load) run outside it, so they do not hold up a period. The thread's GIL switch interval is
:data:`GIL_SWITCH_S`, so the per-period thread, once its wait returns, gets the interpreter within
that time while the housekeeping thread is running Python. An executor never waits on an entity of
a :func:`step_group` (its ``can_execute`` is False), so each entity is served by exactly one path.
A node without per-period entities (the trajectory node) is turned by its executor as before.
rclpy is imported lazily, so this module imports without ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
import functools
import math
import sys
import threading
import time
from typing import Any, Final, Protocol

from pam_interfaces.runtime.latency import fine_timer_slack

__all__ = ["GIL_SWITCH_S", "HOUSEKEEPING_POLL_S", "SPIN_S", "StepLoop", "StepNode", "step_group"]

HOUSEKEEPING_POLL_S: Final[float] = 0.1
"""Longest wait of the housekeeping thread [s] before it checks whether the loop is closing
(it wakes at once for anything ready)."""
SPIN_S: Final[float] = 5e-5
"""Time [s] before a deadline at which the per-period wait returns to spin on the steady clock
(a wait with a 1 ns timer slack ends about 25 µs late, median, on a 2-core machine under load)."""
GIL_SWITCH_S: Final[float] = 1e-4
"""Interpreter switch interval [s] of a node with a housekeeping thread (``sys.setswitchinterval``;
Python's default, 5 ms, is five periods at 1 kHz)."""


class StepNode(Protocol):
    """What :class:`StepLoop` reads from a node besides ``rclpy.node.Node`` (all optional)."""

    step_callback_group: Any
    """The node's :func:`step_group`; its subscriptions are the per-period ones."""

    def step_deadline(self) -> float | None:
        """Steady time [s] of the node's next timed per-period work (pacing, watchdog), or None."""

    def on_step_deadline(self, now_s: float) -> None:
        """Run once the deadline of :meth:`step_deadline` is reached (steady ``now_s`` [s])."""


def step_group() -> Any:
    """Return a new callback group for per-period entities: an executor never waits on its members."""
    from rclpy.callback_groups import CallbackGroup

    class StepGroup(CallbackGroup):
        """Per-period entities, waited on by :class:`StepLoop` only."""

        def can_execute(self, entity: Any) -> bool:
            return False

    return StepGroup()


class StepLoop:
    """Turn a node: its per-period entities in the caller's thread, its housekeeping in another.

    Parameters
    ----------
    node : rclpy.node.Node
        Following :class:`StepNode` where it has per-period work.
    executor : rclpy.executors.Executor
        The executor the node was added to; it serves the housekeeping.
    on_error : callable
        Called with the exception of a housekeeping callback that raised (the thread goes on).
    """

    def __init__(self, node: Any, executor: Any, on_error: Callable[[Exception], None]) -> None:
        self._node, self._executor, self._on_error = node, executor, on_error
        group = getattr(node, "step_callback_group", None)
        self._subs = [s for s in node.subscriptions if group is not None and s.callback_group is group]
        self._deadline = getattr(node, "step_deadline", None)
        self._on_deadline = getattr(node, "on_step_deadline", lambda now_s: None)
        self.lean = bool(self._subs) or self._deadline is not None
        self.lock = threading.Lock()
        self._self_locking: set[Any] = set()
        self._closing = False
        self._stack = ExitStack()
        if self.lean:
            self._open()

    def _open(self) -> None:
        from rclpy.guard_condition import GuardCondition
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.signals import SignalHandlerGuardCondition

        context = self._node.context
        self._context = context
        self._sigint = SignalHandlerGuardCondition(context)  # SIGINT/SIGTERM wake the wait at once
        self._wake = GuardCondition(None, None, context)  # a housekeeping callback ran
        self._handles = [s.handle for s in self._subs]
        for handle in (*self._handles, self._sigint.handle, self._wake.handle, context.handle):
            self._stack.enter_context(handle)
        self._pointers = [h.pointer for h in self._handles]
        self._wait_set = _rclpy.WaitSet(len(self._handles), 2, 0, 0, 0, 0, context.handle)
        sys.setswitchinterval(GIL_SWITCH_S)
        fine_timer_slack()  # this thread's deadline waits (the housekeeping thread inherits it)
        self._thread = threading.Thread(target=self._housekeep, name="housekeeping", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the housekeeping thread and release the handles (before the node is destroyed)."""
        self._closing = True
        if self.lean:
            self._executor.wake()
            self._thread.join(timeout=2 * HOUSEKEEPING_POLL_S + 1.0)
            self._stack.close()
            self._sigint.destroy()
            self._wake.destroy()

    def _housekeep(self) -> None:
        from rclpy.executors import ExternalShutdownException, ShutdownException, TimeoutException

        executor = self._executor
        while not self._closing and self._context.ok():
            try:
                handler, entity, _ = executor.wait_for_ready_callbacks(timeout_sec=HOUSEKEEPING_POLL_S)
            except TimeoutException:
                continue
            except (ShutdownException, ExternalShutdownException):
                return
            except Exception as exc:  # noqa: BLE001 - an entity that vanished at shutdown
                if self._closing or not self._context.ok():
                    return
                self._on_error(exc)
                continue
            if self._locks_itself(entity):
                handler()
            else:
                with self.lock:
                    handler()
            self._wake.trigger()
            if handler.exception() is not None:
                self._on_error(handler.exception())

    def _locks_itself(self, entity: Any) -> bool:
        """Make a subscription's, timer's or service's callback take the lock itself; whether it does.

        The executor then takes the message or request outside the lock. Other entities (clients,
        waitables, guard conditions) run their whole handler under the lock.
        """
        from rclpy.service import Service
        from rclpy.subscription import Subscription
        from rclpy.timer import Timer

        if entity in self._self_locking:
            return True
        if not isinstance(entity, (Subscription, Timer, Service)):
            return False
        callback, lock = entity.callback, self.lock

        @functools.wraps(callback)  # the same signature: rclpy passes a subscription's info or not by it
        def locked(*args: Any) -> Any:
            with lock:
                return callback(*args)

        entity.callback = locked
        self._self_locking.add(entity)
        return True

    def turn(self, timeout_s: float) -> None:
        """One turn of at most ``timeout_s`` [s]: the per-period work that is ready or due."""
        if not self.lean:
            self._executor.spin_once(timeout_sec=timeout_s)
            return
        now = time.monotonic()
        end, spin = now + timeout_s, False
        if self._deadline is not None:
            with self.lock:
                deadline = self._deadline()
            if deadline is not None and deadline < end:
                end, spin = deadline, True
        wait_set = self._wait_set
        wait_set.clear_entities()
        for handle in self._handles:
            wait_set.add_subscription(handle)
        wait_set.add_guard_condition(self._sigint.handle)
        wait_set.add_guard_condition(self._wake.handle)
        wait_set.wait(max(0, math.ceil((end - (SPIN_S if spin else 0.0) - now) * 1e9)))
        if not self._context.ok():
            return
        ready = wait_set.get_ready_entities("subscription")
        if spin and not ready and not wait_set.get_ready_entities("guard_condition"):
            while time.monotonic() < end:
                pass
        with self.lock:
            if ready:
                for sub, pointer in zip(self._subs, self._pointers):
                    if pointer in ready:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                        if taken is not None:
                            sub.callback(taken[0])
            if self._deadline is not None:  # asked again: a callback may have moved it
                deadline = self._deadline()
                if deadline is not None:
                    now = time.monotonic()
                    if now >= deadline:
                        self._on_deadline(now)
