"""Closed-form representation of piecewise-defined (hybrid) discrete-time models.

Spiegel Thm 3.1 (eq. 3.4-3.6) and its PWA form (eq. 5.2-5.5): one CasADi expression with
Heaviside "logical states" and selector functions, so that lifting and automatic
differentiation work unchanged across regions.
"""

from ilc_core.hybrid.closed_form import (
    closed_form,
    heaviside,
    logical_state,
    pwa_matrix,
    selector,
    signature_indicator,
)

__all__ = ["closed_form", "heaviside", "logical_state", "pwa_matrix", "selector", "signature_indicator"]
