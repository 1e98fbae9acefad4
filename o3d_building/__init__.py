"""o3d_building: watertight LoD-2 building models from incomplete point clouds.

Free functions that take Open3D objects (or numpy arrays) and return Open3D objects.
"""

from . import samples, synthetic
from .errors import (
    BuildingError, DegenerateInputError, DoubtfulModelWarning, EmptyInputError, FootprintError,
    MissingDependencyError, ModelFileError, NonFiniteInputError, NotEnoughPlanesError, PointCloudReadError,
    PredictedPointsError, ReconstructionFailed, SeveralBuildingsError, UpAxisError, WorkerStartError,
)
from .io.clouds import read_mesh, read_point_cloud, write_mesh, write_point_cloud
from .io.cityjson import to_cityjson, write_cityjson
from .reconstruction.optimize import OptimizeConfig
from .reconstruction.planes import PlaneConfig
from .reconstruction.predicted import PredictedConfig
from .reconstruction.roof import RoofConfig
from .reconstruction.walls import WallConfig
from .reconstruction.candidates import CandidateConfig
from .reconstruction.energy import EnergyConfig
from .reconstruction.select import SelectConfig
from .reconstruction.search import SearchConfig
from .reconstruction.quality import QualityGate
from .reconstruction.extrude import ExtrudeConfig
from .reconstruction.split import SplitConfig, split_buildings
from .completion.network import CompletionModel, complete
from .completion.policy import CompletionPolicy
from .pipeline import ReconstructionConfig, ReconstructionResult, reconstruct
from .city.batch import BatchItem, reconstruct_files
from .city.tile import TileConfig, reconstruct_tile
from .render import render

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
    "SearchConfig",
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
    "WorkerStartError",
    "DoubtfulModelWarning",
    "RoofConfig",
    "PredictedConfig",
    "CompletionPolicy",
    "QualityGate",
    "ExtrudeConfig",
]
