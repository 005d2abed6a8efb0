"""`ilc demo`: plant(s), learner(s), pulse server and trial logger as separate processes.

Prints one line per trial from the learners' LearningStatus, stops every process cleanly
(SIGINT; the logger last, so it finalises the bag) and leaves the log directory behind:
the bag, the learners' state files and one .log file per process.
"""

from __future__ import annotations

import datetime
import importlib.util
import pathlib
import time

from ilc_nodes.cli.common import CommandError

STATE_NAMES = {0: "learning", 1: "converged", 2: "diverging", 3: "held"}


def default_plant() -> str:
    from sim_plants.registry import PLANTS

    return "printhead" if "printhead" in PLANTS else "lag"


def plan(plant: str) -> list[dict]:
    """One entry per plant process: label, executable, namespace, plant parameters, learner parameters."""
    if plant == "murd":
        return [{"label": f"murd/{a}", "exe": "murd", "ns": f"/murd/{a}", "params": {"axis": a},
                 "learner": {"model": f"murd-{a}"}} for a in "xyz"]
    exe = {"printhead": "printhead", "ejet": "ejet", "inkjet": "inkjet_channel"}.get(plant, "plant")
    params = {} if exe != "plant" else {"plant": plant}
    return [{"label": plant, "exe": exe, "ns": f"/{plant}", "params": params, "learner": {"model": plant}}]


def file_plan(name: str, model_file: pathlib.Path) -> list[dict]:
    """The generic plant node simulating a description file's truth, and a learner on the same file."""
    path = str(model_file.resolve())
    return [{"label": name, "exe": "plant", "ns": f"/{name}", "params": {"model_file": path},
             "learner": {"model_file": path}}]


def problems(args) -> tuple[str, list[dict], list]:
    """(plant label, process plan, the setup of each entry) for --plant or --model-file; CommandError if unknown."""
    from sim_plants.registry import PLANTS, get_setup

    if args.model_file:
        if args.plant:
            raise CommandError("give either --plant or --model-file, not both")
        from sim_plants.described.setup import DescribedSetup

        try:
            setup = DescribedSetup(args.model_file)
        except (ValueError, OSError) as exc:
            raise CommandError(str(exc)) from exc
        return setup.name, file_plan(setup.name, pathlib.Path(args.model_file)), [setup]
    plant = args.plant or default_plant()
    entries = plan(plant)
    for e in entries:
        if e["learner"]["model"] not in PLANTS:
            raise CommandError(f"plant {e['learner']['model']!r} is not available; known: {', '.join(sorted(PLANTS))}")
    return plant, entries, [get_setup(e["learner"]["model"]) for e in entries]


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
    p.set_defaults(func=run)


def run(args):
    from ilc_nodes.graph import Graph, local_env, ros_args

    plant, entries, setups = problems(args)
    if args.trials < 1:
        raise CommandError("--trials must be >= 1")
    law = args.law or setups[0].default_law
    for setup in setups:
        try:
            setup.check_law(law)
        except ValueError as exc:
            raise CommandError(str(exc)) from exc
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d_%H%M%S")
    log_dir = pathlib.Path(args.log or f"logs/demo_{plant}_{stamp}").resolve()
    if (log_dir / "bag").exists():
        raise CommandError(f"{log_dir / 'bag'} already exists; choose another --log directory")
    log_dir.mkdir(parents=True, exist_ok=True)
    env = local_env()
    graph = Graph(env, log_dir / "processes")
    timeout = args.timeout or 60.0 + 5.0 * args.trials
    rows = []

    import rclpy

    rclpy.init(args=["--ros-args"], domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        from ilc_msgs.msg import LearningStatus

        node = rclpy.create_node("ilc_demo")
        done: dict[str, int] = {}

        def on_status(msg, label):
            rows.append({"plant": label, "trial": msg.trial, "nrmse": msg.nrmse, "max_abs": msg.error_max,
                         "rms": msg.error_rms, "update_ms": 1e3 * msg.update_seconds,
                         "state": STATE_NAMES.get(msg.state, str(msg.state)), "message": msg.message})
            done[label] = max(done.get(label, -1), msg.trial)
            if not args.json:
                tag = f"{label:>9} " if len(entries) > 1 else ""
                extra = "" if msg.state == 0 else f"  [{STATE_NAMES.get(msg.state)}] {msg.message}"
                print(f"{tag}trial {msg.trial:>3}  NRMSE {msg.nrmse:.4e}  max|e| {msg.error_max:.4e}  "
                      f"update {1e3 * msg.update_seconds:7.2f} ms{extra}", flush=True)

        from ilc_topics.qos import STATUS_QOS

        subs = [node.create_subscription(LearningStatus, f"{e['ns']}/learning_status",
                                         lambda m, lab=e["label"]: on_status(m, lab), STATUS_QOS) for e in entries]
        graph.start("trial_logger", "trial_logger", ros_args(params={"output": str(log_dir / "bag")}))
        pulse_server = not args.no_pulse_server and importlib.util.find_spec("ilc_core.pulse.request") is not None
        if pulse_server:
            graph.start("pulse_server", "pulse_server", ros_args())
        for e in entries:
            graph.start(f"learner {e['label']}", "learner", ros_args(e["ns"], {
                **e["learner"], "law": law, "law_options": args.law_options,
                "state_file": str(log_dir / f"learner_{e['label'].replace('/', '_')}.npz")}))
        deadline = time.monotonic() + timeout
        failure = ""
        # Plants start once every learner is up (its law built, its status publisher matched).
        while not all(s.get_publisher_count() for s in subs) and not graph.dead() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        pulse = {"pulse_method": args.pulse_method} if plant == "inkjet" and pulse_server and args.pulse_method else {}
        for e in entries:
            graph.start(f"plant {e['label']}", e["exe"], ros_args(e["ns"], {
                **e["params"], **pulse, "seed": args.seed, "n_trials": args.trials, "wait_for_subscribers": 2,
                "feedforward_timeout": 10.0}))
        if not args.json:
            start = f", trial 0 on the {args.pulse_method} pulse from design_pulse" if pulse else ""
            print(f"demo: plant {plant}, law {law}, {args.trials} trials{start}, ROS_DOMAIN_ID "
                  f"{env['ROS_DOMAIN_ID']}, log {log_dir}", flush=True)
        while len(done) < len(entries) or min(done.values()) < args.trials - 1:
            rclpy.spin_once(node, timeout_sec=0.1)
            if graph.dead():
                failure = f"process(es) exited early: {', '.join(graph.dead())}; see {log_dir / 'processes'}"
                break
            if time.monotonic() > deadline:
                failure = f"timed out after {timeout:g} s; see {log_dir / 'processes'}"
                break
        node.destroy_node()
    except KeyboardInterrupt:
        failure = "interrupted"
    finally:
        order = [f"plant {e['label']}" for e in entries] + [f"learner {e['label']}" for e in entries]
        graph.stop(order + ["pulse_server", "trial_logger"])
        if rclpy.ok():
            rclpy.shutdown()
    if args.json:
        import json

        print(json.dumps({"plant": plant, "law": law, "log": str(log_dir), "trials": rows, "error": failure}))
    else:
        print(f"demo: stopped; log directory {log_dir} (bag: {log_dir / 'bag'})")
    if failure:
        raise CommandError(failure)
