"""ThreadReader: subscriptions that one thread of the node takes its messages from, without an executor.

rclpy's Python executors rebuild their wait set over every entity of the node (subscriptions, timers, the
parameter and type-description services, QoS event handlers) at each wake-up, and wake twice per message
(a guard condition is triggered when a callback's task starts and again when it ends): ~2 x 0.2 ms of
Python per message (docs/speed.md, 'The ROS loop'). A node whose per-trial messages are awaited by one
thread anyway (the plant's and the learner's trial thread, the logger's reader) takes them here: one wait
set over these subscriptions and their QoS event handlers, then ``take_message``, one message per
subscription and call.

The subscriptions are ordinary ones of the node (graph, QoS, remapping, ``ros2 topic info`` as before).
Their callback group lets no Python executor run them or their event handlers: the executor spinning the
node's services and timers leaves them to the reader, which runs the event callbacks itself (when it
waits, and at least every EVENT_PERIOD while messages keep it from waiting; rclpy's
defaults, e.g. the incompatible-QoS warning, or the node's own, e.g. message lost). In an executor's wait
set the event handlers are ready while a message waits for the reader, and the executor spun through
them holding the GIL (measured: ~15 trials/s instead of ~500). rclpy's EventsExecutor (C++) does not ask
callback groups, so a node spun by it keeps the executor's callbacks (ilc_nodes.fleet).
"""

from __future__ import annotations

import contextlib
import threading
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

EVENT_PERIOD = 0.1  # [s] longest time between two looks at the event handlers while messages keep coming


class _NotExecuted(CallbackGroup):
    """A callback group whose entities no executor runs (Executor.can_execute asks the group)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def _never_called(*args) -> None:
    raise AssertionError("a ThreadReader's messages are taken, never handed to a callback")


class ThreadReader:
    """The messages of some subscriptions of ``node``, taken by one thread (``take``); ``subscribe`` may be
    called from any thread."""

    def __init__(self, node):
        self.node = node
        self._group = _NotExecuted()
        self._lock = threading.Lock()
        self._subscriptions: list = []
        self._keys: dict = {}
        self._wait_set = None  # rebuilt when a subscription is added
        self._next_events = 0.0  # when ``take`` looks at the event handlers even if it need not wait

    def subscribe(self, msg_type, topic: str, qos, raw: bool = False, event_callbacks=None, key=None):
        """A subscription read by ``take`` (arguments as for ``Node.create_subscription``); ``take`` names
        its messages by ``key`` (default: the subscription)."""
        kw = {} if event_callbacks is None else {"event_callbacks": event_callbacks}
        sub = self.node.create_subscription(msg_type, topic, _never_called, qos, callback_group=self._group,
                                            raw=raw, **kw)
        with self._lock:
            self._subscriptions = [*self._subscriptions, sub]
            self._keys = {**self._keys, sub: sub if key is None else key}
            self._wait_set = None
        return sub

    def take(self, timeout: float, gather: float = 0.0) -> list:
        """(key, message, info) of the oldest message of each subscription that has one; if none has, of
        what arrives within ``timeout`` [s]; then, if the wait brought a message, ``gather`` [s] pass before
        it is handed out (for a reader that need not answer at once, the logger: what arrives meanwhile is
        taken by the next calls without a wake-up per message).
        ``info``: rclpy's message info (source and received timestamps [ns]). One per subscription and
        call: a backlog stays in the middleware, whose history bounds it (and, keep-all, holds the
        publishers back), never in a list here."""
        taken = self._take_one_each()
        if not taken and timeout > 0:
            self._wait(timeout)
            taken = self._take_one_each()
            if taken and gather > 0:
                time.sleep(gather)
            return taken
        if time.monotonic() >= self._next_events:  # a busy reader never waits: still run the ready events
            self._wait(0.0)
        return taken

    def _wait(self, timeout: float) -> None:
        """Wait (at most ``timeout`` [s]) for a message or an event; run the event handlers that are ready."""
        self._next_events = time.monotonic() + EVENT_PERIOD
        with self._lock:
            subs = self._subscriptions
            if self._wait_set is None:
                events = sum(len(s.event_handlers) for s in subs)
                self._wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, events, self.node.context.handle)
            wait_set = self._wait_set
        if not subs:  # rcl refuses an empty wait set; a subscription added meanwhile is waited on next time
            time.sleep(timeout)
            return
        handlers = [h for s in subs for h in s.event_handlers]
        with contextlib.ExitStack() as in_use:  # as an executor does: nothing is destroyed under the wait
            wait_set.clear_entities()
            for sub in subs:
                in_use.enter_context(sub.handle)
                wait_set.add_subscription(sub.handle)
            for handler in handlers:
                in_use.enter_context(handler)
                handler.add_to_wait_set(wait_set)
            wait_set.wait(int(timeout * 1e9))
        for handler in handlers:
            if handler.is_ready(wait_set):
                _run_event(handler)

    def _take_one_each(self) -> list:
        with self._lock:
            subs, keys = self._subscriptions, self._keys
        taken = []
        for sub in subs:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is not None:
                taken.append((keys[sub], got[0], got[1]))
        return taken


def _run_event(handler) -> None:
    """What an executor does with a ready event handler: take its event, run its callback."""
    data = handler.take_data()
    if data is None:
        return
    step = handler.execute(data)  # a coroutine that awaits nothing
    try:
        step.send(None)
    except StopIteration:
        pass
