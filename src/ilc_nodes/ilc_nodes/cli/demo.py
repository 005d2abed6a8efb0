"""`ilc demo`: plant(s), learner(s), pulse server and trial logger as separate processes.

Prints one line per trial from the learners' LearningStatus, stops every process cleanly
(SIGINT; the logger last, so it finalises the bag) and leaves the log directory behind:
the bag, the learners' state files and one .log file per process.

`ilc demo --fleet K` starts K plant/learner channels in /fleet/c000 .. (ilc_nodes.graph_spec.fleet_graph)
in a few host processes (ilc_nodes.fleet) plus one trial logger, prints one progress line a
second, and restarts a learner host killed by a signal (its channels resume from their state
files; at most MAX_RESTARTS times per host).
"""

from __future__ import annotations

import datetime
import importlib.util
import pathlib
import time

from ilc_nodes.cli.common import CommandError

STATE_NAMES = {0: "learning", 1: "converged", 2: "diverging", 3: "held"}
MAX_RESTARTS = 3  # per learner host of a fleet
CHANNELS_PER_HOST = 16  # default fleet split: K = 64 on 4 + 4 host processes (bench/bench_fleet.py)


def default_plant() -> str:
    from sim_plants.registry import PLANTS

    return "printhead" if "printhead" in PLANTS else "lag"


def problems(args) -> tuple[str, list]:
    """(plant label, the setup of each learner's model) for --plant or --model-file; CommandError if unknown."""
    from ilc_nodes.graph_spec import channels
    from sim_plants.registry import PLANTS, get_setup

    if args.model_file:
        if args.plant:
            raise CommandError("give either --plant or --model-file, not both")
        from sim_plants.described.setup import DescribedSetup

        try:
            setup = DescribedSetup(args.model_file)
        except (ValueError, OSError) as exc:
            raise CommandError(str(exc)) from exc
        return setup.name, [setup]
    plant = args.plant or default_plant()
    models = [c.learner["model"] for c in channels(plant)]
    for model in models:
        if model not in PLANTS:
            raise CommandError(f"plant {model!r} is not available; known: {', '.join(sorted(PLANTS))}")
    return plant, [get_setup(m) for m in models]


def check_law(setups: list, law: str, law_options: str, reference_file: str | None = None) -> None:
    """Build the law on every channel once, so that a wrong law or option fails before any process starts."""
    import json

    try:
        options = json.loads(law_options or "{}")
    except json.JSONDecodeError as exc:
        raise CommandError(f"--law-options is not JSON: {exc}") from None
    if not isinstance(options, dict):
        raise CommandError("--law-options must be a JSON object, e.g. '{\"gain\": 0.5}'")
    for setup in setups:
        try:
            setup.check_law(law)
            setup.make_law(law, setup.reference(reference_file), dict(options))
        except (ValueError, OSError) as exc:
            raise CommandError(str(exc)) from exc


def log_tail(path: pathlib.Path, lines: int = 6) -> str:
    """The last lines a process wrote (its own error), indented."""
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return "\n".join("    " + line for line in text[-lines:])


