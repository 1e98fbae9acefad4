"""o3d_building: watertight LoD-2 building models from incomplete point clouds.

Free functions that take Open3D objects (or numpy arrays) and return Open3D objects.
"""

from . import samples, synthetic
from .errors import (
    BuildingError,
    DegenerateInputError,
    DoubtfulModelWarning,
    EmptyInputError,
    FootprintError,
    MissingDependencyError,
    ModelFileError,
    NonFiniteInputError,
    NotEnoughPlanesError,
    PointCloudReadError,
    PredictedPointsError,
    ReconstructionFailed,
    SeveralBuildingsError,
    UpAxisError,
)
from .io import read_mesh, read_point_cloud, write_mesh, write_point_cloud
from .candidates import CandidateConfig
from .complete import CompletionModel, complete
from .energy import EnergyConfig
from .export import to_cityjson, write_cityjson
from .batch import BatchItem, reconstruct_files
from .optimize import OptimizeConfig
from .planes import PlaneConfig
from .policy import CompletionPolicy, QualityGate
from .predicted import PredictedConfig
from .roof import RoofConfig
from .pipeline import ReconstructionConfig, ReconstructionResult, reconstruct
from .select import SelectConfig
from .split import SplitConfig, split_buildings
from .tile import TileConfig, reconstruct_tile
from .render import render
from .walls import WallConfig

__version__ = "0.1.0"

__all__ = [
    "reconstruct",
    "split_buildings",
    "SplitConfig",
    "reconstruct_tile",
    "TileConfig",
    "render",
    "complete",
    "CompletionModel",
    "ReconstructionConfig",
    "ReconstructionResult",
    "OptimizeConfig",
    "PlaneConfig",
    "WallConfig",
    "CandidateConfig",
    "EnergyConfig",
    "SelectConfig",
    "read_point_cloud",
    "write_point_cloud",
    "read_mesh",
    "write_mesh",
    "to_cityjson",
    "write_cityjson",
    "reconstruct_files",
    "BatchItem",
    "samples",
    "synthetic",
    "BuildingError",
    "EmptyInputError",
    "NonFiniteInputError",
    "PointCloudReadError",
    "MissingDependencyError",
    "NotEnoughPlanesError",
    "ReconstructionFailed",
    "ModelFileError",
    "PredictedPointsError",
    "UpAxisError",
    "SeveralBuildingsError",
    "FootprintError",
    "DegenerateInputError",
    "DoubtfulModelWarning",
    "RoofConfig",
    "PredictedConfig",
    "CompletionPolicy",
    "QualityGate",
]
