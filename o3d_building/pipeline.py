"""The reconstruction pipeline: a point cloud in, a closed LoD-2 mesh out.

Runs the stages in order, in a recentred frame: optimise -> planes -> candidates -> energy ->
select -> mesh, and returns the mesh in the input's coordinates.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .candidates import ArrangementTooLarge, CandidateConfig, generate_candidates
from .energy import EnergyConfig, compute_energy
from .errors import BuildingError, DoubtfulModelWarning, EmptyInputError, ModelFileError, NotEnoughPlanesError, ReconstructionFailed
from .frame import UP_AXES, Recentred, as_points, detect_up
from .mesh import assemble_mesh
from .optimize import OptimizeConfig, optimize_cloud, thin_cloud
from .outline import oblique_edges
from .planes import PlaneConfig, detect_planes
from .polygons import to_open3d_mesh
from .policy import (CompletionPolicy, FitReport, QualityGate, model_fit, outline_fill, plan_footprint, plan_rings,
                     predictions_outside)
from .predicted import (PredictedConfig, check_predicted, height_over_roof, join_predicted, polygon_support, prediction_scatter,
                        predicted_support, support_share, wall_share)
from .roof import RoofConfig, RoofReport, infer_roof
from .select import SelectConfig, SolverReport, select_faces
from .split import SplitConfig, check_one_building
from .walls import WallConfig, WallReport, infer_walls

__all__ = ["ReconstructionConfig", "ReconstructionResult", "reconstruct"]

# A closed polyhedron needs at least four planes (a tetrahedron).
_MIN_PLANES = 4
# A face faces down when its normal's z is below -sin(1 degree) (polygons.label_for_normal's
# wall tolerance).
_DOWN_FACING = float(np.sin(np.radians(1.0)))
# Support margin in point spacings (see `candidates`), and the widening factors tried in turn
# when no closed model is found (the last one cuts every plane by every other: PolyFit).
# Eight spacings: with four, 18 of 43 Building3D roofs needed a wider retry; starting at eight
# gave the same models and RMS on City3D and Building3D and the same synthetic face counts,
# in 0.155 s median instead of 0.188 s (Building3D, measured side by side).
_MARGIN_SPACINGS = 8.0
_MARGIN_RETRIES = (1.0, 2.0, 1e6)
# A closed model that explains less than this share of the (weighted) support is a sliver
# between near-coincident planes, not the building: the arrangement is widened then too.
_MIN_EXPLAINED = 0.45
# Seconds the solver may spend on a restricted arrangement before the next, wider one is
# tried: a restricted one that is hard to solve seldom holds the building (City3D #58 spent
# 3.6 s proving a sliver optimal that explained 14% of the points). Not less: City3D's large
# block (with its footprint, 6400 variables) solves to optimality in 0.8-1.9 s here, and at a
# 1 s limit its model (60 or 68 faces) hung on the machine's speed (both measured with the
# pairwise sharp-edge rows that `select.build_problem` had before 2026-12-22).
_EARLY_ATTEMPT_SECONDS = 3.0
# Seconds a wider arrangement may take once a closed model is in hand: it can only improve on
# that model (Building3D #1: the full arrangement took 4.5 s to gain 2 cm of RMS). Not when the
# model in hand is a sliver (it explains under _MIN_EXPLAINED of the support): then the full
# arrangement is the search for the building itself and gets the caller's limit.
_IMPROVE_SECONDS = 2.0


# A closed model may leave out detected roof planes holding up to this share of the scanned
# points before a wider arrangement is tried (`ReconstructionConfig.widen_on_dropped_roof`).
# With no allowance every dropped chimney-sized plane counts: 21 of 43 Building3D roofs went on
# to the full arrangement; at 0.02, 16; at 0.05, 12, with the same median RMS on the first half
# of City3D (0.155 m); at 0.1 that RMS rose to 0.167 m.
_DROPPED_OK = 0.05


def _dropped_roof_support(candidates, selected: np.ndarray, planes, n_scanned: int) -> float:
    """Share of the scanned points that are inliers of detected roof planes (not vertical) of
    which the selection keeps no face."""
    kept = {candidates.faces[f].plane for f in np.flatnonzero(selected)}
    dropped = sum(int(np.sum(p.inliers < n_scanned)) for k, p in enumerate(planes)
                  if p.kind == "detected" and abs(p.normal[2]) >= 0.1 and k not in kept)
    return dropped / max(n_scanned, 1)


def _same_arrangement(candidates, previous) -> bool:
    """Whether two arrangements hold the same vertices and faces (a widened margin that added no cut)."""
    return (previous is not None and len(candidates.faces) == len(previous.faces)
            and len(candidates.segments) == len(previous.segments) and bool(np.array_equal(candidates.vertices, previous.vertices)))


def _explains_more(explained: float, report, best) -> bool:
    """Whether a closed model beats the best so far: it explains more support, or as much (to
    rounding: wider arrangements often keep the same faces) at a lower energy."""
    if abs(explained - best[0]) > 1e-9:
        return explained > best[0]
    return report.objective < best[3].objective


@dataclass(frozen=True)
class ReconstructionConfig:
    """All parameters of `reconstruct`, one dataclass per stage.

    Attributes
    ----------
    optimize, planes, walls, roof, candidates, energy, select : stage configs
        See `OptimizeConfig`, `PlaneConfig`, `WallConfig`, `RoofConfig`, `CandidateConfig`,
        `EnergyConfig`, `SelectConfig`.
    seed : int
        Seeds every random choice (RANSAC, spacing estimate).
    up : str
        The cloud's up axis: ``"auto"`` (default: `frame.detect_up` from the normals; Z-up
        unless another axis clearly faces up), or one of ``"z"``, ``"y"``, ``"x"``, ``"-z"``,
        ``"-y"``, ``"-x"`` (Y-up: many photogrammetry and mesh tools).
    complete : bool or "auto"
        True: run the completion network and join its predicted points to the input through
        the ``predicted`` door (METHOD.md part 2, step 1). ``"auto"``: reconstruct without it
        first, and complete only when that model shows a hole (`policy.CompletionPolicy`):
        the default, since on the incomplete benchmark it is never worse than False on a
        pattern's mean volume error and leaves the complete, airborne and real sets as they are
        or better (benchmarks/results/incomplete.md, reconstruction_complete_auto.md). False:
        never complete.
    completion_policy : CompletionPolicy
        When ``"auto"`` completes, and which model it keeps.
    quality : QualityGate
        When a closed model is doubtful against its points (``ReconstructionResult.flags``).
    completion_model : str or None
        Path of the generator's ``.onnx``. None: the bundled ones, `complete.DEFAULT_MODEL`,
        and `complete.AIRBORNE_MODEL` for an airborne scan: with ``"auto"`` one whose outline
        looks cut (`policy.CompletionPolicy.model_for`), with True one whose planes hold hardly
        any wall (`policy.CompletionPolicy.model_for_planes`).
    completion_draws : int
        Samplings of the network's input whose points together complete the scan
        (`complete.predict_missing`'s ``draws``), with ``complete=True`` and in ``"auto"``'s
        completed reconstruction. The checks that ask the network without completing
        (``"auto"``'s extent check and a cut above the walls' roof) take one.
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
    widen_on_dropped_roof : bool
        A closed model that keeps no face of detected roof planes holding more than 5% of the
        points is not accepted at once: the arrangement is widened (such a part may only be
        closable with cuts the restricted arrangement lacks) and, of the closed models found,
        the one that explains most support is kept.
    split : SplitConfig
        Without a footprint, a cloud that clearly holds several buildings apart in plan is
        refused with `SeveralBuildingsError` (`split.check_one_building`): reconstruct each of
        `split_buildings` instead. One model of several buildings would be closed and wrong.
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
    widen_on_dropped_roof: bool = True
    select: SelectConfig = field(default_factory=SelectConfig)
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

    def __post_init__(self):
        weights = self.roof_only_weights
        if self.up != "auto" and self.up not in UP_AXES:
            raise ValueError(f"up must be 'auto' or one of {sorted(UP_AXES)}, not {self.up!r}")
        if not (np.isfinite(self.footprint_buffer) and self.footprint_buffer >= 0):
            raise ValueError(f"footprint_buffer must be a non-negative number of metres, not {self.footprint_buffer!r}")
        from .complete import check_draws

        check_draws(self.completion_draws, "completion_draws")
        if self.complete not in (True, False, "auto"):
            raise ValueError(f"complete must be True, False or 'auto', not {self.complete!r}")
        if weights is not None and (len(weights) != 3 or not all(np.isfinite(w) and w >= 0 for w in weights)):
            raise ValueError(f"roof_only_weights must be None or three non-negative numbers (fitting, coverage, complexity), not {weights!r}")


@dataclass
class ReconstructionResult:
    """Everything `reconstruct(..., return_result=True)` reports.

    Attributes
    ----------
    mesh : o3d.geometry.TriangleMesh
        In the input's coordinates.
    polygons : list[Polygon]
        Planar faces after merging coplanar neighbours, labelled roof / wall / ground, in the
        input's coordinates.
    planes : list[Plane]
        Supporting planes in the local frame (``offset_frame`` maps it back).
    n_candidates : int
    timings : dict[str, float]
        Seconds per stage.
    solver : SolverReport
    watertight : bool
        manifold3d says NoError, the volume is positive, and no two triangles meet away from a
        shared edge or vertex (`mesh.self_intersections`).
    volume : float
        m^3.
    frame : Recentred
    walls : WallReport
        What was inferred for a scan lacking walls or ground.
    roof : RoofReport
        What was inferred for a scan lacking its roof (from the walls' top edges).
    n_points : int
        Points after optimisation (virtual and predicted points excluded).
    n_predicted : int
        Predicted points that entered the reconstruction after the drop and densification
        (0 without a completion).
    predictions_given : int
        Predictions given (``predicted=`` and the completion's together), before any drop.
    predictions_kept : int
        Predictions kept after those on seen surfaces (and, where the walls show the roof,
        those on or above it: `RoofReport.cut_top`) were dropped, before densification: it
        follows the missing share.
    predictions_as_walls : int
        Of the dropped predictions, those taken for a wall's scatter under a roof the scan saw
        whole (`predicted.roofless_walls`): the outline gave that wall instead.
    predictions : (K, 3) float64
        Those kept predictions (snapped where snapped), in the input's frame.
    predicted_share : (F,) float64
        Per polygon, the share of its supporting points that are predicted rather than
        observed; a face above 0.5 rests mainly on the completion.
    inferred_share : (F,) float64
        Per polygon, the share of its support that was not scanned (predicted points, or the
        virtual points of inferred walls and roofs); 1 for a face that no point supports (a
        seen plane extended across a hole). A face above 0.5 was inferred rather than seen.
    fit : FitReport
        How well the model explains the observed points (RMS, share within two spacings).
    flags : list[str]
        The quality checks a closed model fails (`policy.QualityGate`): a doubtful model. With
        ``complete="auto"``, also ``"shape_from_completion"`` on a kept completion that changed
        the volume by more than 5% (`policy.CompletionPolicy.carried_flags`); with predictions,
        ``"rests_on_predictions"`` when a face rests mainly on a network's points; with
        ``complete="auto"`` on an airborne scan not completed, ``"completion_extends"`` when the
        airborne completion model puts its points beyond the footprint
        (`policy.CompletionPolicy.checks_extent`). Empty for a model that passes them.
    completion : str
        With ``complete="auto"``: why the scan was completed, or why the completion model was
        asked and its points not used ("" when neither).
    up : str
        The cloud's up axis (a key of `frame.UP_AXES`). When not ``"z"``, the cloud was turned
        Z-up for the reconstruction; ``mesh`` and ``polygons`` are in the cloud's own axes,
        ``planes`` and ``frame`` in the turned ones.
    outline_fill : float
        The area inside the model's footprint over the area inside its points' outline
        (`walls.WallReport.outline_area`; `policy.outline_fill`): under
        `policy.QualityGate.min_outline_fill` the model is flagged ``"outline_unfilled"``.
        NaN for an open model or where there is no outline.
    oblique_edges : (E, 2, 2) float64
        The model's footprint edges more than `policy.QualityGate.oblique_deg` off its two main
        axes (`outline.oblique_edges`), each edge's two plan (x, y) ends in the input's frame
        (of the z-up cloud where ``up`` is not ``"z"``): where to look when the model is flagged
        ``"outline_oblique"``, a crop's edge or walls at odd angles. Empty for an open model.
    completion_outside : float
        With ``complete="auto"`` on an airborne scan's model that nothing else sent to
        completion (`policy.CompletionPolicy.checks_extent`): the share of the airborne
        completion model's points off the scan and outside the scan's own model's footprint
        (`policy.predictions_outside`); above `policy.CompletionPolicy.max_outside` the model
        is flagged ``"completion_extends"``. A completed model kept in its place carries the
        share of the model it replaced. NaN where not measured.
    """

    mesh: object
    polygons: list
    planes: list
    n_candidates: int
    timings: dict
    solver: SolverReport
    watertight: bool
    volume: float
    frame: Recentred
    walls: WallReport = field(default_factory=WallReport)
    roof: RoofReport = field(default_factory=RoofReport)
    n_points: int = 0
    self_intersections: int = 0
    n_predicted: int = 0
    predictions_given: int = 0
    predictions_kept: int = 0
    predictions_as_walls: int = 0
    predictions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    predicted_share: np.ndarray = field(default_factory=lambda: np.zeros(0))
    inferred_share: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fit: FitReport = field(default_factory=FitReport)
    flags: list = field(default_factory=list)
    completion: str = ""
    up: str = "z"
    outline_fill: float = float("nan")
    oblique_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    completion_outside: float = float("nan")

    @property
    def usable(self) -> bool:
        """Closed, and explaining enough of its points to be a model of the building (not
        flagged ``"explains_little"``, `policy.QualityGate.min_explained`): what
        `reconstruct` returns a mesh for rather than raising."""
        return bool(self.watertight) and "explains_little" not in self.flags

    @property
    def unusable_reason(self) -> str:
        """Why the model is not `usable`, in a few words ("" when it is)."""
        if not self.watertight:
            return "no closed model"
        return "" if self.usable else "the closed model explains too few of its points"

    @property
    def predicted_faces(self) -> int:
        """Polygons that rest mainly (over half their support) on predicted points."""
        return int(np.sum(np.asarray(self.predicted_share) > 0.5))

    def summary(self) -> str:
        labels = [p.label for p in self.polygons]
        return (
            f"{len(self.polygons)} faces ({labels.count('roof')} roof, {labels.count('wall')} wall, "
            f"{labels.count('ground')} ground), {len(self.planes)} planes"
            f"{f' ({self.walls.inferred_walls + self.walls.step_walls} walls inferred)' if self.walls.inferred_walls + self.walls.step_walls else ''}"
            f"{f' (roof not seen: {self.roof.inferred_planes} {self.roof.from_walls} plane(s) inferred from the walls)' if self.roof.lacks_roof else ''}"
            f", {self.n_candidates} candidates, "
            f"volume {self.volume:.1f} m^3, {'watertight' if self.watertight else 'NOT watertight'}, "
            f"solver {self.solver.status}"
            + (f" ({self.solver.slivers_removed} sliver face(s) left out)" if self.solver.slivers_removed else "")
            + f", {sum(self.timings.values()):.2f} s"
            + (f", {self.predicted_faces} faces mainly on predicted points" if self.n_predicted else "")
            + (f", {self.fit.within:.0%} of points within {self.fit.tolerance:.2g} m (RMS {self.fit.rms:.2f} m)"
               if np.isfinite(self.fit.within) else "")
            + (f"; completion: {self.completion}" if self.completion else "")
            + (f"; DOUBTFUL: {', '.join(self.flags)}" if self.flags else "")
            + (f"; the cloud's up axis is {self.up}: turned to z for the reconstruction" if self.up != "z" else "")
        )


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
        A closed model that fails the quality checks against its points (`policy.QualityGate`)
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
        manifold check or explains too few of its points (`policy.QualityGate.min_explained`).
    """
    config = config or ReconstructionConfig()
    try:
        world = as_points(cloud, name="cloud")
        start = time.perf_counter()
        if footprint is not None:
            world = _over_footprint(world, footprint, config)
        world = _thinned(world, config)
        thin_seconds = time.perf_counter() - start
        up = detect_up(world, seed=config.seed) if config.up == "auto" else config.up
        rotation = UP_AXES[up]
        if up != "z":
            # Turned exactly (a signed permutation) to Z-up, and the model turned back below.
            world = world @ rotation.T
            if predicted is not None:
                predicted = as_points(predicted, name="predicted") @ rotation.T
            if footprint is not None:
                raise ReconstructionFailed(f"a footprint is given in plan (x, y), but the cloud's up axis is {up}: "
                                           "pass a Z-up cloud with it, or ReconstructionConfig(up='z')")
        if footprint is None:
            check_one_building(world, config.split)
        if config.complete == "auto" and predicted is None:
            out = _reconstruct_auto(world, config, return_result, footprint)
        else:
            out = _reconstruct(world, config, return_result, footprint, predicted)
        if isinstance(out, ReconstructionResult):
            out.timings = {"thin": thin_seconds, **out.timings}
        return out if up == "z" else _turned_back(out, rotation, up)
    except BuildingError:
        raise
    except Exception as error:
        # A dependency's exception (numpy, scipy, Open3D, manifold3d, shapely) is a bug of ours
        # or an input we did not foresee; the user gets our type, the stage, and the cause.
        raise ReconstructionFailed(
            f"internal error in the {_failing_stage(error)} stage: {type(error).__name__}: {error}; "
            "please report it with the input (a different seed or PlaneConfig.distance may avoid it)"
        ) from error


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
    from .outline import crop_to_footprint

    inside = crop_to_footprint(world, footprint, config.footprint_buffer)
    if len(inside) < config.planes.min_support + 3:
        box = np.stack([world.min(axis=0)[:2], world.max(axis=0)[:2]]).round(1).tolist()
        raise EmptyInputError(f"{len(inside)} of the cloud's {len(world)} points lie over the footprint (grown by "
                              f"{config.footprint_buffer} m); the cloud spans {box} in x, y: are both in the same "
                              "coordinate reference system?")
    return inside


def _turned_back(out, rotation: np.ndarray, up: str):
    """A mesh or result of a cloud turned Z-up by ``rotation``, in the cloud's own axes."""
    from .polygons import Polygon

    mesh = out.mesh if isinstance(out, ReconstructionResult) else out
    mesh.vertices = type(mesh.vertices)(np.asarray(mesh.vertices) @ rotation)
    mesh.compute_triangle_normals()
    if isinstance(out, ReconstructionResult):
        out.polygons = [Polygon(p.outer @ rotation, [h @ rotation for h in p.holes], p.normal @ rotation, p.label)
                        for p in out.polygons]
        out.up = up
    return out


def _reconstruct_auto(cloud, config: ReconstructionConfig, return_result: bool, footprint):
    """``complete="auto"``: the scan's own model, completed only when it shows a hole."""
    policy = config.completion_policy
    plain_error = None
    prepared = None
    try:
        prepared = _prepare(as_points(cloud, name="cloud"), config)
        plain = _reconstruct(cloud, replace(config, complete=False), True, footprint, None, prepared)
    except ArrangementTooLarge:
        raise  # predicted points only add planes: the completed arrangement is larger still
    except (NotEnoughPlanesError, ReconstructionFailed) as error:
        plain, plain_error = None, error
    reason = policy.reason(plain)
    predicted = None
    if reason is None and footprint is None and policy.checks_extent(plain):
        # A footprint the caller gave is where the building ends, whatever a network sees.
        extending = _flag_if_the_completion_extends(cloud, plain, config)
        if extending is not None and policy.complete_extending:
            reason, predicted = plain.completion, extending
    if reason is not None and policy.roof_shown(plain):
        # The walls showed the roof: only a cut (the network's points well above it) overturns
        # it, and the predictions alone tell, before any second reconstruction.
        predicted = _predictions_if_cut(cloud, plain, config)
        if predicted is None:
            plain.completion = f"{reason}; the completion's points lie about that roof: not completed"
            reason = None
    if reason is not None:
        try:
            select = replace(config.select, time_limit=min(config.select.time_limit, policy.select_seconds))
            model = policy.model_for(plain, config.completion_model)
            # The scan's own model showed a hole: its outline does not give the whole building,
            # which `predicted.roofless_walls` takes it to (measured with it on here: 3 of the 210
            # synthetic scans worse by more than a point, none better; two were bands that took a
            # wing's end or a courtyard's walls).
            settings = replace(config.predicted, roofless_margin=None)
            completed = _reconstruct(cloud, replace(config, complete=predicted is None, select=select, completion_model=model,
                                                    predicted=settings), True, footprint, predicted, prepared)
            completed.completion = reason
        except (NotEnoughPlanesError, ReconstructionFailed, ModelFileError):
            # No completion model installed, or none helps: the scan's own result (or failure,
            # which says more than the completion's) stands.
            if plain is None:
                raise plain_error from None
            completed = None
        result = policy.choose(plain, completed, _observed_sample(cloud, config.seed))
        if plain is None and not result.watertight:
            raise plain_error  # the completion did not rescue a scan that failed on its own
        if result is plain and plain is not None:
            plain.completion = f"{reason}; completion tried, not kept"
        else:
            result.flags = [*policy.carried_flags(plain, result), *result.flags]
            result.completion_outside = plain.completion_outside if plain is not None else float("nan")
    else:
        result = plain
    if return_result:
        return result
    if not result.watertight:
        raise ReconstructionFailed(f"no closed model ({result.summary()}); pass return_result=True to inspect it")
    _refuse_or_warn(result.flags, result.fit, result.solver)
    return result.mesh


def _predictions_if_cut(cloud, plain, config: ReconstructionConfig):
    """The completion's points (the cloud's frame) when they lie nearly all well above the roof
    the walls' sloped tops gave the first model (`PredictedConfig.cut_top_share`: the tops are a
    cut's edge); None when they do not, or no completion model is installed."""
    from .complete import predict_missing

    roof_points = plain.roof.roof_points
    try:
        predicted = predict_missing(cloud, config.completion_model, seed=config.seed)
    except ModelFileError:
        return None
    if roof_points is None or len(roof_points) == 0:
        return predicted
    rise = height_over_roof(plain.frame.to_local(predicted), roof_points)
    return predicted if config.predicted.marks_a_cut(rise) else None


def _observed_sample(cloud, seed: int, size: int = 20000) -> np.ndarray:
    """The scanned points the policy measures models against: all of them, or ``size`` drawn at
    random (seeded) from a denser cloud."""
    observed = as_points(cloud, name="cloud")
    if len(observed) > size:
        observed = observed[np.random.default_rng(seed).choice(len(observed), size, replace=False)]
    return observed


def _footprint_faces(polygons: list) -> list:
    """The faces of a model whose plans make its footprint: its ground faces; for a model with
    none (a part reaching below the ground leaves its bottom labelled roof: Building3D 10011
    completed), its downward faces, whose union is a closed solid's plan all the same."""
    return [p for p in polygons if p.label == "ground"] or [p for p in polygons if p.normal[2] < -_DOWN_FACING]


def _flag_if_the_completion_extends(cloud, plain, config: ReconstructionConfig):
    """Flag ``plain`` ``"completion_extends"`` where the airborne completion model puts its
    points well beyond the model's footprint (`policy.CompletionPolicy.checks_extent`); the
    model stays as it is. Returns those points ((M, 3), the cloud's frame) when flagged, else
    None; nothing happens without that model installed."""
    from .complete import default_model_path

    policy = config.completion_policy
    path = default_model_path(policy.airborne_model)
    if not path.exists():
        return None
    predicted, share = _extent_share(_observed_sample(cloud, config.seed), plain.polygons, str(path), config)
    plain.completion_outside = share
    if policy.extends(share):
        plain.flags.append("completion_extends")
        plain.completion = (f"the airborne completion model puts {share:.0%} of its points beyond the model's footprint: "
                            "a part may be missing" + ("" if policy.complete_extending else "; not completed"))
        return predicted
    return None


def _extent_share(observed: np.ndarray, polygons: list, model, config: ReconstructionConfig) -> tuple[np.ndarray, float]:
    """A completion model's points for ``observed`` ((N, 3), the scanned points or the policy's
    sample of them, `_observed_sample`) and the share of them off the scan and beyond the plan
    footprint of ``polygons`` (a model's, the same frame), courtyards open
    (`policy.predictions_outside`). ``model``: a path or a loaded `complete.CompletionModel`."""
    from .complete import predict_missing

    # The spacing, and so the distance to the scanned surface, are those of the same sample.
    predicted = predict_missing(observed, model, seed=config.seed)
    faces = _footprint_faces(polygons)
    footprint = plan_footprint([p.outer[:, :2] for p in faces], [[h[:, :2] for h in p.holes] for p in faces])
    share = predictions_outside(predicted, observed, footprint, config.predicted.keep_out,
                                config.completion_policy.outside_margin, seed=config.seed)
    return predicted, share


def _refuse_or_warn(flags: list, fit: FitReport, solver: SolverReport) -> None:
    """What a caller that asked for the mesh alone (no flags to read) is told of a closed model's
    flags: a model that explains too few of its points (`policy.QualityGate.min_explained`) is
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

        # stacklevel 4: reconstruct -> _reconstruct(_auto) -> here; the warning points at the caller.
        warnings.warn(f"the model is closed but doubtful against its points ({', '.join(flags)}; "
                      f"{fit.within:.0%} within {fit.tolerance:.2g} m, RMS {fit.rms:.2f} m): pass return_result=True "
                      "to inspect it", DoubtfulModelWarning, stacklevel=4)


def _failing_stage(error: BaseException) -> str:
    """The o3d_building module (one module a stage) nearest where ``error`` was raised."""
    import traceback

    stage = "pipeline"
    for frame in traceback.extract_tb(error.__traceback__):
        parts = frame.filename.replace("\\", "/").split("/")
        if len(parts) >= 2 and parts[-2] == "o3d_building":
            stage = parts[-1].removesuffix(".py")
    return stage


def _under_shown_roof(predicted: np.ndarray, scatter: float, points: np.ndarray, planes: list, spacing: float,
                      roof_config: RoofConfig, config: ReconstructionConfig) -> tuple[np.ndarray, PredictedConfig, bool]:
    """The predictions (local frame; ``scatter`` their `predicted.prediction_scatter`) that a
    roof shown by the scan's walls leaves in play, how they may be used, and whether the walls'
    sloped tops were taken for a cut (`roof.RoofReport.cut_top`).

    A scan without its roof whose walls' top edges give sloped planes (gable ends, a shed's
    sides) shows its roof, which is inferred from the walls as for a scan without predictions
    (`roof.infer_roof`, after the predictions join). The predictions on that roof or above it
    are dropped, and the others may only extend observed planes across holes (snapped), not
    form planes of their own: a network's scatter would otherwise give planes the walls
    contradict. Three exceptions keep all the predictions: walls with only level tops (a flat,
    hip or pyramid roof: a guess), predictions nearly all well above the walls' roof (the
    walls' tops are then a crop's edge, not the roof: `PredictedConfig.cut_top_share`), and
    predictions as precise as a scan (`PredictedConfig.trusted_scatter`): the rule is for a
    network's scatter. The cut is told for precise predictions too: ``complete="auto"`` keeps
    a completion of such a scan only on a cut (`policy.CompletionPolicy.choose`).
    """
    settings = config.predicted
    if settings.shown_roof_band is None or len(predicted) == 0:
        return predicted, settings, False
    report = infer_roof(points, planes, spacing, roof_config, config.seed, config.walls.outline)[2]
    if report.from_walls != "sloped":
        return predicted, settings, False
    rise = height_over_roof(predicted, report.roof_points)
    if settings.marks_a_cut(rise):
        return predicted, settings, True
    if scatter <= settings.trusted_scatter:
        return predicted, settings, False
    return predicted[rise <= -settings.shown_roof_band], replace(settings, max_free_planes=0), False


@dataclass
class _Prepared:
    """The scanned cloud's first two steps (optimise, planes), which both passes of
    ``complete="auto"`` share: the completion joins after the planes. Local frame, metres."""

    frame: Recentred
    local: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    spacing: float
    planes: list
    timings: dict


def _prepare(world: np.ndarray, config: ReconstructionConfig) -> _Prepared:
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
    return _Prepared(frame, local, points, normals, spacing, planes,
                     {"optimize": optimized - start, "planes": time.perf_counter() - optimized})


def _reconstruct(cloud, config: ReconstructionConfig, return_result: bool, footprint, predicted, prepared: _Prepared | None = None):
    """`reconstruct`'s steps; `reconstruct` types what escapes them. ``prepared``: the first
    two steps, done already for this cloud and config (`_prepare`)."""
    world = as_points(cloud, name="cloud")
    given = check_predicted(predicted, world, config.predicted) if predicted is not None else np.zeros((0, 3))
    prepared = prepared if prepared is not None else _prepare(world, config)
    # Later steps make new arrays and plane lists: the shared ones stay as they are.
    frame, local, points, normals, spacing, planes = (prepared.frame, prepared.local, prepared.points, prepared.normals,
                                                      prepared.spacing, prepared.planes)
    timings = dict(prepared.timings)
    # The scan's own walls, before predicted or inferred ones join: how much of its surface it saw.
    scanned_walls = wall_share(planes, len(points))
    if config.complete is True:
        from .complete import predict_missing

        # After the planes: they tell an airborne scan, which the network trained on roofs completes.
        t = time.perf_counter()
        model = config.completion_policy.model_for_planes(planes, len(points), config.completion_model)
        given = np.concatenate([given, predict_missing(world, model, seed=config.seed, draws=config.completion_draws)])
        timings["complete"] = time.perf_counter() - t
    n_observed = len(points)
    predictions_kept = predictions_as_walls = 0
    kept_predictions = np.zeros((0, 3))
    cut_top = False
    scatter = float("inf")
    # WallConfig(mode="never") is PolyFit's behaviour, nothing inferred: no roof either.
    roof_config = config.roof if config.walls.mode != "never" else replace(config.roof, mode="never")
    if len(given):
        t = time.perf_counter()
        given_local = frame.to_local(given)
        # How precise the predictions are decides twice: whether a roof the walls show
        # outranks them, and whether faces on them are flagged.
        scatter = prediction_scatter(given_local)
        given_local, predicted_config, cut_top = _under_shown_roof(given_local, scatter, points, planes, spacing, roof_config,
                                                                    config)
        support_p = predicted_support(given_local, points, spacing, planes, predicted_config, seed=config.seed)
        points, normals, planes, n_observed = join_predicted(points, normals, planes, support_p, spacing, config.planes,
                                                            seed=config.seed, config=predicted_config)
        timings["predicted"] = time.perf_counter() - t
        predictions_kept = support_p.n_kept
        predictions_as_walls = support_p.n_as_walls
        kept_predictions = frame.to_world(support_p.centres)

    if all(abs(p.normal[2]) < 0.1 for p in planes) and len(planes) < _MIN_PLANES:
        raise NotEnoughPlanesError(
            f"found only {len(planes)} vertical plane(s) and no roof: the cloud may be a single wall; "
            "a closed model needs a roof (or at least four planes)"
        )
    t = time.perf_counter()
    n_scanned = len(points)
    points, planes, roof_report = infer_roof(points, planes, spacing, roof_config, config.seed, config.walls.outline)
    roof_report.cut_top = cut_top
    timings["roof"] = time.perf_counter() - t
    t = time.perf_counter()
    if footprint is None and roof_report.outline is not None:
        import shapely.affinity

        footprint = shapely.affinity.translate(roof_report.outline, *frame.offset[:2])
    points, planes, wall_report = infer_walls(points, planes, spacing, frame.offset, config.walls, footprint, config.seed, raw=local,
                                              n_observed=n_observed)
    timings["walls"] = time.perf_counter() - t
    if len(planes) < _MIN_PLANES:
        raise NotEnoughPlanesError(
            f"found {len(planes)} plane(s) (need at least {_MIN_PLANES} for a closed model): the cloud may be "
            "a single wall or roof; check units (metres) or PlaneConfig.distance"
        )

    normals_p = np.array([p.normal for p in planes])
    offsets_p = np.array([p.offset for p in planes])
    support = [points[p.inliers] for p in planes]
    box = np.stack([points.min(axis=0), points.max(axis=0)])
    # Coverage rasters use the coarser of the scan's spacing and the virtual grid, so that a
    # wall of virtual points is as covered as a scanned one.
    coverage_spacing = max(spacing, wall_report.virtual_step)
    # Inliers stop short of a face's true edge by about a normal-estimation neighbourhood,
    # so the support margin grows with the spacing. When no closed model can be selected
    # from the restricted arrangement, it is widened, at last to PolyFit's full one.
    margin = max(config.candidates.margin, _MARGIN_SPACINGS * coverage_spacing)
    weights = config.energy
    if wall_report.lacks_walls and config.roof_only_weights is not None:
        fitting, coverage, complexity = config.roof_only_weights
        weights = replace(weights, fitting=fitting, coverage=coverage, complexity=complexity)
    best = None  # (explained share, model, selection, report, candidates) of the best closed model
    plane_samples: dict = {}  # each plane's samples for the energy, shared by the arrangements
    previous = None  # the last arrangement whose selection was solved to optimality
    for attempt, factor in enumerate(_MARGIN_RETRIES):
        last = attempt == len(_MARGIN_RETRIES) - 1
        t = time.perf_counter()
        candidate_config = replace(config.candidates, margin=margin * factor)
        try:
            candidates = generate_candidates(normals_p, offsets_p, support, box, candidate_config)
        except ArrangementTooLarge:
            # A wider arrangement only grows: keep the closed model in hand, or fail.
            if best is None:
                raise
            model, selected, report, candidates = best[1:]
            break
        finally:
            timings["candidates"] = timings.get("candidates", 0.0) + time.perf_counter() - t
        if _same_arrangement(candidates, previous):
            # A wider margin admitted no new cut (the planes already cut each other everywhere
            # they meet): the optimal selection would be the one just made.
            continue

        t = time.perf_counter()
        energy = compute_energy(candidates, points, [p.inliers for p in planes], coverage_spacing, config.planes.distance, weights,
                                n_scanned=n_scanned, cache=plane_samples)
        timings["energy"] = timings.get("energy", 0.0) + time.perf_counter() - t

        t = time.perf_counter()
        select_config = config.select
        if attempt < len(_MARGIN_RETRIES) - 1:
            select_config = replace(select_config, time_limit=min(select_config.time_limit, _EARLY_ATTEMPT_SECONDS))
        elif best is not None and best[0] >= _MIN_EXPLAINED:
            select_config = replace(select_config, time_limit=min(select_config.time_limit, _IMPROVE_SECONDS))
        try:
            selected, report = select_faces(candidates, energy, weights, select_config)
        except ReconstructionFailed:
            # An arrangement the solver cannot settle in time: widen it, or after the last
            # one keep the closed model already found.
            if last and best is None:
                raise
            selected = None
        finally:
            timings["select"] = timings.get("select", 0.0) + time.perf_counter() - t
        if selected is None:
            if last:
                model, selected, report, candidates = best[1:]
                break
            continue

        t = time.perf_counter()
        model = assemble_mesh(candidates, selected)
        timings["mesh"] = timings.get("mesh", 0.0) + time.perf_counter() - t
        if not model.watertight and report.slivers_removed:
            # Without its slivers the selection meshed into no closed surface: keep them.
            selected, first = report.with_slivers
            report = replace(first, seconds=report.seconds)
            t = time.perf_counter()
            model = assemble_mesh(candidates, selected)
            timings["mesh"] += time.perf_counter() - t
        previous = candidates if report.status == "optimal" else None
        explained = float(energy.support[selected].sum() / energy.n_points)
        dropped = _dropped_roof_support(candidates, selected, planes, n_scanned) if config.widen_on_dropped_roof else 0.0
        if model.watertight and explained >= _MIN_EXPLAINED and dropped <= _DROPPED_OK:
            break
        if model.watertight and (best is None or _explains_more(explained, report, best)):
            best = (explained, model, selected, report, candidates)
    else:
        if best is not None and (not model.watertight or explained < best[0]):
            model, selected, report, candidates = best[1:]
    report.attempts = attempt + 1
    if not model.watertight and not return_result:
        why = (f"{model.self_intersections} pairs of triangles cross" if model.status == "NoError" and model.volume > 0
               else f"manifold3d: {model.status}")
        raise ReconstructionFailed(
            f"the selected faces do not form a closed, manifold, self-intersection-free surface ({why}); "
            "pass return_result=True to inspect them"
        )
    mesh = to_open3d_mesh(frame.to_world(model.vertices), model.triangles)
    fit = model_fit(points[:n_observed], model.vertices, model.triangles, max(2.0 * spacing, 2.0 * config.planes.distance))
    # Each face's supporting points, once, for both its predicted and its inferred share.
    support = polygon_support(model.polygons, points, config.planes.distance * 2) if return_result or n_scanned > n_observed else None
    predicted_share = (support_share([s[s < n_scanned] for s in support], np.arange(n_scanned) >= n_observed)
                       if n_scanned > n_observed else np.zeros(len(model.polygons)))
    # Faces on a network's predictions (not on points as precise as a scan's) are its guess.
    guessed_faces = int(np.sum(predicted_share > 0.5)) if scatter > config.predicted.trusted_scatter else 0
    ground_rings = [p.outer[:, :2] for p in _footprint_faces(model.polygons)]
    plan = plan_footprint(ground_rings) if model.watertight and ground_rings else None
    flags = (config.quality.flags(fit, points[:n_observed], model.vertices, roof_report, guessed_faces, ground_rings,
                                  outline_area=wall_report.outline_area, footprint_given=footprint is not None, footprint=plan,
                                  wall_share=scanned_walls)
             if model.watertight else [])
    if not return_result:
        _refuse_or_warn(flags, fit, report)
        return mesh
    return ReconstructionResult(
        mesh=mesh,
        polygons=[p.translated(frame.offset) for p in model.polygons],
        planes=planes,
        n_candidates=len(candidates),
        timings=timings,
        solver=report,
        watertight=model.watertight,
        volume=model.volume,
        frame=frame,
        walls=wall_report,
        roof=roof_report,
        n_points=n_observed,
        self_intersections=model.self_intersections,
        fit=fit,
        flags=flags,
        outline_fill=outline_fill(plan, wall_report.outline_area) if plan is not None else float("nan"),
        oblique_edges=(oblique_edges(plan_rings(plan), config.quality.oblique_deg) + frame.offset[:2]
                       if plan is not None else np.zeros((0, 2, 2))),
        n_predicted=n_scanned - n_observed,
        predictions_given=len(given),
        predictions_kept=predictions_kept,
        predictions_as_walls=predictions_as_walls,
        predictions=kept_predictions,
        predicted_share=predicted_share,
        inferred_share=support_share(support, np.arange(len(points)) >= n_observed, unsupported=1.0),
    )
