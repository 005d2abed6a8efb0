"""The control problem of a described plant: what a learner on a description file needs.

Built from a PlantDescription (schema.py): the plant name, sample time, input limits, units and
reference of the file, and every law of laws.py that applies to its model (lti.analysis says which
and why the others do not).
"""

from __future__ import annotations

import numpy as np

from ilc_core.description.laws import LAW_OPTIONS, build_law
from ilc_core.description.schema import PlantDescription, load_description
from ilc_core.law import Law, LawError
from ilc_core.lti.analysis import applicable_laws
from ilc_core.problem import ControlProblem

DEFAULT_LAW = "norm-optimal"


class DescribedProblem(ControlProblem):
    """The laws of a description file's model on its reference, with its limits."""

    def __init__(self, description: PlantDescription):
        self.description = description
        self.name = description.name
        self.sample_time = description.sample_time
        self.input_limits = description.input_limits
        self.units = dict(description.units)
        applicability = applicable_laws(description.model, description.reference.size)
        self.not_applicable = dict(applicability.reasons)
        self.laws = tuple(law for law in LAW_OPTIONS if law in applicability.applicable)
        self.law_options = {law: LAW_OPTIONS[law] for law in self.laws}
        self.default_law = DEFAULT_LAW if DEFAULT_LAW in self.laws else self.laws[-1]

    @classmethod
    def from_file(cls, path) -> DescribedProblem:
        return cls(load_description(path))

    def default_reference(self) -> np.ndarray:
        return self.description.reference.copy()

    def check_law(self, law: str, options: dict | None = None) -> None:
        if law in self.not_applicable:
            raise LawError(f"law {law!r} does not apply to {self.description.path}: {self.not_applicable[law]}")
        super().check_law(law, options)

    def make_law(self, law: str, reference, options: dict | None = None) -> Law:
        self.check_law(law, options)
        d = self.description
        return build_law(d.model, np.asarray(reference, dtype=np.float64), law, options, d.input_limits,
                         d.rate_limit)
