"""One graph description (ilc_nodes.graph_spec) behind `ilc demo`, the launch files and the parameter files."""

from __future__ import annotations

import ast
import os
import pathlib
import time

import pytest
import yaml

from ilc_nodes import graph_spec
from ilc_nodes.graph import NODES, node_command

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "ilc_nodes"


@pytest.mark.parametrize("plant", graph_spec.CONFIG_PLANTS)
def test_committed_parameter_files_are_the_graph_description(plant):
    committed = (PKG / "config" / f"{plant}.yaml").read_text()
    assert committed == graph_spec.config_text(plant), \
        f"config/{plant}.yaml is stale: python -m ilc_nodes.graph_spec --write-config src/ilc_nodes/config"


@pytest.mark.parametrize("launch_file", sorted((PKG / "launch").glob("*.launch.py")))
def test_launch_files_build_their_nodes_from_the_graph_description(launch_file):
    tree = ast.parse(launch_file.read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.module == "ilc_nodes.graph_spec" for alias in node.names}
    assert imported and all(hasattr(graph_spec, name) for name in imported)
    assert "generate_launch_description" in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    compile(launch_file.read_text(), str(launch_file), "exec")
    installed = pathlib.Path(os.environ["ILC_WS"]) / "install" / "ilc_nodes" / "share" / "ilc_nodes" / "launch"
    assert (installed / launch_file.name).is_file()


def test_demo_graph_orders_and_names_the_nodes(tmp_path):
    nodes = graph_spec.demo_graph("murd", "pd", 5, str(tmp_path), seed=3)
    assert [n.role for n in nodes] == ["trial_logger", "pulse_server"] + ["learner"] * 3 + ["plant"] * 3
    assert [n.fully_qualified_name for n in nodes if n.role == "plant"] == ["/murd/x/murd", "/murd/y/murd",
                                                                             "/murd/z/murd"]
    plant = nodes[-1]
    assert plant.parameters == {"axis": "z", "seed": 3, "n_trials": 5, "wait_for_subscribers": 2,
                                "feedforward_timeout": 10.0}
    kwargs = plant.launch_kwargs()
    assert kwargs["package"] == "sim_plants" and kwargs["namespace"] == "/murd/z" and kwargs["name"] == "murd"
    assert all(n.executable in NODES for n in nodes)


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_lag_parameter_file_starts_the_real_nodes(procs, tmp_path):
    """Every key of config/lag.yaml is a parameter its node declares (a node refuses unknown ones)."""
    params = PKG / "config" / "lag.yaml"
    document = yaml.safe_load(params.read_text())
    logs = {}
    for spec in graph_spec.config_graph("lag"):
        assert spec.fully_qualified_name in document
        logs[spec.label] = tmp_path / f"{spec.role}.log"
        with open(logs[spec.label], "w") as out:
            procs.start(node_command(spec.executable) + ["--ros-args", "-r", f"__ns:={spec.namespace or '/'}",
                                                         "--params-file", str(params)], stdout=out, cwd=tmp_path)
    deadline = time.monotonic() + 90
    while "10 trials done" not in logs["plant lag"].read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    text = {k: v.read_text() for k, v in logs.items()}
    assert "10 trials done" in text["plant lag"], text
    assert "law ptype" in text["learner lag"] and "trial 9:" in text["learner lag"]
    assert (tmp_path / "ilc_log" / "learner_lag.npz").is_file()
    procs.stop_all()
    assert any((tmp_path / "ilc_log" / "bag").glob("*.mcap"))


def test_free_domain_id_avoids_a_domain_whose_rtps_ports_are_bound():
    import socket

    from ilc_nodes.graph import DOMAIN_IDS, free_domain_id

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in (7, 150):  # a domain's first unicast metatraffic port, 7400 + 250 d + 10
            try:
                s.bind(("127.0.0.1", 7400 + 250 * d + 10))
                break
            except OSError:
                continue  # that port is taken already: the domain is in use either way
        taken = (s.getsockname()[1] - 7400) // 250
        draws = {free_domain_id() for _ in range(2000)}
    assert taken not in draws and draws <= set(DOMAIN_IDS) and len(draws) > 100


@pytest.mark.ros
def test_free_domain_id_avoids_the_domain_of_a_live_participant(monitor, ros_env):
    from ilc_nodes.graph import free_domain_id

    domain = int(ros_env["ROS_DOMAIN_ID"])  # the monitor's Fast DDS participant lives there
    assert domain not in {free_domain_id() for _ in range(2000)}
