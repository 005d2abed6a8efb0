"""What a learner needs to know about a plant: a control problem.

A ControlProblem names the plant, its sample time and input limits, its reference, and the
learning laws that can be built on its control model. It is ROS-free and knows nothing of
simulation: the learner node depends on it alone. Built-in plants (sim_plants.PlantSetup)
extend it with a truth simulation; a user's plant comes from a description file
(ilc_core.description).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from ilc_core.law import Law, LawError
from ilc_core.reference import load_reference


class ControlProblem(ABC):
    """Reference, sample time, input limits and the laws of one plant channel."""

    name: str = "plant"
    laws: tuple[str, ...] = ()
    default_law: str = "none"
    sample_time: float = 1.0
    input_limits: tuple[float, float] = (-math.inf, math.inf)
    units: dict = {"input": "", "output": ""}
    # law -> {option: what it sets, its unit and default}: `ilc laws PLANT` lists them, and
    # check_law refuses any other option for that law.
    law_options: dict[str, dict[str, str]] = {}

    def reference(self, path=None) -> np.ndarray:
        """The trial reference r (length N); from a .csv/.npy file when ``path`` is given."""
        if path is None:
            return self.default_reference()
        return load_reference(path)

    @abstractmethod
    def default_reference(self) -> np.ndarray:
        """The plant's documented default reference."""

    @abstractmethod
    def make_law(self, law: str, reference: np.ndarray, options: dict | None = None) -> Law:
        """A learning law built on this plant's control model."""

    def check_law(self, law: str, options: dict | None = None) -> None:
        """LawError unless ``law`` is one of this plant's laws and takes every key of ``options``."""
        if law not in self.laws:
            raise LawError(f"law {law!r} is not available for plant {self.name!r}; "
                           f"choose one of {', '.join(self.laws)}")
        known = self.law_options.get(law, {})
        unknown = sorted(set(options or {}) - set(known))
        if unknown:
            takes = ", ".join(sorted(known)) if known else "no options"
            raise LawError(f"unknown option(s) {', '.join(unknown)} for law {law!r} on plant {self.name!r}; "
                           f"{law} takes: {takes}")


def number_option(options: dict, key: str, default, pop: bool = False) -> float:
    """Law option ``key`` as a float (``default`` when absent); LawError naming the key otherwise."""
    value = options.pop(key, default) if pop else options.get(key, default)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise LawError(f"law option {key!r} must be a number, got {value!r}") from None
