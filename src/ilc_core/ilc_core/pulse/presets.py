"""Named channel models for pulse design.

The numbers of a preset live with its plant (one data file per plant, e.g.
sim_plants/inkjet/params.yaml); this module only maps a preset name to the function that
returns them, imported lazily so that ilc_core itself never imports sim_plants at load time.
A preset is a dict with numerator, denominator, vertex_numerators, vertex_denominators,
sample_time [s], surrogate_reference (recipe, see reference.py) and design (defaults).
"""

from __future__ import annotations

import importlib

PRESETS: dict[str, str] = {
    "khalate2012": "sim_plants.inkjet.channel:preset",
}
DEFAULT_PRESET = "khalate2012"


def preset_names() -> list[str]:
    return sorted(PRESETS)


def get_preset(name: str) -> dict:
    """The preset dict of ``name``; KeyError for an unknown name."""
    if name not in PRESETS:
        raise KeyError(f"unknown plant preset {name!r}; known presets: {', '.join(preset_names())}")
    module, attr = PRESETS[name].split(":")
    return getattr(importlib.import_module(module), attr)()
