"""Exception hierarchy of :mod:`spatial_hinf`.

Every exception derives from :class:`SpatialHinfError` and from the built-in
exception a user would naturally catch (``ValueError`` for bad input,
``RuntimeError`` for numerical failures), following python-control's
``ControlDimension(ValueError)`` convention.
"""

from __future__ import annotations

__all__ = [
    "SpatialHinfError",
    "InputError",
    "RankDeficientError",
    "InfeasibleError",
    "SolverError",
    "CertificateError",
]


class SpatialHinfError(Exception):
    """Base class of every exception raised by :mod:`spatial_hinf`.

    Attributes
    ----------
    attempts : tuple
        For synthesis failures: the :class:`~spatial_hinf.synthesis.Attempt` records of
        every strategy :func:`~spatial_hinf.hinfsyn` tried (empty otherwise).
    """

    attempts: tuple = ()


class InputError(SpatialHinfError, ValueError):
    """An argument has the wrong shape, type, value or is not finite.

    The message names the argument, what was expected and what was found.
    """


class RankDeficientError(InputError):
    """A matrix that must be positive definite is (numerically) singular.

    Raised, e.g., by :func:`spatial_hinf.spatial_factor` when mode shapes are
    not linearly independent on the domain; the message names the offending
    modes.
    """


class InfeasibleError(SpatialHinfError, RuntimeError):
    """The synthesis problem has no solution (e.g. no stabilising controller).

    The message contains a hint on the likely cause, such as an unstable mode
    that the measurement cannot detect.
    """


class SolverError(SpatialHinfError, RuntimeError):
    """A numerical solver failed; the message gives its status and what to try."""


class CertificateError(SpatialHinfError, RuntimeError):
    """A solver's answer failed independent verification.

    Raised when a returned controller does not stabilise the closed loop or its
    independently recomputed H-infinity norm exceeds the claimed bound.
    """
