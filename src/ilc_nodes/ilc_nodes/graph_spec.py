"""The demo graph, described once: which nodes, in which namespaces, with which parameters.

`ilc demo` starts these nodes as processes (ilc_nodes.graph); the launch files in
ilc_nodes/launch/ build their launch_ros Node actions from the same description; the parameter
files in ilc_nodes/config/ are written from it (`python -m ilc_nodes.graph_spec --write-config DIR`,
and a test keeps the committed files equal to it). So the three cannot diverge. ROS-free.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from dataclasses import dataclass, field

import yaml

# the executables of each package (ilc_nodes.graph.NODES starts them)
PLANT_EXECUTABLES = {"printhead": "printhead", "ejet": "ejet", "inkjet": "inkjet_channel", "murd": "murd"}
# the built-in plants a parameter file is written for (ilc_nodes/config/<plant>.yaml)
CONFIG_PLANTS = ("printhead", "ejet", "murd", "inkjet", "lag")


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: what `ros2 run PACKAGE EXECUTABLE --ros-args ...` would start."""

    label: str                # unique in the graph, e.g. "learner murd/x"
    role: str                 # plant | learner | pulse_server | trial_logger
    package: str
    executable: str
    namespace: str = ""
    name: str = ""            # node name (the executable's default when empty)
    parameters: dict = field(default_factory=dict)

    @property
    def node_name(self) -> str:
        return self.name or self.executable  # every ilc-ros executable names its node after itself

    @property
    def fully_qualified_name(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.node_name}"

    def launch_kwargs(self, parameters: list | None = None) -> dict:
        """Keyword arguments of launch_ros.actions.Node for this node (``parameters``: e.g. [params_file])."""
        kwargs = {"package": self.package, "executable": self.executable, "name": self.node_name,
                  "output": "screen", "parameters": parameters if parameters is not None else [dict(self.parameters)]}
        if self.namespace:
            kwargs["namespace"] = self.namespace
        return kwargs


@dataclass(frozen=True)
class Channel:
    """One plant + learner pair: label, plant executable, namespace, parameters of each."""

    label: str
    executable: str
    namespace: str
    plant: dict
    learner: dict


def channels(plant: str, model_file: str | None = None) -> list[Channel]:
    """The plant/learner pairs of a built-in plant (murd: one per axis) or of a description file."""
    if model_file:
        path = str(pathlib.Path(model_file).resolve())
        name = plant
        return [Channel(name, "plant", f"/{name}", {"model_file": path}, {"model_file": path})]
    if plant == "murd":
        return [Channel(f"murd/{a}", "murd", f"/murd/{a}", {"axis": a}, {"model": f"murd-{a}"}) for a in "xyz"]
    exe = PLANT_EXECUTABLES.get(plant, "plant")
    return [Channel(plant, exe, f"/{plant}", {} if exe != "plant" else {"plant": plant}, {"model": plant})]


def demo_graph(plant: str, law: str, trials: int, log_dir: str, *, seed: int = 0, law_options: str = "{}",
               pulse_server: bool = True, pulse_method: str = "fir", model_file: str | None = None) -> list[NodeSpec]:
    """The nodes of `ilc demo`, in start order: logger, pulse server, learners, plants.

    Plants start last (the demo waits for every learner first) and wait for two subscribers
    (learner and logger) before trial 0; they stop after ``trials`` trials.
    """
    log = pathlib.Path(log_dir)
    nodes = [NodeSpec("trial_logger", "trial_logger", "ilc_nodes", "trial_logger",
                      parameters={"output": str(log / "bag")})]
    if pulse_server:
        nodes.append(NodeSpec("pulse_server", "pulse_server", "ilc_nodes", "pulse_server"))
    pairs = channels(plant, model_file)
    for c in pairs:
        nodes.append(NodeSpec(f"learner {c.label}", "learner", "ilc_nodes", "learner", c.namespace, parameters={
            **c.learner, "law": law, "law_options": law_options,
            "state_file": str(log / f"learner_{c.label.replace('/', '_')}.npz")}))
    pulse = {"pulse_method": pulse_method} if plant == "inkjet" and pulse_server and pulse_method else {}
    for c in pairs:
        nodes.append(NodeSpec(f"plant {c.label}", "plant", "sim_plants", c.executable, c.namespace, parameters={
            **c.plant, **pulse, "seed": seed, "n_trials": trials, "wait_for_subscribers": 2,
            "feedforward_timeout": 10.0}))
    return nodes


FLEET_ROOT = "/fleet"  # channel i lives in /fleet/c<iii>
# A fleet learner writes its state file after every 5th trial: K = 64 channels learn twice as fast
# (bench/bench_fleet.py, docs/speed.md), and a restart still resumes exactly (at most 4 trials are
# learnt again from the Trial history, ilc_nodes.learning).
FLEET_STATE_SAVE_EVERY = 5


