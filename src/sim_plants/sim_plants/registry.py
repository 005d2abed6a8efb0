"""Plant names -> setups. Imports are lazy so that one plant's heavy dependencies
(CasADi graphs, SDP solvers) load only when that plant is used."""

from __future__ import annotations

import importlib

from sim_plants.plant import PlantSetup

# name -> "module:attribute" of a PlantSetup subclass (instantiated without arguments).
PLANTS: dict[str, str] = {
    "lag": "sim_plants.lag.setup:LagSetup",
    "ejet": "sim_plants.ejet.setup:EjetSetup",
    "cart-pendulum": "sim_plants.cart_pendulum.setup:CartPendulumSetup",
    "msd": "sim_plants.msd.setup:MsdSetup",
    "lti-nmp": "sim_plants.lti_nmp.setup:LtiNmpSetup",
    "printhead": "sim_plants.printhead.setup:PrintheadSetup",
    "murd": "sim_plants.murd.setup:MurdSetup",
    "murd-x": "sim_plants.murd.setup:MurdXSetup",
    "murd-y": "sim_plants.murd.setup:MurdYSetup",
    "murd-z": "sim_plants.murd.setup:MurdZSetup",
    "inkjet": "sim_plants.inkjet.setup:InkjetSetup",
}


def plant_names() -> list[str]:
    return sorted(PLANTS)


def setup_class(name: str) -> type[PlantSetup]:
    try:
        target = PLANTS[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r}; known plants: {', '.join(plant_names())}") from None
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def get_setup(name: str) -> PlantSetup:
    return setup_class(name)()


def plant_units(name: str) -> dict[str, str]:
    """{"input": ..., "output": ...} of a built-in plant; {} for a name that is not one (a device, a file)."""
    if name not in PLANTS:
        return {}
    return {k: v for k, v in setup_class(name).units.items() if v}
