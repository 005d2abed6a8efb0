"""Entry point of `ilc` (run through ./ilc, which sets up the environment first)."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

from ilc_nodes.cli import demo, discovery, experiment, identify, laws, learner, log, model, monitor, run, study
from ilc_nodes.cli.common import CommandError, not_built

DESCRIPTION = """\
ilc-ros command line: offline experiments, pulse design, the ROS demo graph, nodes, logs.

commands:
  experiment PLANT --law LAW --trials K   offline run of a plant's truth model with a law
  experiment --model-file FILE.yaml ...   the same for a plant description file (docs/your_machine.md)
  laws PLANT | --model-file FILE.yaml     the laws of a plant and the options each one takes
  model check FILE.yaml                   poles, zeros, relative degree, applicable laws, Bode plot
  identify SOURCE -o model.yaml           a model from recorded trials (bag or CSV of u,y)
  pulse design|request|sweep              robust actuation pulses for the inkjet channel
  demo                                    start plant, learner, pulse server and logger
  run NODE [--ros-args ...]               start one node (the local `ros2 run`)
  discovery-server --ip ADDRESS          Fast DDS discovery server (several hosts without multicast)
  monitor [NS] [--plot FILE.png]          live trials of a learner (its learning_status)
  learner reset|hold|resume [NS]          call a running learner's services
  log info|replay|export|plot|reindex PATH  inspect, republish, export, plot, repair MCAP trial logs
  study SPEC.yaml [-o results.csv]        Monte Carlo study on Dask workers (docs/study.md)
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ilc", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    experiment.register(sub)
    laws.register(sub)
    model.register(sub)
    if importlib.util.find_spec("ilc_nodes.cli.pulse") is not None:
        from ilc_nodes.cli import pulse

        pulse.register(sub)
    else:
        text = "robust actuation pulses for the inkjet channel"
        p = sub.add_parser("pulse", help=text, description=text)
        p.set_defaults(func=not_built("pulse", 5))
    demo.register(sub)
    run.register(sub)
    monitor.register(sub)
    discovery.register(sub)
    learner.register(sub)
    log.register(sub)
    identify.register(sub)
    study.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if getattr(args, "command", None) is None:
        parser.print_help()
        return 2
    if extra and not getattr(args, "accepts_extra", False):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.extra = extra
    try:
        args.func(args)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader of stdout has gone (`ilc log info BAG | head -1`): end quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the interpreter's last flush too
        return 141  # 128 + SIGPIPE, what a shell reports for `cat` in that place
    except CommandError as exc:
        print(f"ilc: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
