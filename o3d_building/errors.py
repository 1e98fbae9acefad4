"""Typed errors raised by o3d_building.

Every public function turns bad input into one of these, with a message that says what was wrong
and what the user can do, instead of letting a low-level exception from a dependency escape.
"""

from __future__ import annotations

__all__ = [
    "BuildingError",
    "EmptyInputError",
    "NonFiniteInputError",
    "PointCloudReadError",
    "MeshWriteError",
    "MissingDependencyError",
    "NotEnoughPlanesError",
    "ReconstructionFailed",
    "ModelFileError",
    "PredictedPointsError",
    "UpAxisError",
    "SeveralBuildingsError",
    "FootprintError",
    "DegenerateInputError",
    "WorkerStartError",
    "DoubtfulModelWarning",
]


class BuildingError(Exception):
    """Base class of every error this library raises on purpose."""


class EmptyInputError(BuildingError, ValueError):
    """The input holds no points (or too few to work with)."""


class NonFiniteInputError(BuildingError, ValueError):
    """The input holds NaN or infinite coordinates."""


class PointCloudReadError(BuildingError, OSError):
    """A point-cloud file is missing, unreadable or not in the format its name says."""


class MeshWriteError(BuildingError, OSError):
    """A mesh could not be written (unknown extension, unwritable path)."""


class MissingDependencyError(BuildingError, ImportError):
    """An optional dependency is needed for this feature; the message names the extra."""


class NotEnoughPlanesError(BuildingError, ValueError):
    """Too few planes were found to enclose a volume."""


class ReconstructionFailed(BuildingError, RuntimeError):
    """The pipeline ran but could not produce a closed, manifold model."""


class ModelFileError(BuildingError, OSError):
    """A completion model file (ONNX + JSON card) is missing or does not match its card."""


class PredictedPointsError(BuildingError, ValueError):
    """Predicted points (``reconstruct(..., predicted=...)``) have the wrong shape or lie in
    another frame than the cloud."""


class UpAxisError(BuildingError, ValueError):
    """A cloud's up axis could not be decided (``ReconstructionConfig.up="auto"``); the message
    names the parameter to set."""


class SeveralBuildingsError(BuildingError, ValueError):
    """A cloud given to `reconstruct` clearly holds several buildings apart in plan; the message
    names `split_buildings`."""


class FootprintError(BuildingError, ValueError):
    """A footprint (``reconstruct(..., footprint=)``, a tile's footprints) is missing, holds no
    polygon, or is not a valid ring with an area."""


class DegenerateInputError(BuildingError, ValueError):
    """The points have no extent where a step needs one: their plan outline has no area (they
    lie on a line in plan, a wall seen edge-on)."""


class WorkerStartError(BuildingError, RuntimeError):
    """A worker process of a tile or folder run died before it could take a job: the libraries
    did not import there (a system library missing, as libGL or libusb for Open3D), or the
    script that started the run lacks an ``if __name__ == "__main__":`` guard (workers are
    spawned, and import that script again). Each building would otherwise be reported crashed."""


class DoubtfulModelWarning(UserWarning):
    """A closed model fails quality checks against its own points (a sliver, a part left out):
    ``reconstruct(..., return_result=True).flags`` says which."""


def require(module: str, extra: str, feature: str):
    """Import an optional dependency or raise `MissingDependencyError` naming the extra.

    Parameters
    ----------
    module : str
        Importable module name, e.g. ``"laspy"``.
    extra : str
        The ``o3d_building`` extra that installs it, e.g. ``"las"``.
    feature : str
        What the caller wanted to do, for the message.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            f"{feature} needs the optional package {module!r}: "
            f"pip install 'o3d_building[{extra}]'"
        ) from exc
