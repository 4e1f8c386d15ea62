"""H-infinity synthesis engine (LMI and Riccati), independent norm, certificates.

Public names: :func:`hinfsyn`, :func:`hinf_norm`, :func:`check_assumptions`,
:class:`HinfResult`, :class:`Certificate`, :class:`AssumptionReport` and the lower LFT
:func:`lft` used throughout the package.
"""

from ._common import lft
from ._driver import hinfsyn
from .assumptions import AssumptionCheck, AssumptionReport, check_assumptions
from .lmi import STATUS_MAP
from .norms import hinf_norm
from .result import Certificate, HinfResult

__all__ = [
    "AssumptionCheck",
    "AssumptionReport",
    "Certificate",
    "HinfResult",
    "STATUS_MAP",
    "check_assumptions",
    "hinf_norm",
    "hinfsyn",
    "lft",
]
