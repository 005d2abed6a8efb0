"""The life of a node process, one place for every node's ``main``: start, spin, stop, exit status.

``run_node`` initialises rclpy (``init_or_exit``: an unparsable --ros-args is one line, status 2),
builds the node, spins it, and whatever happens finishes and destroys it and shuts rclpy down:

- Ctrl-C / SIGTERM (KeyboardInterrupt, ExternalShutdownException) is a normal stop, status 0;
- an RCLError after rclpy was shut down is a stop that arrived while the node was being built;
- an error of the node's start-up or run among ``errors`` (ParameterError, StateFileError and
  LawError are ValueErrors) is one line ``PROGRAM: reason`` on stderr, status 1, no traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from ilc_topics.parameters import init_or_exit

STARTUP_ERRORS = (KeyError, ValueError, OSError)


def run_node(program: str, make: Callable, spin: Callable, *, finish: Callable | None = None, args=None,
             errors: tuple = STARTUP_ERRORS, **init_kwargs) -> int:
    """Run one node process; its exit status (``spin(node)``'s return value, 0 if None).

    ``make()`` builds the node; ``finish(node)`` runs before ``node.destroy_node()`` at the end.
    ``init_kwargs`` go to ``rclpy.init`` (e.g. ``signal_handler_options``).
    """
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException

    init_or_exit(program, args, **init_kwargs)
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
