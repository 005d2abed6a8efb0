"""SISO discrete-time LTI plant models (``DiscreteLTI``), zero-order-hold discretisation and model checks.

``system``    the plant model: from a transfer function, a state space or an impulse response
``zoh``       zero-order-hold discretisation by the augmented matrix exponential
``analysis``  P-type monotone-convergence gain, model report, the laws that apply, Bode data
"""

from ilc_core.lti.analysis import LAWS, Applicability, applicable_laws, bode, check_law, model_report, ptype_monotone
from ilc_core.lti.system import DiscreteLTI, ModelError
from ilc_core.lti.zoh import zoh

__all__ = ["LAWS", "Applicability", "DiscreteLTI", "ModelError", "applicable_laws", "bode", "check_law",
           "model_report", "ptype_monotone", "zoh"]
