"""A learning law of the 2 ms control model run on the 1 ms truth loop (Spiegel Fig. 5.2).

The truth trial (input and measured output at 1 ms) is downsampled by the rate ratio
before the law (A31: plain downsampling, samples 0, 2, ...), and the law's output is
upsampled with a zero-order hold and truncated to the truth length (A30). Because the
applied input is itself zero-order held, downsampling it recovers the law's samples exactly.
"""

from __future__ import annotations

import numpy as np

from ilc_core.law import Law, LawError
from sim_plants.printhead.rates import downsample, zoh_upsample


class MultirateLaw(Law):
    """Wrap a law built on the downsampled reference so that it takes and returns truth-rate trials.

    Parameters
    ----------
    reference : array_like
        Truth-rate reference r(0..n-1).
    inner : Law
        The control-rate law; its reference must be ``downsample(reference, ratio)``.
    ratio : int
        Truth samples per control sample.
    """

    def __init__(self, reference, inner: Law, ratio: int):
        super().__init__(reference)
        self.inner, self.ratio = inner, int(ratio)
        self.name = inner.name
        if not np.array_equal(inner.reference, downsample(self.reference, self.ratio)):
            raise LawError("inner law's reference is not the downsampled truth-rate reference")

    def initial_input(self):
        return zoh_upsample(self.inner.initial_input(), self.ratio, self.n_samples)

    def _update(self, u, y):
        slow = self.inner.update(downsample(u, self.ratio), downsample(y, self.ratio))
        return zoh_upsample(slow, self.ratio, self.n_samples)

    def _extra_state(self):
        return {f"inner.{k}": v for k, v in self.inner.get_state().items()}

    def _load_extra_state(self, state):
        inner = {k[len("inner."):]: v for k, v in state.items() if k.startswith("inner.")}
        if inner:
            self.inner.set_state(inner)