@dataclass(frozen=True)
class HostSpec:
    """One host process of a fleet (ilc_nodes.fleet): its executable and the channels it runs."""

    label: str                # e.g. "learners 0"
    role: str                 # learner_host | plant_host
    executable: str           # learners | plants
    namespaces: tuple[str, ...]
    executor: str = "single"  # single | multi | events (ilc_nodes.fleet)
    threads: int = 2          # threads of the multi executor

    def arguments(self, params_file: str) -> list[str]:
        """argv after the executable: the namespaces, the executor, the fleet's parameter file."""
        return [*self.namespaces, "--executor", self.executor, "--threads", str(self.threads), "--ros-args",
                "--params-file", params_file]


def fleet_namespace(index: int) -> str:
    return f"{FLEET_ROOT}/c{index:03d}"


def groups(count: int, parts: int) -> list[range]:
    """``count`` channel indices in ``parts`` contiguous groups whose sizes differ by at most one."""
    parts = max(1, min(parts, count))
    bounds = [round(i * count / parts) for i in range(parts + 1)]
    return [range(bounds[i], bounds[i + 1]) for i in range(parts)]


def fleet_graph(count: int, law: str, trials: int, log_dir: str, *, plant: str = "lag", model_file: str | None = None,
                reference_file: str = "", seed: int = 0, law_options: str = "{}", processes: int = 2,
                executor: str = "single", threads: int = 2, trial_period: float = 0.0,
                state_save_every: int = FLEET_STATE_SAVE_EVERY) -> tuple[list[NodeSpec], list[HostSpec]]:
    """The nodes of `ilc demo --fleet COUNT` and the processes hosting them.

    Channel i (namespace /fleet/c<iii>) is a plant ``plant`` (or the description file's) with
    seed ``seed + i`` and a learner with its own state file (written every ``state_save_every``
    trials); ``processes`` learner host processes
    and as many plant host processes run contiguous groups of channels; one trial logger records
    every channel. Returns (node specs: logger, learners, plants; host specs: learners, plants).
    """
    if count < 1:
        raise ValueError(f"fleet size {count}: expected at least one channel")
    log = pathlib.Path(log_dir)
    shared = {"reference_file": reference_file} if reference_file else {}
    if model_file:
        model = {"model_file": str(pathlib.Path(model_file).resolve())}
        plant_model = dict(model)
    else:
        model, plant_model = {"model": plant}, {"plant": plant}
    nodes = [NodeSpec("trial_logger", "trial_logger", "ilc_nodes", "trial_logger",
                      parameters={"output": str(log / "bag")})]
    spaces = [fleet_namespace(i) for i in range(count)]
    for ns in spaces:
        nodes.append(NodeSpec(f"learner {ns}", "learner", "ilc_nodes", "learner", ns, parameters={
            **model, **shared, "law": law, "law_options": law_options,
            "state_file": str(log / f"learner{ns.replace('/', '_')}.npz"), "state_save_every": state_save_every}))
    for i, ns in enumerate(spaces):
        nodes.append(NodeSpec(f"plant {ns}", "plant", "sim_plants", "plant", ns, parameters={
            **plant_model, **shared, "seed": seed + i, "n_trials": trials, "wait_for_subscribers": 2,
            "feedforward_timeout": 10.0, "trial_period": float(trial_period)}))
    hosts = []
    for role, exe in (("learner_host", "learners"), ("plant_host", "plants")):
        for j, g in enumerate(groups(count, processes)):
            hosts.append(HostSpec(f"{exe} {j}", role, exe, tuple(spaces[i] for i in g), executor, threads))
    return nodes, hosts


def params_document(nodes: list[NodeSpec]) -> dict:
    """An rcl parameter file (`--params-file`) holding every node's parameters under its full name."""
    return {n.fully_qualified_name: {"ros__parameters": dict(n.parameters)} for n in nodes if n.parameters}


def config_graph(plant: str) -> list[NodeSpec]:
    """The graph a parameter file of ilc_nodes/config/ describes: the demo of ``plant`` with its default
    law, 10 trials and the log under ./ilc_log (relative to where the nodes are started); the pulse
    server only for the inkjet channel, whose trial 0 runs a designed pulse."""
    from sim_plants.registry import get_setup

    first = channels(plant)[0].learner["model"]
    return demo_graph(plant, get_setup(first).default_law, 10, "ilc_log", pulse_server=plant == "inkjet")


def config_text(plant: str) -> str:
    header = (f"# ROS 2 parameter file of the {plant} demo graph, written from ilc_nodes.graph_spec by\n"
              f"# `python -m ilc_nodes.graph_spec --write-config DIR` (do not edit: a test keeps it equal).\n"
              f"# Use: ros2 launch ilc_nodes plant_learner_logger.launch.py plant:={plant}\n")
    return header + yaml.safe_dump(params_document(config_graph(plant)), sort_keys=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ilc_nodes.graph_spec",
                                     description="Write the parameter files of ilc_nodes/config/ from the graph "
                                                 "description.")
    parser.add_argument("--write-config", metavar="DIR", required=True, help="folder to write <plant>.yaml into")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.write_config)
    out.mkdir(parents=True, exist_ok=True)
    for plant in CONFIG_PLANTS:
        (out / f"{plant}.yaml").write_text(config_text(plant))
        print(out / f"{plant}.yaml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
