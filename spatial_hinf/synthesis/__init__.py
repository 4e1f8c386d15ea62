"""H-infinity synthesis engine (LMI and Riccati), independent norm, certificates.

Public names: :func:`hinfsyn`, :class:`SynthesisOptions`, :func:`hinf_norm`,
:func:`check_assumptions`, :class:`HinfResult`, :class:`Attempt`, :class:`Certificate`,
:class:`AssumptionReport` and the lower LFT :func:`lft` used throughout the package.
The engine imports nothing from the rest of :mod:`spatial_hinf` except
:mod:`spatial_hinf.lti`, :mod:`spatial_hinf.errors` and the argument validation.
"""

from ..lti import lft
from .assumptions import AssumptionCheck, AssumptionReport, check_assumptions
from .driver import hinfsyn
from .lmi import STATUS_MAP
from .norms import hinf_norm
from .options import SynthesisOptions
from .result import Attempt, Certificate, HinfResult

__all__ = [
    "AssumptionCheck",
    "AssumptionReport",
    "Attempt",
    "Certificate",
    "HinfResult",
    "STATUS_MAP",
    "SynthesisOptions",
    "check_assumptions",
    "hinf_norm",
    "hinfsyn",
    "lft",
]
