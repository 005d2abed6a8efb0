"""Which input a plant node applies to each trial, and which Feedforward trial indices it accepts.

ROS-free and not thread-safe (the plant node holds its lock around every call).

The index rule (issue 13 item 6): while the plant is at trial k, a Feedforward for trial j is

- kept for later when k <= j <= k + max_lead (a learner is at most one trial ahead; a few
  more allow for a restarted learner);
- refused with a reason when j > k + max_lead (a forged or foreign index can neither become
  the fallback input nor push genuine inputs out) or when j < 0;
- taken as the new fallback when j < k (it arrived after its trial ran stale) and is newer
  than the current fallback.

The fallback input (applied to a trial whose Feedforward does not come in time) is therefore
always the newest input for a trial not after the current one. Before the start trial is
known (resynchronisation at start-up) every valid index is kept; ``begin`` applies the rule.
"""

from __future__ import annotations

import numpy as np


class TrialInputs:
    """Pending Feedforward inputs of coming trials and the fallback input.

    Parameters
    ----------
    initial : ndarray
        Input of a trial that has no Feedforward yet (zeros or the start-up pulse) [plant input unit].
    max_lead : int
        How many trials ahead of the current one a Feedforward may be (>= 1).
    """

    def __init__(self, initial: np.ndarray, max_lead: int):
        self.max_lead = int(max_lead)
        self.current: int | None = None
        self.pending: dict[int, np.ndarray] = {}
        self.fallback: tuple[int, np.ndarray] = (-1, initial)

    def offer(self, j: int, u: np.ndarray) -> str | None:
        """Keep the input ``u`` for trial ``j``; None when kept, else why it is refused."""
        if j < 0:
            return f"trial index {j} is negative"
        k = self.current
        if k is None:
            self.pending[j] = u
        elif j > k + self.max_lead:
            return (f"trial index {j} is more than {self.max_lead} trial(s) ahead of this plant (at trial {k}); "
                    "a forged or foreign Feedforward, or a learner of another run (restart the plant with "
                    "start_trial:=-1 to resynchronise)")
        elif j >= k:
            self.pending[j] = u
        elif j > self.fallback[0]:
            self.fallback = (j, u)
        return None

    def begin(self, k: int) -> list[str]:
        """Make ``k`` the current trial; the reasons for the pending inputs the rule now refuses.

        Inputs pending for trials before ``k`` become the fallback if newer (else are dropped).
        """
        held, self.pending, self.current = self.pending, {}, int(k)
        refused = []
        for j in sorted(held):
            reason = self.offer(j, held[j])
            if reason:
                refused.append(f"feedforward for trial {j} refused: {reason}")
        return refused

    def discard(self, k: int) -> None:
        """Forget the input pending for trial ``k`` (a trial that runs another input)."""
        self.pending.pop(k, None)

    def has(self, k: int) -> bool:
        return k in self.pending

    def take(self, k: int) -> tuple[np.ndarray, int, bool]:
        """The input of trial ``k``: (input, index of the Feedforward applied, stale).

        Without a Feedforward for ``k`` this is the fallback input, marked stale.
        """
        u = self.pending.pop(k, None)
        if u is not None:
            self.fallback = (k, u)
            return u, k, False
        j, u = self.fallback
        return u, j, True