def register(sub):
    p = sub.add_parser("demo", help="start plant, learner, pulse server and logger",
                       description="Start the ROS graph of one plant (plant, learner, pulse server, trial "
                                   "logger) as separate processes, print one line per trial, stop cleanly and "
                                   "leave a log directory.")
    p.add_argument("--plant", default=None,
                   help="printhead | ejet | murd | inkjet | lag | any registered plant (default printhead, "
                        "or lag while printhead is not available)")
    p.add_argument("--model-file", default=None, metavar="FILE.yaml",
                   help="a plant description file (docs/your_machine.md): the generic plant node simulates its "
                        "truth, the learner learns on its model")
    p.add_argument("--law", default="", help="learning law (default: the plant's default law)")
    p.add_argument("--trials", type=int, default=10, help="number of trials K (default 10)")
    p.add_argument("--log", default=None, help="log directory (default logs/demo_<plant>_<UTC time>)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the truth plant (default 0)")
    p.add_argument("--law-options", default="{}", help="law options as a JSON object")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="give up after this many seconds (default 60 + 5 s per trial)")
    p.add_argument("--no-pulse-server", action="store_true", help="do not start the pulse server")
    p.add_argument("--pulse-method", default="fir",
                   help="inkjet: trial 0 runs this design_pulse method's pulse, the learner learns from it "
                        "(default fir; '' = start from the law's initial input)")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end instead of lines")
    f = p.add_argument_group("many channels (docs/nodes.md, 'Many channels (fleet)')")
    f.add_argument("--fleet", type=int, default=0, metavar="K",
                   help="start K independent plant/learner channels in /fleet/c000 .. (lag, another built-in plant "
                        "with one channel, or --model-file) plus one trial logger")
    f.add_argument("--fleet-processes", type=int, default=0, metavar="P",
                   help="learner host processes (and as many plant host processes) sharing the K channels "
                        f"(default: one per {CHANNELS_PER_HOST} channels)")
    f.add_argument("--executor", choices=("single", "multi", "events"), default="single",
                   help="executor of each host process: SingleThreadedExecutor (default), MultiThreadedExecutor or "
                        "rclpy's experimental EventsExecutor (docs/nodes.md, 'Many channels (fleet)')")
    f.add_argument("--threads", type=int, default=2, help="threads of the multi executor (default 2)")
    f.add_argument("--reference", default="", metavar="FILE",
                   help="fleet: reference samples (.csv or .npy) of every channel (default: the plant's)")
    f.add_argument("--trial-period", type=float, default=0.0, metavar="S",
                   help="fleet: minimum wall time per trial [s] (default 0: as fast as feedforward arrives)")
    p.set_defaults(func=run)


def log_directory(chosen: str | None, name: str) -> pathlib.Path:
    """The demo's log directory (default logs/demo_<name>_<UTC time>), created; CommandError if it holds a bag."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d_%H%M%S")
    log_dir = pathlib.Path(chosen or f"logs/demo_{name}_{stamp}").resolve()
    if (log_dir / "bag").exists():
        raise CommandError(f"{log_dir / 'bag'} already exists; choose another --log directory")
    log_dir.mkdir(parents=True, exist_ok=True)
    return log_dir


class Terminated(Exception):
    """SIGTERM reached the demo: stop the graph as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise Terminated


