"""The reconstruction pipeline: a point cloud in, a closed LoD-2 mesh out.

`reconstruct` checks the input (footprint crop, thinning, up axis, one building), then runs the
method's steps (`reconstruction.steps`: prepare, join predictions, infer roof and walls,
search the arrangements, measure) once, or twice under ``complete="auto"``
(`completion.policy.reconstruct_auto`), and returns the model in the input's coordinates.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .completion.policy import CompletionPolicy, complete_scan, reconstruct_auto
from .errors import BuildingError, DoubtfulModelWarning, EmptyInputError, ReconstructionFailed
from .geometry.frame import UP_AXES, Recentred, as_points, detect_up
from .reconstruction.candidates import CandidateConfig
from .reconstruction.energy import EnergyConfig
from .reconstruction.extrude import ExtrudeConfig, result_on_footprint
from .reconstruction.optimize import OptimizeConfig, thin_cloud
from .reconstruction.planes import PlaneConfig
from .reconstruction.predicted import PredictedConfig, check_predicted
from .reconstruction.quality import FitReport, QualityGate
from .reconstruction.result import ReconstructionResult
from .reconstruction.roof import RoofConfig
from .reconstruction.search import SearchConfig
from .reconstruction.select import SelectConfig, SolverReport
from .reconstruction.split import SplitConfig, check_one_building
from .reconstruction.steps import prepare, reconstruct_prepared
from .reconstruction.walls import WallConfig

__all__ = ["ReconstructionConfig", "ReconstructionResult", "reconstruct"]


@dataclass(frozen=True)
class ReconstructionConfig:
    """All parameters of `reconstruct`, one dataclass per stage.

    Attributes
    ----------
    optimize, planes, walls, roof, candidates, energy, select : stage configs
        See `OptimizeConfig`, `PlaneConfig`, `WallConfig`, `RoofConfig`, `CandidateConfig`,
        `EnergyConfig`, `SelectConfig`, in the order the stages run.
    seed : int
        Seeds every random choice (RANSAC, spacing estimate).
    up : str
        The cloud's up axis: ``"auto"`` (default: `frame.detect_up` from the normals; Z-up
        unless another axis clearly faces up), or one of ``"z"``, ``"y"``, ``"x"``, ``"-z"``,
        ``"-y"``, ``"-x"`` (Y-up: many photogrammetry and mesh tools).
    complete : bool or "auto"
        True: run the completion network and join its predicted points to the input through
        the ``predicted`` door (METHOD.md part 2, step 1). ``"auto"``: reconstruct without it
        first, and complete only when that model shows a hole (`completion.policy.CompletionPolicy`):
        the default, since on the incomplete benchmark it is never worse than False on a
        pattern's mean volume error and leaves the complete, airborne and real sets as they are
        or better (benchmarks/results/incomplete.md, reconstruction_complete_auto.md). False:
        never complete.
    completion_policy : CompletionPolicy
        When ``"auto"`` completes, and which model it keeps.
    quality : QualityGate
        When a closed model is doubtful against its points (``ReconstructionResult.flags``).
    completion_model : str or None
        Path of the generator's ``.onnx``. None: the bundled ones, `network.DEFAULT_MODEL`,
        and `network.AIRBORNE_MODEL` for an airborne scan: with ``"auto"`` one whose outline
        looks cut (`completion.policy.CompletionPolicy.model_for`), with True one whose planes hold hardly
        any wall (`completion.policy.CompletionPolicy.model_for_planes`).
    completion_draws : int
        Samplings of the network's input whose points together complete the scan
        (`network.predict_missing`'s ``draws``), with ``complete=True`` and in ``"auto"``'s
        completed reconstruction. The checks that ask the network without completing
        (``"auto"``'s extent check and a cut above the walls' roof) take one. One by default:
        at 2 or 4, `benchmarks/rules.py`'s real top crops come back 10 better, 12 worse and 9
        better, 13 worse, and 7 and 5 whole real models worse in RMS (`benchmarks/results/
        rules_tried.md`).
    predicted : PredictedConfig
        How predicted points (``reconstruct(..., predicted=)`` or ``complete=True``) become
        support: dropped where the scan saw the surface, snapped onto observed planes, densified
        to the observed spacing (see `predicted`).
    roof_only_weights : (3,) tuple of float or None
        Fitting, coverage and complexity weights that replace ``energy``'s when the scan lacks
        walls and they are inferred (`WallReport.lacks_walls`); None keeps ``energy``'s.
        Inferred walls carry even virtual support, so their fitting and coverage say little
        about the shape, while closing a roof part adds sharp wall edges: with PolyFit's
        weights, leaving a higher or lower roof part out was often cheaper than closing it.
        Chosen on the first half of City3D (median planar-point RMS 0.155 m for
        (0.7, 0.15, 0.15) and (0.75, 0.2, 0.05), 0.167 m for PolyFit's; the first has the
        larger complexity weight and matched more synthetic airborne face counts), see
        ``benchmarks/ablate_real.py``.
    search : SearchConfig
        When the arrangement is widened and how long each selection may take (`search`).
    split : SplitConfig
        Without a footprint, a cloud that clearly holds several buildings apart in plan is
        refused with `SeveralBuildingsError` (`split.check_one_building`): reconstruct each of
        `split_buildings` instead. One model of several buildings would be closed and wrong.
    on_footprint : ExtrudeConfig or None
        With a footprint, a closed model's roof is put on it (`extrude.result_on_footprint`, as
        3DBAG's extruder does): its walls stand on the footprint's edges, so that neighbours
        share their party walls. None: the model stands on its own regularised outline. With
        the truth's plan as the footprint, on the 120 real 25% crops of
        `benchmarks/results/generalisation.md`, ``"auto"`` brings 89 within 5% of the whole
        scan's model, 80 on its own outline (plain 81 and 76; the ``_own_walls`` rows).
    footprint_buffer : float
        With a footprint, only the points over it grown by this (metres) are reconstructed: a
        cloud cut from a tile holds its neighbours' roofs, whose planes would enter the
        arrangement. 0.5 m takes a roof's usual overhang. On City3D's large block, 0.5 m gives a
        closed model at 0.24 m RMS, 1 m lets a neighbour's roof in (RMS 4.3 m), and the whole
        cloud gave RMS 14 m (benchmarks/results/scaling.md).
    """

    optimize: OptimizeConfig = field(default_factory=OptimizeConfig)
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    walls: WallConfig = field(default_factory=WallConfig)
    roof: RoofConfig = field(default_factory=RoofConfig)
    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    roof_only_weights: tuple | None = (0.7, 0.15, 0.15)
    select: SelectConfig = field(default_factory=SelectConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    seed: int = 0
    up: str = "auto"
    complete: bool | str = "auto"
    completion_policy: CompletionPolicy = field(default_factory=CompletionPolicy)
    quality: QualityGate = field(default_factory=QualityGate)
    completion_model: str | None = None
    completion_draws: int = 1
    predicted: PredictedConfig = field(default_factory=PredictedConfig)
    footprint_buffer: float = 0.5
    split: SplitConfig = field(default_factory=SplitConfig)
    on_footprint: ExtrudeConfig | None = field(default_factory=ExtrudeConfig)

    def __post_init__(self):
        weights = self.roof_only_weights
        if self.up != "auto" and self.up not in UP_AXES:
            raise ValueError(f"up must be 'auto' or one of {sorted(UP_AXES)}, not {self.up!r}")
        if not (np.isfinite(self.footprint_buffer) and self.footprint_buffer >= 0):
            raise ValueError(f"footprint_buffer must be a non-negative number of metres, not {self.footprint_buffer!r}")
        from .completion.network import check_draws

        check_draws(self.completion_draws, "completion_draws")
        if self.complete not in (True, False, "auto"):
            raise ValueError(f"complete must be True, False or 'auto', not {self.complete!r}")
        if weights is not None and (len(weights) != 3 or not all(np.isfinite(w) and w >= 0 for w in weights)):
            raise ValueError(f"roof_only_weights must be None or three non-negative numbers (fitting, coverage, complexity), not {weights!r}")


def reconstruct(cloud, config: ReconstructionConfig | None = None, return_result: bool = False, footprint=None, predicted=None):
    """Reconstruct a closed LoD-2 model from a building point cloud.

    Parameters
    ----------
    cloud : o3d.geometry.PointCloud, o3d.t.geometry.PointCloud or (N, 3) array
        Building points in metres, any frame (projected coordinates are fine).
    config : ReconstructionConfig, optional
    return_result : bool
        Return a `ReconstructionResult` (mesh, polygons, planes, timings, solver report,
        watertightness) instead of the mesh alone.
    footprint : optional
        Building footprint ((K, 2) ring in the input's frame, shapely Polygon, GeoJSON, or a
        path to a GeoJSON / OBJ ring); replaces the roof outline when walls are inferred.
    predicted : o3d.geometry.PointCloud or (M, 3) array, optional
        Points a completion predicted for the missing region (any network's), in the cloud's
        own frame. They are weighted to the observed density where they fill a hole and
        dropped where the scan saw the surface (`predicted`); ``config.complete`` adds the
        bundled generator's through the same door.

    Returns
    -------
    o3d.geometry.TriangleMesh or ReconstructionResult
        The mesh is closed, manifold and outward-oriented. With ``return_result=True`` a model
        that failed the check is returned with ``watertight=False``; without it, that raises.
        A closed model that fails the quality checks against its points (`quality.QualityGate`)
        comes back with ``flags`` set, or with a `DoubtfulModelWarning` without
        ``return_result``; one that explains too few of its points to be the building
        (``"explains_little"``) raises without ``return_result`` and is not
        `ReconstructionResult.usable` with it.

    Raises
    ------
    EmptyInputError, NonFiniteInputError
        Bad input.
    PredictedPointsError
        ``predicted`` is not an (M, 3) array or lies in another frame than the cloud.
    SeveralBuildingsError
        No footprint, and the cloud clearly holds several buildings apart in plan
        (`split_buildings` cuts it).
    NotEnoughPlanesError
        Fewer than four planes found (one wall, a line of points, ...).
    ReconstructionFailed
        No closed model could be selected, or (``return_result=False``) the model failed the
        manifold check or explains too few of its points (`quality.QualityGate.min_explained`).
    """
    config = config or ReconstructionConfig()
    try:
        start = time.perf_counter()
        world, footprint, predicted, up = _input(cloud, config, footprint, predicted)
        input_seconds = time.perf_counter() - start
        if config.complete == "auto" and predicted is None:
            result = reconstruct_auto(world, config, footprint)
        else:
            result = _reconstruct_once(world, config, footprint, predicted, require_closed=not return_result)
        result = _on_footprint(result, world, footprint, config)
        result.timings = {"input": input_seconds, **result.timings}
        if up != "z":
            result = _turned_back(result, UP_AXES[up], up)
        return result if return_result else _deliver(result)
    except BuildingError:
        raise
    except Exception as error:
        # A dependency's exception (numpy, scipy, Open3D, manifold3d, shapely) is a bug of ours
        # or an input we did not foresee; the user gets our type, the stage, and the cause.
        raise ReconstructionFailed(
            f"internal error in the {_failing_stage(error)} stage: {type(error).__name__}: {error}; "
            "please report it with the input (a different seed or PlaneConfig.distance may avoid it)"
        ) from error


def _input(cloud, config: ReconstructionConfig, footprint, predicted):
    """The cloud ((N, 3), the input's frame) over its footprint, thinned, turned Z-up, checked to
    hold one building; the predictions turned with it; and the cloud's up axis."""
    world = as_points(cloud, name="cloud")
    if footprint is not None:
        from .io.footprints import footprint_polygon

        # Read once (a path is a file to parse), a shapely Polygon in the input's frame after.
        footprint = footprint_polygon(footprint, np.zeros(3))
        world = _over_footprint(world, footprint, config)
    world = _thinned(world, config)
    up = detect_up(world, seed=config.seed) if config.up == "auto" else config.up
    if up != "z":
        # Turned exactly (a signed permutation) to Z-up, and the model turned back at the end.
        world = world @ UP_AXES[up].T
        if predicted is not None:
            predicted = as_points(predicted, name="predicted") @ UP_AXES[up].T
        if footprint is not None:
            raise ReconstructionFailed(f"a footprint is given in plan (x, y), but the cloud's up axis is {up}: "
                                       "pass a Z-up cloud with it, or ReconstructionConfig(up='z')")
    if footprint is None:
        check_one_building(world, config.split)
    return world, footprint, predicted, up


def _reconstruct_once(world: np.ndarray, config: ReconstructionConfig, footprint, predicted,
                      require_closed: bool) -> ReconstructionResult:
    """One pass of the steps: with ``complete=True``, the network's points join any given ones."""
    given = check_predicted(predicted, world, config.predicted) if predicted is not None else np.zeros((0, 3))
    prepared = prepare(world, config)
    timings = {}
    if config.complete is True:
        # After the planes: they tell an airborne scan, which the network trained on roofs completes.
        start = time.perf_counter()
        given = np.concatenate([given, complete_scan(world, prepared, config)])
        timings["complete"] = time.perf_counter() - start
    return reconstruct_prepared(prepared, config, footprint, given, require_closed=require_closed, timings=timings)


def _on_footprint(result: ReconstructionResult, world: np.ndarray, footprint, config: ReconstructionConfig):
    """A closed model with a footprint given (a shapely Polygon, `_input`'s), its roof put on
    that footprint (``config.on_footprint``); any other result as it is."""
    if footprint is None or config.on_footprint is None or not result.watertight:
        return result
    start = time.perf_counter()
    on, _ = result_on_footprint(result, footprint, config.on_footprint, points=world, gate=config.quality)
    on.timings = {**result.timings, "on_footprint": time.perf_counter() - start}
    return on


def _deliver(result: ReconstructionResult):
    """The mesh of a result, for a caller that asked for the mesh alone: an open model raises."""
    if not result.watertight:
        raise ReconstructionFailed(f"no closed model ({result.summary()}); pass return_result=True to inspect it")
    _refuse_or_warn(result.flags, result.fit, result.solver)
    return result.mesh


def _thinned(world: np.ndarray, config: ReconstructionConfig) -> np.ndarray:
    """The cloud, thinned once (`optimize.thin_cloud`) in a recentred frame, in the input's frame.

    Every later step, the completion and both passes of ``complete="auto"`` included, works on
    this cloud, so a dense scan costs little more than a sparse one of the same building.
    """
    if len(world) <= config.optimize.thin_above:
        return world  # as given, to the bit: the round trip through the local frame is not exact
    frame = Recentred.around(world)
    return frame.to_world(thin_cloud(frame.to_local(world), config.optimize, seed=config.seed))


def _over_footprint(world: np.ndarray, footprint, config: ReconstructionConfig) -> np.ndarray:
    """The points over the footprint (grown by ``config.footprint_buffer``): a cloud cut from a tile
    holds its neighbours' roofs too, and their planes would enter the arrangement."""
    from .io.footprints import crop_to_footprint

    inside = crop_to_footprint(world, footprint, config.footprint_buffer)
    if len(inside) < config.planes.min_support + 3:
        box = np.stack([world.min(axis=0)[:2], world.max(axis=0)[:2]]).round(1).tolist()
        raise EmptyInputError(f"{len(inside)} of the cloud's {len(world)} points lie over the footprint (grown by "
                              f"{config.footprint_buffer} m); the cloud spans {box} in x, y: are both in the same "
                              "coordinate reference system?")
    return inside


def _turned_back(out, rotation: np.ndarray, up: str):
    """A mesh or result of a cloud turned Z-up by ``rotation``, in the cloud's own axes."""
    from .geometry.polygons import Polygon

    mesh = out.mesh
    mesh.vertices = type(mesh.vertices)(np.asarray(mesh.vertices) @ rotation)
    mesh.compute_triangle_normals()
    out.polygons = [Polygon(p.outer @ rotation, [h @ rotation for h in p.holes], p.normal @ rotation, p.label)
                    for p in out.polygons]
    out.up = up
    return out


def _refuse_or_warn(flags: list, fit: FitReport, solver: SolverReport) -> None:
    """What a caller that asked for the mesh alone (no flags to read) is told of a closed model's
    flags: a model that explains too few of its points (`quality.QualityGate.min_explained`) is
    no model of the building, worse than an error, so it is one; a doubtful one comes with a
    `DoubtfulModelWarning`."""
    if "explains_little" in flags:
        hint = (f"the face selection stopped at its time limit on {solver.n_variables} variables: raise "
                "SelectConfig.time_limit" if solver.status == "time_limit" else "check the cloud is one building in metres")
        raise ReconstructionFailed(
            f"the closed model explains only {fit.within:.0%} of the scanned points within {fit.tolerance:.2g} m "
            f"(RMS {fit.rms:.2f} m): it is not a model of this building; {hint}, or pass return_result=True to inspect it"
        )
    if flags:
        import warnings

        # stacklevel 4: reconstruct -> _deliver -> here; the warning points at the caller.
        warnings.warn(f"the model is closed but doubtful against its points ({', '.join(flags)}; "
                      f"{fit.within:.0%} within {fit.tolerance:.2g} m, RMS {fit.rms:.2f} m): pass return_result=True "
                      "to inspect it", DoubtfulModelWarning, stacklevel=4)


def _failing_stage(error: BaseException) -> str:
    """The o3d_building module (one module a stage) nearest where ``error`` was raised."""
    import traceback

    stage = "pipeline"
    for frame in traceback.extract_tb(error.__traceback__):
        parts = frame.filename.replace("\\", "/").split("/")
        if "o3d_building" in parts[:-1]:
            stage = parts[-1].removesuffix(".py")
    return stage


