"""Wall time and numbers of a Monte Carlo study (issue 14 part 3): prints one JSON object.

Runs a study file (default: the full Table 4.2 study, examples/studies/table_4_2.yaml, 2000 tasks) on a local Dask
cluster through `ilc study` (the same code path as the command line), then reads its result table back and
reports: wall time, tasks per second, where the workers' time went (law updates vs the rest: truth trials, law
builds, scheduling), and the Table 4.2 figures next to the dissertation's.
Run: python bench/bench_study.py [--spec FILE.yaml] [--workers 2] [-o results.csv]   (the full study: minutes)
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import pathlib
import sys
import tempfile
import time

from ilc_core.study.results import read_rows
from ilc_nodes.cli.main import main as ilc_main

ROOT = pathlib.Path(__file__).resolve().parents[1]
DISSERTATION = {"ililc": {"rate_mean": 0.41, "rate_sd": 0.27}, "gradient": {"rate_mean": 0.76, "rate_sd": 0.17},
                "ililc_over_gradient_convergence": 0.97}  # Table 4.2 and Sec. 4.4.4


def per_law_time(rows) -> dict:
    out = {}
    for law in sorted({r["law"] for r in rows}):
        mine = [r for r in rows if r["law"] == law]
        updates = sum(r["update_s"] for r in mine if r["update_s"] == r["update_s"])  # NaN-free
        out[law] = {"task_seconds": sum(r["wall_s"] for r in mine), "update_seconds": updates}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default=str(ROOT / "examples/studies/table_4_2.yaml"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("-o", "--output", help="result table (default: a temporary file, removed afterwards)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        output = args.output or os.path.join(tmp, "results.csv")
        stdout = io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stdout(stdout):
            code = ilc_main(["study", args.spec, "-o", output, "--workers", str(args.workers), "--json"])
        wall = time.monotonic() - t0
        if code:
            return code
        result = json.loads(stdout.getvalue())
        rows = read_rows(output)
    laws = result["laws"]
    out = {"spec": args.spec, "workers": args.workers, "cpu_count": os.cpu_count(),
           "load_average_1min": os.getloadavg()[0], "tasks": result["tasks"], "ran": result["ran"],
           "wall_s": wall, "study_wall_s": result["wall_s"], "tasks_per_s": result["ran"] / result["wall_s"],
           "target_wall_s": 15 * 60, "time_per_law": per_law_time(rows), "summary": laws,
           "common_converged": result["common_converged"], "models": result["models"],
           "dissertation": DISSERTATION}
    if {"ililc", "gradient"} <= set(laws) and laws["gradient"]["converged"]:
        out["ililc_over_gradient_convergence"] = laws["ililc"]["converged"] / laws["gradient"]["converged"]
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