def run(args):
    import signal

    from ilc_nodes.cli.progress import stage
    from ilc_nodes.graph import Graph, local_env
    from ilc_nodes.graph_spec import channels, demo_graph

    if args.trials < 1:
        raise CommandError("--trials must be >= 1")
    if args.fleet:
        return run_fleet(args)
    plant, setups = problems(args)
    law = args.law or setups[0].default_law
    with stage("demo", f"building law {law} for {plant}", args.json):
        check_law(setups, law, args.law_options)
    log_dir = log_directory(args.log, plant)
    pulse_server = not args.no_pulse_server and importlib.util.find_spec("ilc_core.pulse.request") is not None
    nodes = demo_graph(plant, law, args.trials, str(log_dir), seed=args.seed, law_options=args.law_options,
                       pulse_server=pulse_server, pulse_method=args.pulse_method, model_file=args.model_file)
    pairs = channels(plant, args.model_file)
    env = local_env()
    graph = Graph(env, log_dir / "processes")
    timeout = args.timeout or 60.0 + 5.0 * args.trials
    rows = []
    failure = ""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)

    import rclpy

    rclpy.init(args=["--ros-args"], domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        from ilc_topics.qos import STATUS_QOS

        from ilc_msgs.msg import LearningStatus

        node = rclpy.create_node("ilc_demo")
        done: dict[str, int] = {}

        def on_status(msg, label):
            rows.append({"plant": label, "trial": msg.trial, "nrmse": msg.nrmse, "max_abs": msg.error_max,
                         "rms": msg.error_rms, "update_ms": 1e3 * msg.update_seconds,
                         "state": STATE_NAMES.get(msg.state, str(msg.state)), "message": msg.message})
            done[label] = max(done.get(label, -1), msg.trial)
            if not args.json:
                tag = f"{label:>9} " if len(pairs) > 1 else ""
                extra = "" if msg.state == 0 else f"  [{STATE_NAMES.get(msg.state)}] {msg.message}"
                print(f"{tag}trial {msg.trial:>3}  NRMSE {msg.nrmse:.4e}  max|e| {msg.error_max:.4e}  "
                      f"update {1e3 * msg.update_seconds:7.2f} ms{extra}", flush=True)

        subs = [node.create_subscription(LearningStatus, f"{c.namespace}/learning_status",
                                         lambda m, lab=c.label: on_status(m, lab), STATUS_QOS) for c in pairs]
        deadline = time.monotonic() + timeout
        with stage("demo", "starting trial logger, pulse server and learner(s)", args.json):
            for spec in nodes:
                if spec.role != "plant":
                    graph.start(spec.label, spec.executable, spec_args(spec))
            # Plants start once every learner is up (its law built, its status publisher matched).
            while not all(s.get_publisher_count() for s in subs) and not graph.dead() \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
        for spec in nodes:
            if spec.role == "plant":
                graph.start(spec.label, spec.executable, spec_args(spec))
        if not args.json:
            start = (f", trial 0 on the {args.pulse_method} pulse from design_pulse"
                     if any("pulse_method" in s.parameters for s in nodes) else "")
            print(f"demo: plant {plant}, law {law}, {args.trials} trials{start}, ROS_DOMAIN_ID "
                  f"{env['ROS_DOMAIN_ID']}, log {log_dir}", flush=True)
        while len(done) < len(pairs) or min(done.values()) < args.trials - 1:
            rclpy.spin_once(node, timeout_sec=0.1)
            if graph.dead():
                failure = early_exit_report(graph, log_dir)
                break
            if time.monotonic() > deadline:
                failure = f"timed out after {timeout:g} s; see {log_dir / 'processes'}"
                break
        node.destroy_node()
    except KeyboardInterrupt:
        failure = "interrupted"
    except Terminated:
        failure = "terminated (SIGTERM)"
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the clean stop short
        order = [s.label for s in nodes if s.role == "plant"] + [s.label for s in nodes if s.role == "learner"]
        graph.stop(order + ["pulse_server", "trial_logger"])
        if rclpy.ok():
            rclpy.shutdown()
        signal.signal(signal.SIGTERM, previous)
    if args.json:
        import json

        print(json.dumps({"plant": plant, "law": law, "log": str(log_dir), "trials": rows, "error": failure}))
    else:
        print(f"demo: stopped; log directory {log_dir} (bag: {log_dir / 'bag'})")
    if failure:
        raise CommandError(failure)


def spec_args(spec) -> list[str]:
    from ilc_nodes.graph import ros_args

    return ros_args(spec.namespace, spec.parameters)


def early_exit_report(graph, log_dir: pathlib.Path) -> str:
    """Which processes exited early, each with the last lines it wrote (its own error)."""
    parts = []
    for label, p in graph.procs:
        if p.poll() is not None:
            tail = log_tail(graph.log_path(label))
            parts.append(f"{label} exited with status {p.returncode}" + (f":\n{tail}" if tail else ""))
    return "process(es) exited early: " + "\n".join(parts) + f"\n(all logs: {log_dir / 'processes'})"


# --- many channels (--fleet) ---------------------------------------------------------------------
def fleet_problem(args) -> tuple[str, object]:
    """(plant label, setup) of every fleet channel; CommandError for bad fleet options."""
    import math

    from sim_plants.registry import PLANTS, get_setup

    checks = [(args.fleet >= 1, "--fleet must be >= 1"), (args.fleet_processes >= 0, "--fleet-processes must be >= 1"),
              (args.threads >= 1, "--threads must be >= 1"),
              (math.isfinite(args.trial_period) and args.trial_period >= 0, "--trial-period must be a time >= 0 s")]
    for ok, text in checks:
        if not ok:
            raise CommandError(text)
    if args.reference and not pathlib.Path(args.reference).is_file():
        raise CommandError(f"--reference {args.reference}: no such file (expected a .csv or .npy of samples)")
    if args.model_file:
        plant, setups = problems(args)
        return plant, setups[0]
    plant = args.plant or "lag"
    if plant not in PLANTS:
        raise CommandError(f"plant {plant!r} is not available for a fleet; known: {', '.join(sorted(PLANTS))}")
    return plant, get_setup(plant)


class FleetProgress:
    """Every channel's LearningStatus: rows, latest trial, first and last NRMSE; a progress line a second."""

    def __init__(self, namespaces: list[str], trials: int, quiet: bool):
        self.namespaces, self.trials, self.quiet = namespaces, trials, quiet
        self.rows: list[dict] = []
        self.first: dict[str, float] = {}
        self.last: dict[str, object] = {}
        self._shown = time.monotonic()
        self._count_shown = 0

    def on_status(self, msg, ns: str) -> None:
        self.rows.append({"plant": ns, "trial": msg.trial, "nrmse": msg.nrmse, "max_abs": msg.error_max,
                          "rms": msg.error_rms, "update_ms": 1e3 * msg.update_seconds,
                          "state": STATE_NAMES.get(msg.state, str(msg.state)), "message": msg.message})
        self.first.setdefault(ns, msg.nrmse)
        if ns not in self.last or msg.trial >= self.last[ns].trial:
            self.last[ns] = msg

    def done(self) -> bool:
        return len(self.last) == len(self.namespaces) and min(m.trial for m in self.last.values()) >= self.trials - 1

    def tick(self) -> None:
        now = time.monotonic()
        if self.quiet or now - self._shown < 1.0 or not self.last:
            return
        import numpy as np

        rate = (len(self.rows) - self._count_shown) / (now - self._shown)
        self._shown, self._count_shown = now, len(self.rows)
        k = [m.trial for m in self.last.values()]
        e = [m.nrmse for m in self.last.values()]
        print(f"fleet: {len(self.last)}/{len(self.namespaces)} channels, trials {min(k)}..{max(k)} of "
              f"{self.trials}, NRMSE median {np.median(e):.3e} (max {max(e):.3e}), {rate:.0f} trials/s", flush=True)

    def channels(self) -> list[dict]:
        return [{"namespace": ns, "trials": sum(r["plant"] == ns for r in self.rows),
                 "first_nrmse": self.first.get(ns), "last_trial": self.last[ns].trial if ns in self.last else None,
                 "last_nrmse": self.last[ns].nrmse if ns in self.last else None} for ns in self.namespaces]


def restart_killed(graph, hosts: dict, params: str, restarts: list, quiet: bool) -> str:
    """Restart every learner host a signal killed (at most MAX_RESTARTS times each); the report of
    any other process that exited ('' when none did)."""
    for label, p in list(graph.procs):
        if p.poll() is None:
            continue
        host = hosts.get(label)
        done = sum(r["host"] == host.label for r in restarts) if host else 0
        if host is None or host.role != "learner_host" or p.returncode >= 0 or done >= MAX_RESTARTS:
            return early_exit_report(graph, pathlib.Path(graph.log_dir).parent)
        graph.procs.remove((label, p))
        again = f"{host.label} restart {done + 1}"
        hosts[again] = host
        graph.start(again, host.executable, host.arguments(params))
        restarts.append({"host": host.label, "signal": -p.returncode, "namespaces": list(host.namespaces)})
        if not quiet:
            print(f"demo: {label} ({host.namespaces[0]} .. {host.namespaces[-1]}) killed by signal {-p.returncode}; "
                  f"restarted ({done + 1}/{MAX_RESTARTS}): its channels resume from their state files", flush=True)
    return ""


def run_fleet(args):
    import signal

    import yaml

    from ilc_nodes.cli.progress import stage
    from ilc_nodes.graph import Graph, local_env, ros_args
    from ilc_nodes.graph_spec import fleet_graph, params_document

    plant, setup = fleet_problem(args)
    processes = args.fleet_processes or -(-args.fleet // CHANNELS_PER_HOST)
    law = args.law or setup.default_law
    reference = str(pathlib.Path(args.reference).resolve()) if args.reference else ""
    with stage("demo", f"building law {law} for {plant}", args.json):
        check_law([setup], law, args.law_options, reference or None)
    log_dir = log_directory(args.log, f"fleet{args.fleet}_{plant}")
    nodes, host_list = fleet_graph(args.fleet, law, args.trials, str(log_dir), plant=plant,
                                   model_file=args.model_file, reference_file=reference, seed=args.seed,
                                   law_options=args.law_options, processes=processes,
                                   executor=args.executor, threads=args.threads, trial_period=args.trial_period)
    params = log_dir / "fleet.yaml"
    params.write_text(yaml.safe_dump(params_document(nodes), sort_keys=True))
    hosts = {h.label: h for h in host_list}
    env = local_env()
    graph = Graph(env, log_dir / "processes")
    timeout = args.timeout or 60.0 + 5.0 * args.trials
    namespaces = [n.namespace for n in nodes if n.role == "learner"]
    progress = FleetProgress(namespaces, args.trials, args.json)
    restarts: list[dict] = []
    failure = ""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)

    import rclpy

    rclpy.init(args=["--ros-args"], domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        from ilc_topics.qos import STATUS_QOS

        from ilc_msgs.msg import LearningStatus

        node = rclpy.create_node("ilc_demo")
        subs = [node.create_subscription(LearningStatus, f"{ns}/learning_status",
                                         lambda m, ns=ns: progress.on_status(m, ns), STATUS_QOS) for ns in namespaces]
        deadline = time.monotonic() + timeout
        with stage("demo", f"starting trial logger and {args.fleet} learners", args.json):
            graph.start("trial_logger", "trial_logger", ros_args("", nodes[0].parameters))
            for h in host_list:
                if h.role == "learner_host":
                    graph.start(h.label, h.executable, h.arguments(str(params)))
            while not all(s.get_publisher_count() for s in subs) and not graph.dead() \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
        for h in host_list:
            if h.role == "plant_host":
                graph.start(h.label, h.executable, h.arguments(str(params)))
        if not args.json:
            print(f"demo: fleet of {args.fleet} {plant} channels (/fleet/c000 ..), law {law}, {args.trials} trials, "
                  f"{len(host_list) // 2} learner + {len(host_list) // 2} plant processes, ROS_DOMAIN_ID "
                  f"{env['ROS_DOMAIN_ID']}, log {log_dir}", flush=True)
        while not progress.done():
            rclpy.spin_once(node, timeout_sec=0.1)
            progress.tick()
            failure = restart_killed(graph, hosts, str(params), restarts, args.json)
            if failure:
                break
            if time.monotonic() > deadline:
                failure = f"timed out after {timeout:g} s; see {log_dir / 'processes'}"
                break
        node.destroy_node()
    except KeyboardInterrupt:
        failure = "interrupted"
    except Terminated:
        failure = "terminated (SIGTERM)"
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        labels = [label for label, _ in graph.procs]
        graph.stop([x for x in labels if x.startswith("plants")] + [x for x in labels if x.startswith("learners")]
                   + ["trial_logger"])
        if rclpy.ok():
            rclpy.shutdown()
        signal.signal(signal.SIGTERM, previous)
    report_fleet(args, plant, law, log_dir, progress, restarts, failure)


def report_fleet(args, plant: str, law: str, log_dir: pathlib.Path, progress: FleetProgress, restarts: list,
                 failure: str) -> None:
    channels = progress.channels()
    if args.json:
        import json

        print(json.dumps({"plant": plant, "law": law, "fleet": args.fleet, "log": str(log_dir), "channels": channels,
                          "restarts": restarts, "trials": progress.rows, "error": failure}))
    else:
        last = [c["last_nrmse"] for c in channels if c["last_nrmse"] is not None]
        first = [c["first_nrmse"] for c in channels if c["first_nrmse"] is not None]
        if last:
            import numpy as np

            worst = max((c for c in channels if c["last_nrmse"] is not None), key=lambda c: c["last_nrmse"])
            print(f"fleet: NRMSE median {np.median(first):.3e} (first trial) -> {np.median(last):.3e} (last); worst "
                  f"channel {worst['namespace']} {worst['last_nrmse']:.3e}")
        print(f"demo: stopped; log directory {log_dir} (bag: {log_dir / 'bag'})")
    if failure:
        raise CommandError(failure)
