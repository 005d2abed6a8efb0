"""Every law on the worked description files (examples/): NRMSE per trial, update time; prints ONE JSON object.

For each example (a third-order motion axis and a non-minimum-phase plant) and each applicable law:
the offline `ilc experiment --model-file` loop with the truth's gain 10 % above the model's
(model_error 0.1), 15 trials; the NRMSE of every trial, the median update time [s], and the
largest |u| applied [input units]. Progress goes to stderr (the run takes tens of seconds).
"""

from __future__ import annotations

import json
import pathlib
import statistics
import sys

from sim_plants.described.setup import DescribedSetup
from sim_plants.experiment import run_experiment

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = {"axis3": ROOT / "examples" / "axis3" / "axis.yaml", "nmp": ROOT / "examples" / "nmp" / "nmp.yaml"}
TRIALS = 15
MODEL_ERROR = 0.1


def main() -> None:
    out = {"trials": TRIALS, "model_error": MODEL_ERROR, "examples": {}}
    for name, path in EXAMPLES.items():
        setup = DescribedSetup(path)
        rows = {}
        for law in setup.laws:
            print(f"bench_file_laws: {name} {law}", file=sys.stderr, flush=True)
            result = run_experiment(setup, law, TRIALS, model_error=MODEL_ERROR)
            rows[law] = {"nrmse": [r["nrmse"] for r in result["trials"]],
                         "update_median_s": statistics.median(result["update_seconds"]),
                         "max_abs_input": max(r["max_abs_input"] for r in result["trials"])}
        out["examples"][name] = {"file": str(path.relative_to(ROOT)), "samples": int(setup.default_reference().size),
                                 "laws": rows, "not_applicable": setup.not_applicable}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
