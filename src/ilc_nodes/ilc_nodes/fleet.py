"""Many channels in few processes: host processes running many learner (or plant) nodes in one executor.

A fleet channel is one plant/learner pair in its own namespace (``/fleet/c000``, ...). One
learner host process (executable ``learners``) runs the learner nodes of a group of channels,
one plant host process (``plants``) their plant nodes, each plant with its own trial thread; so
K = 64 channels are a handful of Python interpreters instead of 128. The nodes are the ordinary
ones (ilc_nodes.learner_node.LearnerNode, sim_plants.nodes.plant_node.PlantNode), each with its
own namespace, parameters and (learner) state file. Usage::

    learners /fleet/c000 /fleet/c001 [--executor events|single|multi] [--threads T] [--log-trials]
        --ros-args --params-file fleet.yaml
    plants /fleet/c000 /fleet/c001 [--executor events|single|multi] --ros-args --params-file fleet.yaml

The namespaces come first; each node takes its parameters from the parameter file's section of
its full name (``/fleet/c000/learner``, ``/fleet/c000/plant``; ilc_nodes.graph_spec writes it).
Every node of a host spins in one executor: a SingleThreadedExecutor by default, a
MultiThreadedExecutor, or rclpy's experimental EventsExecutor (C++; less CPU per trial, but
whole learner hosts stopped taking trials in K = 64 runs here, docs/nodes.md); the Python
executors rebuild their wait set over every node's entities at each wake-up. The executor also
takes each node's Trial / Feedforward messages (a node alone in its process takes them in its
trial thread, ilc_topics.thread_reader, which the EventsExecutor would not leave them to). bench/bench_fleet.py
measures the three.
After start-up a learner logs warnings and errors only (a fleet's per-trial lines are noise
next to its learning_status topics); ``--log-trials`` keeps its INFO line per trial. A bad parameter of any node is a
start-up error of the host: ``learners: /fleet/c003: <reason>`` on stderr, exit status 1.
A plant whose truth simulation fails ends alone (its ERROR line); the host goes on with the
others and exits with status 1 when it stops. A stop (SIGINT/SIGTERM) saves every learner's state
(ends every trial thread), then waits at most 5 s in all until the subscribers acknowledged what the
host's nodes published (ilc_topics.node_main.StopRequests.deliver).
"""

from __future__ import annotations

import argparse
import sys
import threading

import rclpy
from ilc_topics.node_main import StopRequests, run_node
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node

EXECUTORS = ("single", "multi", "events")


class _InNamespace(Node):
    """Places a node class that names its node itself (``super().__init__(name)``, one node per
    process) into the namespace set in ``self._fleet_namespace`` before its constructor runs."""

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, namespace=self._fleet_namespace, **kwargs)


def learner_in(namespace: str):
    """A LearnerNode in ``namespace`` (its parameters: the parameter file's /<namespace>/learner section)."""
    from ilc_nodes.learner_node import LearnerNode

    class FleetLearner(LearnerNode, _InNamespace):
        def __init__(self):
            self._fleet_namespace = namespace
            super().__init__()

    return FleetLearner()


def plant_in(namespace: str):
    """A generic PlantNode in ``namespace`` (its parameters: the /<namespace>/plant section)."""
    from sim_plants.nodes.plant_node import PlantNode

    class FleetPlant(PlantNode, _InNamespace):
        def __init__(self):
            self._fleet_namespace = namespace
            super().__init__("lag", "plant")

    return FleetPlant()


def parse(program: str, argv: list[str]) -> argparse.Namespace:
    """The host's own arguments (those before --ros-args): namespaces and executor threads."""
    p = argparse.ArgumentParser(prog=program, description=__doc__.split("\n\n")[0])
    p.add_argument("namespaces", nargs="+", metavar="NAMESPACE", help="absolute namespace of each channel")
    p.add_argument("--executor", choices=EXECUTORS, default="single",
                   help="single: SingleThreadedExecutor (default), multi: MultiThreadedExecutor with --threads "
                        "threads, events: rclpy's experimental EventsExecutor (docs/nodes.md: it stalled here)")
    p.add_argument("--threads", type=int, default=2, help="threads of the multi executor (default 2)")
    p.add_argument("--log-trials", action="store_true",
                   help="learners: keep the INFO line per trial (default: warnings and errors only after start-up)")
    args = p.parse_args(argv)
    bad = [ns for ns in args.namespaces if not ns.startswith("/")]
    if bad:
        p.error(f"namespaces must be absolute (start with '/'): {', '.join(bad)}")
    if len(set(args.namespaces)) != len(args.namespaces):
        p.error("a namespace is given twice: each channel has its own")
    if args.threads < 1:
        p.error("--threads must be >= 1")
    return args


