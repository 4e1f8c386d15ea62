"""spatial_hinf: global (spatial) preview H-infinity feedforward for flexible stages.

Implements de Rozario, Voorhoeve, Aangenent & Oomen, "Global feedforward control
of spatio-temporal mechanical systems", IFAC-PapersOnLine 50(1), 2017:

1. :func:`fit_modal` -- grey-box modal model from MIMO FRF data (eqs. 2-4);
2. :func:`complete_shapes` -- mode shapes as functions on the stage (eq. 3);
3. :func:`spatial_gram`, :func:`spatial_factor` -- the spatial norm (eq. 6, Lemma 1);
4. :func:`hinfsyn` -- certified H-infinity synthesis (LMI and Riccati);
5. :func:`design_global_feedforward` -- the preview feedforward of eq. (9);
6. :mod:`spatial_hinf.simulation` -- the wafer-stage study of Sec. 5;
7. :func:`performance_limit`, :func:`design_trajectory_feedforward` -- the true
   limits of a layout and forces for a known move and path (beyond the paper).
"""

from .errors import (
    CertificateError,
    InfeasibleError,
    InputError,
    RankDeficientError,
    SolverError,
    SpatialHinfError,
)
from .estimate import estimate_frf, simulate_records
from .feedforward import (
    FeedforwardDesign,
    default_reference_weight,
    design_global_feedforward,
    design_local_feedforward,
    load_design,
)
from .identification import ModalFit, fit_modal
from .io import read_frf, write_frf
from .limits import performance_limit
from .modal import FrequencyResponse, ModalModel
from .plant import GeneralizedPlant, lowpass2, preview_plant, reference_weight
from .plate import FreeFreePlate
from .shapes import ModeShapes, complete_shapes
from .spatial import Disc, Polygon, Rectangle, spatial_factor, spatial_gram, spatial_norm
from .sweep import SweepResult, sweep
from .synthesis import HinfResult, check_assumptions, hinf_norm, hinfsyn
from .trajectory import design_trajectory_feedforward
from .wafer_stage import WaferStage

__version__ = "0.1.0"

__all__ = [
    "CertificateError",
    "Disc",
    "FeedforwardDesign",
    "GeneralizedPlant",
    "HinfResult",
    "ModalFit",
    "ModeShapes",
    "Polygon",
    "Rectangle",
    "SweepResult",
    "check_assumptions",
    "complete_shapes",
    "default_reference_weight",
    "estimate_frf",
    "design_global_feedforward",
    "design_local_feedforward",
    "design_trajectory_feedforward",
    "fit_modal",
    "hinf_norm",
    "hinfsyn",
    "load_design",
    "lowpass2",
    "performance_limit",
    "preview_plant",
    "read_frf",
    "reference_weight",
    "simulate_records",
    "spatial_factor",
    "spatial_gram",
    "spatial_norm",
    "sweep",
    "write_frf",
    "FreeFreePlate",
    "FrequencyResponse",
    "InfeasibleError",
    "InputError",
    "ModalModel",
    "RankDeficientError",
    "SolverError",
    "SpatialHinfError",
    "WaferStage",
    "__version__",
]
