"""ilc_nodes' own tests (colcon test): the command line and the graph description are consistent."""

import pathlib

from ilc_nodes import graph_spec
from ilc_nodes.cli.main import build_parser
from ilc_nodes.graph import NODES

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


def test_every_command_of_the_help_text_is_registered():
    parser = build_parser()
    commands = set(parser._subparsers._group_actions[0].choices)
    listed = {line.split()[0] for line in parser.description.splitlines()[3:] if line.strip()}
    assert listed <= commands


def test_graph_nodes_are_known_executables_and_config_files_are_current():
    for plant in graph_spec.CONFIG_PLANTS:
        assert all(n.executable in NODES for n in graph_spec.config_graph(plant))
        assert (CONFIG / f"{plant}.yaml").read_text() == graph_spec.config_text(plant)