def executor_for(kind: str, threads: int):
    """The host's executor (bench/bench_fleet.py measures the three)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor() if kind == "single" else MultiThreadedExecutor(num_threads=threads)


def build(make, namespaces: list[str]) -> list:
    """One node per namespace; a node that cannot start is a ValueError naming its namespace."""
    nodes = []
    try:
        for ns in namespaces:
            try:
                nodes.append(make(ns))
            except KeyError as exc:
                raise ValueError(f"{ns}: {exc.args[0]}") from None
            except (ValueError, OSError, RuntimeError) as exc:
                raise ValueError(f"{ns}: {exc}") from None
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


class Host:
    """The nodes of one host process and their executor; run_node's node (destroy_node destroys them all)."""

    def __init__(self, executor, nodes: list, workers: list | None = None):
        self.executor, self.nodes, self.workers = executor, nodes, workers or []
        for node in nodes:
            executor.add_node(node)

    def destroy_node(self) -> None:
        for node in self.nodes:
            node.destroy_node()


def _options(program: str, args) -> argparse.Namespace:
    return parse(program, rclpy.utilities.remove_ros_args(args if args is not None else sys.argv)[1:])


def host_learners(args=None) -> int:
    """Run the learner nodes of the given namespaces in one process until stopped; the exit status."""
    program = "learners"

    def make() -> Host:
        opts = _options(program, args)
        executor = executor_for(opts.executor, opts.threads)
        host = Host(executor, build(learner_in, opts.namespaces))
        host.nodes[0].get_logger().info(f"learner host: {len(host.nodes)} learners ({opts.namespaces[0]} .. "
                                        f"{opts.namespaces[-1]}), {opts.executor} executor"
                                        + ("" if opts.log_trials else "; warnings and errors only from now on"))
        if not opts.log_trials:
            for node in host.nodes:
                node.get_logger().set_level(LoggingSeverity.WARN)
        return host

    def finish(host: Host) -> None:
        for node in host.nodes:
            node.flush_state()
        stop.deliver(host.nodes)

    stop = StopRequests()
    return run_node(program, make, lambda host: stop.spin(host.executor), finish=finish, args=args, stop=stop)


def host_plants(args=None) -> int:
    """Run the plant nodes of the given namespaces, each with its trial thread, in one process."""
    program = "plants"

    def make() -> Host:
        opts = _options(program, args)
        executor = executor_for(opts.executor, opts.threads)
        nodes = build(plant_in, opts.namespaces)
        workers = [threading.Thread(target=node.loop, name=f"trials {node.get_namespace()}", daemon=True)
                   for node in nodes]
        host = Host(executor, nodes, workers)
        for worker in workers:
            worker.start()
        return host

    def finish(host: Host) -> None:
        for node in host.nodes:
            node.stop()
        for worker in host.workers:
            worker.join(5.0)
        stop.deliver(host.nodes)

    stop = StopRequests()
    return run_node(program, make, lambda host: spin_plants(host.executor, host.nodes, stop), finish=finish,
                    args=args, stop=stop)


def spin_plants(executor, nodes: list, stop: StopRequests) -> int:
    """Spin until a stop request or every plant is done (failed, or finished with exit_when_done); 1 if any
    failed. A failed plant leaves the executor at once, the others go on (the one-plant node exits on it)."""
    live = list(nodes)

    def all_done() -> bool:
        for node in [n for n in live if n.finished.is_set() and (n.failure or n.exit_when_done)]:
            executor.remove_node(node)
            live.remove(node)
        return not live

    stop.spin(executor, all_done)
    return 1 if any(n.failure for n in nodes) else 0


def learners_main(args=None):
    sys.exit(host_learners(args))


def plants_main(args=None):
    sys.exit(host_plants(args))
