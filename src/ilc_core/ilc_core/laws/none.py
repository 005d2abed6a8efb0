"""No learning: the same feedforward every trial (feedback only when it starts at zero)."""

from ilc_core.law import Law


class NoLearningLaw(Law):
    name = "none"

    def __init__(self, reference, initial_input=None):
        super().__init__(reference)
        self._u0 = None if initial_input is None else self.reference * 0 + initial_input

    def initial_input(self):
        return super().initial_input() if self._u0 is None else self._u0.copy()

    def _update(self, u, y):
        return u.copy()
