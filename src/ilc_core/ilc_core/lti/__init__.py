"""SISO discrete-time LTI plant models (``DiscreteLTI``), zero-order-hold discretisation and model checks.

``system``   the plant model: from a transfer function, a state space or an impulse response
``zoh``      zero-order-hold discretisation by the augmented matrix exponential
"""

from ilc_core.lti.system import DiscreteLTI, ModelError
from ilc_core.lti.zoh import zoh

__all__ = ["DiscreteLTI", "ModelError", "zoh"]
