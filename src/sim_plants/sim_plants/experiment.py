"""Offline experiment of a built-in plant (or a description file's setup) and a law: `./ilc experiment`.

The trials run in sim_plants.trial_loop, the loop the ROS graph runs across processes.
"""

from __future__ import annotations

from sim_plants.plant import PlantSetup
from sim_plants.registry import get_setup


def run_experiment(plant: str | PlantSetup, law: str, trials: int, seed: int = 0, model_error=None,
                   reference_path=None, options: dict | None = None) -> dict:
    """The JSON object of `./ilc experiment`: {"plant", "law", "seed", "trials", "update_seconds", ...}.

    ``plant`` is a built-in plant's name or a setup (e.g. sim_plants.described.DescribedSetup of a file).
    """
    setup = get_setup(plant) if isinstance(plant, str) else plant
    setup.check_law(law)
    result = setup.run_experiment(law, trials, seed=seed, model_error=model_error,
                                  reference_path=reference_path, options=options)
    out = {"plant": setup.name, **result, "law": law, "seed": seed}
    if any(setup.units.values()):
        out["units"] = dict(setup.units)
    return out
