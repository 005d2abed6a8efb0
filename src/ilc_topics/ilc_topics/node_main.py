"""The life of a node process, one place for every node's ``main``: start, spin, stop, exit status.

``run_node`` initialises rclpy (``init_or_exit``: an unparsable --ros-args is one line, status 2),
builds the node, spins it, and whatever happens finishes and destroys it and shuts rclpy down:

- Ctrl-C / SIGTERM (KeyboardInterrupt, ExternalShutdownException) is a normal stop, status 0;
  a node given ``stop=StopRequests()`` sees it as an event instead (rclpy's context stays up), so that
  it can still deliver what it published (ilc_topics.qos.deliver) before it exits;
- an RCLError after rclpy was shut down is a stop that arrived while the node was being built;
- an error of the node's start-up or run among ``errors`` (ParameterError, StateFileError and
  LawError are ValueErrors) is one line ``PROGRAM: reason`` on stderr, status 1, no traceback.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable

from ilc_topics.parameters import init_or_exit

STARTUP_ERRORS = (KeyError, ValueError, OSError)


class StopRequests:
    """SIGINT and SIGTERM as events, in place of rclpy's handler (which shuts the context down at once).

    The first request sets ``stop``; while ``interrupting`` (the default: a node being built or waiting at
    start-up) it also raises KeyboardInterrupt, as Ctrl-C does. ``start_worker`` and ``spin`` clear
    ``interrupting``: from then on a stop ends the spin and the node delivers what it published
    (``deliver``). A second request sets ``again``: cut the clean stop short.
    """

    PERIOD = 0.1  # [s] how often ``spin`` looks at the request

    def __init__(self, interrupting: bool = True):
        self.stop, self.again = threading.Event(), threading.Event()
        self.interrupting = interrupting

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._request)

    def _request(self, signum, frame) -> None:
        if self.stop.is_set():
            self.again.set()
            return
        self.stop.set()
        if self.interrupting:
            raise KeyboardInterrupt

    def start_worker(self, target: Callable, name: str, *args) -> threading.Thread:
        """Start a thread of the running node (its trial thread): from here a stop no longer interrupts, so
        the thread is started whole and the node's finish can end and join it."""
        self.interrupting = False
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        thread.start()
        return thread

    def spin(self, executor, done: Callable[[], bool] = lambda: False) -> None:
        """Spin ``executor`` until a stop request or ``done()``; a stop no longer interrupts from here."""
        self.interrupting = False
        while not self.stop.is_set() and not done():
            executor.spin_once(timeout_sec=self.PERIOD)

    def deliver(self, nodes: list) -> None:
        """After a stop: wait until every subscriber has what ``nodes`` published (each node's ``published()``
        publishers; at most ilc_topics.qos.STOP_DELIVERY_TIMEOUT, a second request cuts it short); a warning
        names the topics some subscriber may lack."""
        from ilc_topics.qos import STOP_DELIVERY_TIMEOUT, deliver

        missing = deliver([p for node in nodes for p in node.published()], cancelled=self.again.is_set)
        if missing and nodes:
            nodes[0].get_logger().warning(
                f"stop: not every subscriber acknowledged the last messages on {', '.join(missing)} "
                + ("(cut short by a second stop request)" if self.again.is_set() else
                   f"within {STOP_DELIVERY_TIMEOUT:g} s") + "; they may lack them")


def run_node(program: str, make: Callable, spin: Callable, *, finish: Callable | None = None, args=None,
             errors: tuple = STARTUP_ERRORS, stop: StopRequests | None = None) -> int:
    """Run one node process; its exit status (``spin(node)``'s return value, 0 if None).

    ``make()`` builds the node; ``finish(node)`` runs before ``node.destroy_node()`` at the end.
    ``stop``: SIGINT/SIGTERM go to these StopRequests instead of rclpy's signal handler.
    """
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    if stop is None:
        init_or_exit(program, args)
    else:
        init_or_exit(program, args, signal_handler_options=SignalHandlerOptions.NO)
        stop.install()
    node = None
    code = 0
    try:
        node = make()
        code = spin(node) or 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise  # a real failure; otherwise the stop came while the node was being built
    except errors as exc:
        print(f"{program}: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            if finish is not None:
                finish(node)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
