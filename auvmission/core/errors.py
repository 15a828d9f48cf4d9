"""One exception hierarchy for every user-facing failure.

Each error subclasses the builtin it most resembles (as rasterio does), so library users can catch
``ValueError`` while the CLI catches :class:`AuvMissionError` and prints a single line. Messages
say what is wrong, where, and what to do.
"""

from __future__ import annotations


class AuvMissionError(Exception):
    """Base class. ``exit_code`` is what the CLI returns for it."""

    exit_code = 2


class InputError(AuvMissionError, ValueError):
    """A bad argument or option."""


class BathymetryError(AuvMissionError, ValueError):
    """A raster that cannot be used as bathymetry."""


class FeatureError(AuvMissionError, ValueError):
    """Features that cannot be computed or do not match the bathymetry."""


class VehicleError(AuvMissionError, ValueError):
    """A vehicle profile that is missing or invalid."""


class PlanningError(AuvMissionError, RuntimeError):
    """A planning problem with no feasible answer."""


class MissionFormatError(AuvMissionError, ValueError):
    """A mission file that cannot be read or a mission that cannot be written in a format."""


class OutputExistsError(AuvMissionError, FileExistsError):
    """An output path that already exists (use --overwrite)."""


class MissingDependencyError(AuvMissionError, ImportError):
    """An optional dependency that is not installed."""


class ModelError(AuvMissionError, ValueError):
    """A learned-feature model file that cannot be used."""


class ValidationFailed(AuvMissionError):
    """A mission that failed the pre-dive validation gate."""

    exit_code = 3

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class VehicleRefused(AuvMissionError):
    """The vehicle refused a mission (an error ACK) or holds something else than the file."""

    exit_code = 4


class LinkError(AuvMissionError, ConnectionError):
    """No answer from the vehicle on the link (no heartbeat, or a protocol timeout)."""

    exit_code = 5


class AuvMissionWarning(UserWarning):
    """Base class of auvmission's own warnings: something the user should know that does not
    stop the command (the CLI prints each as one ``warning:`` line, once)."""


class BathymetryWarning(AuvMissionWarning):
    """A raster read with a correction the user should know of (implausible values dropped)."""


class SchedulerError(AuvMissionError, RuntimeError):
    """A Dask scheduler that cannot be reached, has no workers or went away."""
