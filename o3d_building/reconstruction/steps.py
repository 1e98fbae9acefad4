"""The method's steps for one building, in the order they run, each returning a named result.

prepare (recentre, optimise, planes) -> join predictions (a completion's points made into
support) -> infer the roof and walls a scan lacks -> search the arrangements (candidates,
energy, selection, mesh: `search`) -> measure the model against its points. Everything here
works in the recentred local frame (metres); the result's mesh and polygons are turned back to
the input's frame. `pipeline.reconstruct` runs these steps; ``complete="auto"`` runs them twice
(`completion.policy.reconstruct_auto`), sharing the first step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import EmptyInputError, NotEnoughPlanesError, ReconstructionFailed
from ..geometry.frame import Recentred
from ..geometry.polygons import to_open3d_mesh
from .optimize import optimize_cloud
from .outline import oblique_edges
from .planes import detect_planes
from .predicted import (
    height_over_roof, join_predicted, polygon_support, prediction_scatter, predicted_support, support_share,
    wall_share,
)
from .quality import (
    FitReport, footprint_faces, model_fit, open_plan, outline_fill, plan_footprint, plan_rings, unobserved_share,
)
from .result import ReconstructionResult
from .roof import RoofReport, infer_roof
from .search import Selection, search_arrangements
from .walls import WallReport, infer_walls

__all__ = ["Prepared", "Joined", "Inferred", "Measures", "prepare", "join_predictions", "infer_roof_and_walls", "measure",
           "reconstruct_prepared"]

# A closed polyhedron needs at least four planes (a tetrahedron).
_MIN_PLANES = 4


@dataclass
class Prepared:
    """The scanned cloud's first step (optimise, planes), which both passes of
    ``complete="auto"`` share: the completion joins after the planes. Local frame, metres."""

    frame: Recentred
    local: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    spacing: float
    planes: list
    timings: dict


@dataclass
class Joined:
    """The scan with a completion's points joined as support (`predicted`).

    ``points[n_observed:]`` are predicted; ``kept`` of the ``given`` predictions survived the
    drop on seen surfaces (``as_walls`` of the dropped ones were taken for a wall's scatter),
    ``kept_world`` in the input's frame. ``scatter``: `predicted.prediction_scatter` (inf without
    predictions); ``cut_top``: the walls' sloped tops were taken for a cut's edge."""

    points: np.ndarray
    normals: np.ndarray
    planes: list
    n_observed: int
    given: int = 0
    kept: int = 0
    as_walls: int = 0
    kept_world: np.ndarray = None
    scatter: float = float("inf")
    cut_top: bool = False


@dataclass
class Inferred:
    """The support after the roof and walls a scan lacks were inferred: ``points[n_scanned:]``
    are virtual (inferred roof or wall points)."""

    points: np.ndarray
    planes: list
    n_scanned: int
    roof: RoofReport
    walls: WallReport


@dataclass
class Measures:
    """How a closed model stands against its points (`quality`)."""

    fit: FitReport
    flags: list
    plan: object  # the footprint's shapely geometry (local frame), None for an open model
    predicted_share: np.ndarray
    inferred_share: np.ndarray
    unobserved: float = float("nan")  # the plan's share over no observed point (`quality.unobserved_share`)
    wall_share: float = 0.0  # the scan's share of points on near-vertical planes (`predicted.wall_share`)


def prepare(world: np.ndarray, config) -> Prepared:
    """Recentre, check, optimise ``world`` ((N, 3), the input's frame) and detect its planes."""
    start = time.perf_counter()
    if len(world) < config.planes.min_support + 3:
        raise EmptyInputError(f"cloud has {len(world)} points; at least {config.planes.min_support + 3} are needed")
    frame = Recentred.around(world)
    local = frame.to_local(world)
    # Spread along the principal axes: a second axis thinner than the plane tolerance means the
    # points lie on a line (in any direction), and nothing can be enclosed.
    sample = local if len(local) <= 5000 else local[np.random.default_rng(config.seed).choice(len(local), 5000, replace=False)]
    spread = np.linalg.svd(sample - sample.mean(axis=0), compute_uv=False) / np.sqrt(len(sample))
    if spread[1] < config.planes.distance:
        raise NotEnoughPlanesError(
            f"the points spread {spread.round(3).tolist()} m along their principal axes: they lie on a line, "
            "so no volume can be enclosed"
        )
    points, normals, spacing = optimize_cloud(local, config.optimize, seed=config.seed)
    optimized = time.perf_counter()
    planes = detect_planes(points, normals, spacing, config.planes, seed=config.seed)
    return Prepared(frame, local, points, normals, spacing, planes,
                    {"optimize": optimized - start, "planes": time.perf_counter() - optimized})


def join_predictions(prepared: Prepared, given: np.ndarray, roof_config, config) -> Joined:
    """Make ``given`` predictions ((M, 3), the input's frame) into support for the scan's planes."""
    joined = Joined(prepared.points, prepared.normals, prepared.planes, len(prepared.points), given=len(given),
                    kept_world=np.zeros((0, 3)))
    if not len(given):
        return joined
    local = prepared.frame.to_local(given)
    # How precise the predictions are decides twice: whether a roof the walls show outranks
    # them, and whether faces on them are flagged.
    scatter = prediction_scatter(local)
    local, settings, cut_top = _under_shown_roof(local, scatter, prepared, roof_config, config)
    support = predicted_support(local, prepared.points, prepared.spacing, prepared.planes, settings, seed=config.seed)
    points, normals, planes, n_observed = join_predicted(prepared.points, prepared.normals, prepared.planes, support,
                                                         prepared.spacing, config.planes, seed=config.seed, config=settings)
    return Joined(points, normals, planes, n_observed, len(given), support.n_kept, support.n_as_walls,
                  prepared.frame.to_world(support.centres), scatter, cut_top)


def _under_shown_roof(predicted: np.ndarray, scatter: float, prepared: Prepared, roof_config, config):
    """The predictions (local frame) that a roof shown by the scan's walls leaves in play, how
    they may be used (`PredictedConfig`), and whether the walls' sloped tops were taken for a
    cut (`roof.RoofReport.cut_top`).

    A scan without its roof whose walls' top edges give sloped planes (gable ends, a shed's
    sides) shows its roof, which is inferred from the walls as for a scan without predictions.
    The predictions on that roof or above it are dropped, and the others may only extend
    observed planes across holes (snapped), not form planes of their own: a network's scatter
    would otherwise give planes the walls contradict. Three exceptions keep all the
    predictions: walls with only level tops (a flat, hip or pyramid roof: a guess), predictions
    nearly all well above the walls' roof (the walls' tops are then a crop's edge:
    `PredictedConfig.cut_top_share`), and predictions as precise as a scan
    (`PredictedConfig.trusted_scatter`). The cut is told for precise predictions too:
    ``complete="auto"`` keeps a completion of such a scan only on a cut.
    """
    settings = config.predicted
    if settings.shown_roof_band is None or len(predicted) == 0:
        return predicted, settings, False
    report = infer_roof(prepared.points, prepared.planes, prepared.spacing, roof_config, config.seed, config.walls.outline)[2]
    if report.from_walls != "sloped":
        return predicted, settings, False
    rise = height_over_roof(predicted, report.roof_points)
    if settings.marks_a_cut(rise):
        return predicted, settings, True
    if scatter <= settings.trusted_scatter:
        return predicted, settings, False
    return predicted[rise <= -settings.shown_roof_band], replace(settings, max_free_planes=0), False


def infer_roof_and_walls(joined: Joined, prepared: Prepared, footprint, roof_config, config) -> tuple[Inferred, dict]:
    """Infer the roof (from the walls' tops) and the walls and ground (through the roof outline or
    ``footprint``, in the input's frame) that the scan lacks. Returns them and their seconds."""
    planes = joined.planes
    if all(abs(p.normal[2]) < 0.1 for p in planes) and len(planes) < _MIN_PLANES:
        raise NotEnoughPlanesError(
            f"found only {len(planes)} vertical plane(s) and no roof: the cloud may be a single wall; "
            "a closed model needs a roof (or at least four planes)"
        )
    start = time.perf_counter()
    points, planes, roof = infer_roof(joined.points, planes, prepared.spacing, roof_config, config.seed, config.walls.outline)
    roof.cut_top = joined.cut_top
    roofed = time.perf_counter()
    if footprint is None and roof.outline is not None:
        import shapely.affinity

        footprint = shapely.affinity.translate(roof.outline, *prepared.frame.offset[:2])
    points, planes, walls = infer_walls(points, planes, prepared.spacing, prepared.frame.offset, config.walls, footprint,
                                        config.seed, raw=prepared.local, n_observed=joined.n_observed)
    timings = {"roof": roofed - start, "walls": time.perf_counter() - roofed}
    if len(planes) < _MIN_PLANES:
        raise NotEnoughPlanesError(
            f"found {len(planes)} plane(s) (need at least {_MIN_PLANES} for a closed model): the cloud may be "
            "a single wall or roof; check units (metres) or PlaneConfig.distance"
        )
    return Inferred(points, planes, len(joined.points), roof, walls), timings


def select_model(inferred: Inferred, prepared: Prepared, config, timings: dict) -> Selection:
    """The arrangement search (`search.search_arrangements`) with this scan's weights and rasters."""
    walls = inferred.walls
    # Coverage rasters use the coarser of the scan's spacing and the virtual grid, so that a
    # wall of virtual points is as covered as a scanned one.
    coverage_spacing = max(prepared.spacing, walls.virtual_step)
    weights = config.energy
    if walls.lacks_walls and config.roof_only_weights is not None:
        fitting, coverage, complexity = config.roof_only_weights
        weights = replace(weights, fitting=fitting, coverage=coverage, complexity=complexity)
    return search_arrangements(inferred.planes, inferred.points, inferred.n_scanned, coverage_spacing, weights, config, timings)


def measure(selection: Selection, inferred: Inferred, joined: Joined, prepared: Prepared, footprint_given: bool,
            scanned_walls: float, config) -> Measures:
    """The model's fit to the scanned points, its flags (`quality.QualityGate`) and per face the
    share of its support that was predicted or inferred."""
    model, points, n_observed, n_scanned = selection.model, inferred.points, joined.n_observed, inferred.n_scanned
    fit = model_fit(points[:n_observed], model.vertices, model.triangles,
                    max(2.0 * prepared.spacing, 2.0 * config.planes.distance))
    # Each face's supporting points, once, for both its predicted and its inferred share.
    support = polygon_support(model.polygons, points, config.planes.distance * 2)
    predicted_share = (support_share([s[s < n_scanned] for s in support], np.arange(n_scanned) >= n_observed)
                       if n_scanned > n_observed else np.zeros(len(model.polygons)))
    # Faces on a network's predictions (not on points as precise as a scan's) are its guess.
    guessed_faces = int(np.sum(predicted_share > 0.5)) if joined.scatter > config.predicted.trusted_scatter else 0
    ground_rings = [p.outer[:, :2] for p in footprint_faces(model.polygons)]
    plan = plan_footprint(ground_rings) if model.watertight and ground_rings else None
    unobserved = (unobserved_share(open_plan(model.polygons), points[:n_observed], fit.tolerance)
                  if plan is not None else float("nan"))
    flags = (config.quality.flags(fit, inferred.roof, guessed_faces, ground_rings,
                                  outline_area=inferred.walls.outline_area, footprint_given=footprint_given, footprint=plan,
                                  wall_share=scanned_walls, unobserved=unobserved)
             if model.watertight else [])
    inferred_share = support_share(support, np.arange(len(points)) >= n_observed, unsupported=1.0)
    return Measures(fit, flags, plan, predicted_share, inferred_share, unobserved, scanned_walls)


def reconstruct_prepared(prepared: Prepared, config, footprint=None, given: np.ndarray | None = None,
                         require_closed: bool = False, timings: dict | None = None) -> ReconstructionResult:
    """The steps after `prepare`: a `ReconstructionResult` for the prepared scan and ``given``
    predictions ((M, 3), the input's frame). ``require_closed``: raise `ReconstructionFailed`
    for a model that does not mesh closed instead of returning it flagged."""
    given = np.zeros((0, 3)) if given is None else given
    timings = {**prepared.timings, **(timings or {})}
    # The scan's own walls, before predicted or inferred ones join: how much of its surface it saw.
    scanned_walls = wall_share(prepared.planes, len(prepared.points))
    # WallConfig(mode="never") is PolyFit's behaviour, nothing inferred: no roof either.
    roof_config = config.roof if config.walls.mode != "never" else replace(config.roof, mode="never")
    start = time.perf_counter()
    joined = join_predictions(prepared, given, roof_config, config)
    if len(given):
        timings["predicted"] = time.perf_counter() - start
    inferred, seconds = infer_roof_and_walls(joined, prepared, footprint, roof_config, config)
    timings.update(seconds)
    selection = select_model(inferred, prepared, config, timings)
    if require_closed and not selection.closed:
        _refuse_open(selection.model)
    start = time.perf_counter()
    measures = measure(selection, inferred, joined, prepared, footprint is not None, scanned_walls, config)
    timings["measure"] = time.perf_counter() - start
    return _result(prepared, joined, inferred, selection, measures, config, timings)


def _refuse_open(model) -> None:
    why = (f"{model.self_intersections} pairs of triangles cross" if model.status == "NoError" and model.volume > 0
           else f"manifold3d: {model.status}")
    raise ReconstructionFailed(
        f"the selected faces do not form a closed, manifold, self-intersection-free surface ({why}); "
        "pass return_result=True to inspect them"
    )


def _result(prepared: Prepared, joined: Joined, inferred: Inferred, selection: Selection, measures: Measures, config,
            timings: dict) -> ReconstructionResult:
    frame, model, plan = prepared.frame, selection.model, measures.plan
    return ReconstructionResult(
        mesh=to_open3d_mesh(frame.to_world(model.vertices), model.triangles),
        polygons=[p.translated(frame.offset) for p in model.polygons],
        planes=inferred.planes,
        n_candidates=len(selection.candidates),
        timings=timings,
        solver=selection.report,
        watertight=model.watertight,
        volume=model.volume,
        frame=frame,
        walls=inferred.walls,
        roof=inferred.roof,
        n_points=joined.n_observed,
        self_intersections=model.self_intersections,
        fit=measures.fit,
        flags=measures.flags,
        outline_fill=outline_fill(plan, inferred.walls.outline_area) if plan is not None else float("nan"),
        unobserved=measures.unobserved,
        wall_share=measures.wall_share,
        oblique_edges=(oblique_edges(plan_rings(plan), config.quality.oblique_deg) + frame.offset[:2]
                       if plan is not None else np.zeros((0, 2, 2))),
        n_predicted=inferred.n_scanned - joined.n_observed,
        predictions_given=joined.given,
        predictions_kept=joined.kept,
        predictions_as_walls=joined.as_walls,
        predictions=joined.kept_world,
        predicted_share=measures.predicted_share,
        inferred_share=measures.inferred_share,
    )
