"""How well a closed model explains its points, and when it is doubtful (`QualityGate`).

The measures are 3DBAG's kind: the RMS distance of the scanned points to the model and the
share within two spacings (`FitReport`), and checks of the model's plan against its points'
outline. One frame throughout (metres; a recentred local frame or projected coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .predicted import WALLED_SHARE

__all__ = ["FitReport", "QualityGate", "model_fit", "plan_footprint", "plan_rings", "outline_fill", "footprint_faces",
           "unobserved_share", "open_plan"]


@dataclass
class FitReport:
    """How well a model explains the observed points (in the manner of 3DBAG's attributes).

    Attributes
    ----------
    rms : float
        Root mean square distance (metres) of the observed points to the model's surface.
    within : float
        Share of the observed points within ``tolerance`` of the surface.
    tolerance : float
        Metres: two point spacings (at least twice the plane distance).
    """

    rms: float = float("nan")
    within: float = float("nan")
    tolerance: float = 0.0


def model_fit(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, tolerance: float) -> FitReport:
    """`FitReport` of (N, 3) observed points against a triangle mesh, one frame (metres)."""
    from ..geometry.evaluate import points_to_mesh

    if len(points) == 0 or len(triangles) == 0:
        return FitReport(tolerance=tolerance)
    distance = points_to_mesh(points, vertices, triangles)
    return FitReport(float(np.sqrt(np.mean(distance**2))), float(np.mean(distance <= tolerance)), tolerance)


@dataclass(frozen=True)
class QualityGate:
    """When a closed model is doubtful, measured against its own points (3DBAG-style checks).

    Attributes
    ----------
    min_within : float
        ``"misses_points"`` below this share of observed points within two spacings.
    min_within_walled : float
        ... and below ``min_within_walled`` for a scan that saw its walls (near-vertical planes
        hold at least `predicted.WALLED_SHARE` of its points, `predicted.wall_share`): it saw the
        building's whole surface but a part, so a model that leaves a tenth of the points
        away missed a part the points show (a courtyard filled, a wing cut off). 0.9, the
        share below which ``complete="auto"`` takes a model to miss points
        (`CompletionPolicy.min_within`). On the incomplete benchmark's synthetic test scans
        (every row, 3 780 models, `benchmarks/results/incomplete.csv`) no closed model within
        5% of the true volume and unflagged explains under 0.95 of its points; of the closed,
        unflagged models more than 5% off, 1 of 21 on the tuning seeds (each kind's first)
        and 22 of 115 on the others explain under 0.9 (0.95: 5 and 34). The real airborne
        scans, whose roofs carry chimneys, dormers and trees (15 of the 74 unflagged models
        with the default energy explain under 0.95 of their points, 1 under 0.9:
        `benchmarks/results/reconstruction.csv`), hold at most 0.22 in walls and keep
        ``min_within``.
    min_explained : float
        ``"explains_little"`` below this share of observed points within two spacings: the
        closed model is no model of the scanned building (a near-empty box, a sliver left by a
        face selection stopped at its time limit on a huge arrangement). `pipeline.reconstruct`
        raises `errors.ReconstructionFailed` for it, and a result that carries the flag is not
        `result.ReconstructionResult.usable`. 0.15: of the 5 115 real five-view crop models
        of `benchmarks/results/incomplete_real_views.csv` (every row, before the flag), 45
        closed ones explain under 0.2 of their points: 44 are more than 29% off the uncropped
        scan's volume (42 more than 80%), and the one within 10% explains 0.1996 (Building3D
        1, an ablation row; the whole scan's model explains 0.41). The 38 under 0.15 are all
        more than 90% off. None of the 586 whole models of `reconstruction.csv` explains under
        0.36; of the 10 874 closed synthetic ones of `incomplete.csv` one under 0.2 (0.179,
        93% off) and none under 0.15.
    max_rms : float
        ``"rms_over_1m"`` above this RMS (metres) of the observed points to the model.
        A ``"footprint_too_small"`` flag (the model's plan hull under 0.6 of its points' plan
        hull) was here: it never marked a model that no other flag marked (``misses_points``,
        ``outline_unfilled``, ``outline_oblique`` name the part left out), on `benchmarks/
        rules.py`'s 499 cases (5 marks) nor on `benchmarks/fuzz.py`'s cases 0-399 (24 marks;
        `benchmarks/results/rules_removed.md`): it changed no model's standing, and it went.
        A ``"too_low"`` flag (the model's height under 0.6 of the points' height span) was here
        too: a model that low misses the points above it, and ``misses_points`` says so; where
        only a few points rise above it (a mast), it marked a model that explains its points. On `benchmarks/rules.py`'s 499 cases it
        marked one model (City3D 78), which carries ``misses_points`` too (`python
        benchmarks/rules.py --try too_low:quality.min_height=0.0` at 350965e: 2 models moved,
        flags only, `benchmarks/results/rules_removed.md`), and it went.
    flag_roof_guess : bool
        ``"roof_guessed"`` when the scan showed no roof and walls with level tops were capped
        flat (`roof.RoofReport`, ``from_walls="flat"``): right for a flat roof, 10-40% short of a
        hip or pyramid one (the incomplete benchmark's roof-gone scans), and the points cannot
        tell which. ``complete="auto"`` keeps the flag on a completed model that replaced such
        a cap: its roof stands on predictions alone.
    flag_predicted_faces : bool
        ``"rests_on_predictions"`` when a face rests mainly on a completion's points (over half
        its support predicted) and they stray from a surface as a network's do (`predicted.
        prediction_scatter` above `predicted.PredictedConfig.trusted_scatter`): no scanned
        point checks that face. On the incomplete benchmark's test scans with ``complete=True``
        (ours, 92eabed's run, before the flag), 40 of the 48 closed models more than 5% off
        that carried no flag had such a face, and so had 66 of the 149 right unflagged ones.
    max_oblique_share, oblique_deg : float
        ``"outline_oblique"`` when more than ``max_oblique_share`` of the model's footprint
        perimeter runs more than ``oblique_deg`` (degrees) off its two main axes
        (`outline.oblique_share`), and the footprint is the scan's (not one the caller gave). An
        airborne roof with a part missing explains its remaining points as a smaller building,
        and nothing in those points says otherwise, but the cut runs across the outline at odd
        angles. Chosen on real airborne roofs cropped by 25% from PF-Net's five viewpoints
        (first halves of Building3D and City3D, 46 buildings; `benchmarks/results/
        incomplete_real_views.md`, the plain rows): of the 165 closed, unflagged crops more than
        5% off the uncropped scan's model, 78 flagged, and 3 of the whole models that carried
        no flag (`reconstruction.md`: a building with walls at odd angles is flagged too).
        Held-out halves (47 buildings): 82 of 184, and 4. Tried and not kept (commit d7d38a9,
        ``QualityGate.oblique_by_roof``): an edge under a roof face sloped more than
        ``oblique_deg`` and running along that face's strike or dip taken as the building's
        own (a wing at an angle). On `benchmarks/rules.py`'s cases it unflagged one whole
        building (City3D 12) and improved one crop (City3D 72, 5.8% -> 1.3% off), but left
        City3D 4's crop closed, 32% off and unflagged (with the flag it was completed, 16% off,
        and flagged): a cut across a gable roof's ridge runs along the dip, as a gable end
        does. Flagged models with a truth off: 62% -> 61%.
    min_outline_fill : float
        ``"outline_unfilled"`` when the model's footprint (its ground faces) covers less than
        this share of the plan outline its points gave (`walls.WallReport.outline_area`): the
        model left out part of where its points are, as on a real roof cropped from the top
        (the model bridges the cut with a steep face inside an outline that stays whole).
        Chosen on the same first halves' crops, among those `outline_oblique` leaves silent,
        and on the incomplete benchmark's tuning seeds 50-51: at 0.9, 7 of 87 flagged and none
        of the 41 whole unflagged real models, the 15 right crops or the right synthetic models
        (their fill is at least 0.925: a walled scan's outline is grown by the edge margin); at
        0.93, 11 of 87, but 2 of 40 complete or wall-gone synthetic models. Held-out halves at
        0.9: 10 of 102, and none of 41 and 16. The outline is the scanned points' alone: one
        with a completion's points in it held the network's scatter (on the incomplete
        benchmark's test scans that flagged 25 right completed models).
    max_unobserved : float
        ``"plan_unobserved"`` when more than this share of the model's plan stands over no
        observed point (none within the fit tolerance in plan, `unobserved_share`): the model
        bridged a hole there (a crop, an occlusion, a roof the scan missed), and its shape over
        it is a guess, right or not; a predicted point is no observation. 1 switches it off.
        The failure it names: an airborne roof cropped so that the model stays whole in plan
        but guesses the roof over the hole, which no outline flag sees. Chosen on real airborne
        roofs cropped by 25% from PF-Net's five viewpoints, the first halves of City3D and
        Building3D, with the defaults (`benchmarks/results/unobserved.md`): at 0.08, 12 of the
        32 closed crops more than 5% off the uncropped scan's model that carried no other flag
        are flagged, and 1 of the 40 whole models that carried none (0.05: 16 and 4; 0.1: 11
        and 1). Held-out halves at 0.08: 10 of 32, and none of 32. It marks right guesses too:
        28 of the 37 crops within 5% (held out: 34 of 41), whose hole the model bridged well.
        Only for a scan that did not see its walls (under `predicted.WALLED_SHARE` of its points on
        near-vertical planes): seen walls bound the plan, and the roof between them is the seen
        planes carried on. On the incomplete
        benchmark's synthetic test scans (walled), the flag for every scan had marked 85 of
        the 139 models that carried no other, 62 of them within 5% (`benchmarks/results/
        rules.md` as 6ffec10 holds it).
    """

    min_within: float = 0.8
    min_within_walled: float = 0.9
    min_explained: float = 0.15
    max_rms: float = 1.0
    flag_roof_guess: bool = True
    flag_predicted_faces: bool = True
    max_oblique_share: float = 0.15
    oblique_deg: float = 10.0
    min_outline_fill: float = 0.9
    max_unobserved: float = 0.08

    def flags(self, fit: FitReport, roof=None, guessed_faces: int = 0, ground_rings: list | None = None,
              outline_area: float = 0.0, footprint_given: bool = False, footprint=None, wall_share: float = 0.0,
              unobserved: float = float("nan")) -> list[str]:
        """The checks a model fails, its `FitReport` ``fit`` to the observed points given; ``roof``
        the model's `roof.RoofReport`, when there is one;
        ``guessed_faces`` its faces resting mainly on a network's predictions; ``ground_rings``
        the (K, 2) plan rings of its ground faces; ``outline_area`` the area inside the scan's
        outline (`walls.WallReport.outline_area`; 0: none); ``footprint_given``: the caller gave
        the outline, whose shape is then no evidence; ``footprint`` the ground faces' union
        when the caller has it (`plan_footprint`; default: made from ``ground_rings``);
        ``wall_share`` the share of the scan's points on its near-vertical planes
        (`predicted.wall_share`); ``unobserved`` the share of its plan over no observed point
        (`unobserved_share`; NaN: not measured)."""
        from .outline import oblique_share

        out = []
        if self.flag_roof_guess and roof is not None and roof.lacks_roof and roof.from_walls == "flat":
            out.append("roof_guessed")
        if self.flag_predicted_faces and guessed_faces > 0:
            out.append("rests_on_predictions")
        out += self.fit_flags(fit, wall_share)
        fill = float("nan")
        if ground_rings or footprint is not None:
            # One footprint from the ground faces (a footprint split into faces, without the
            # edges they share), for both checks of its shape.
            footprint = plan_footprint(ground_rings) if footprint is None else footprint
            if not footprint_given and oblique_share(plan_rings(footprint), self.oblique_deg) > self.max_oblique_share:
                out.append("outline_oblique")
            fill = outline_fill(footprint, outline_area)
        return out + self.plan_flags(fill, unobserved, wall_share)

    #: The flags `fit_flags` and `plan_flags` judge: those a model on a footprint is judged by again.
    FIT_FLAGS = ("misses_points", "explains_little", "rms_over_1m")
    PLAN_FLAGS = ("outline_unfilled", "plan_unobserved")

    def fit_flags(self, fit: FitReport, wall_share: float) -> list[str]:
        """``"misses_points"``, ``"explains_little"`` and ``"rms_over_1m"`` for a model's
        `FitReport` and its scan's ``wall_share``: the checks a model is judged by again once it
        stands on a footprint (`extrude.replanned`), whose walls are not the model's."""
        out = []
        min_within = self.min_within_walled if wall_share >= WALLED_SHARE else self.min_within
        if np.isfinite(fit.within) and fit.within < min_within:
            out.append("misses_points")
        if np.isfinite(fit.within) and fit.within < self.min_explained:
            out.append("explains_little")
        if np.isfinite(fit.rms) and fit.rms > self.max_rms:
            out.append("rms_over_1m")
        return out

    def plan_flags(self, fill: float, unobserved: float, wall_share: float) -> list[str]:
        """``"outline_unfilled"`` and ``"plan_unobserved"`` for a plan's `outline_fill` and
        `unobserved_share` (NaN: not measured) and its scan's ``wall_share``: the checks a model's
        plan is judged by again once it stands on another (`extrude.replanned`)."""
        out = ["outline_unfilled"] if fill < self.min_outline_fill else []
        if unobserved > self.max_unobserved and wall_share < WALLED_SHARE:
            out.append("plan_unobserved")
        return out


def plan_footprint(ground_rings: list, holes: list | None = None):
    """A model's plan footprint: the union (shapely) of its ground faces' (K, 2) rings; with
    ``holes`` (per ring, the list of its faces' hole rings, (M, 2) each), without them (a
    courtyard). Default: holes filled."""
    return _union(ground_rings or [], holes)


def open_plan(polygons: list):
    """A model's plan footprint (`plan_footprint` of its `footprint_faces`) with its courtyards
    open: where no point falls, and none should."""
    faces = footprint_faces(polygons)
    return plan_footprint([p.outer[:, :2] for p in faces], [[h[:, :2] for h in p.holes] for p in faces])


def outline_fill(footprint, outline_area: float) -> float:
    """The area inside a model's plan ``footprint`` (`plan_footprint`; holes filled) over
    ``outline_area``, the area inside its scan's outline (`walls.WallReport.outline_area`,
    m^2); NaN where there is no outline to measure against. Under 1: the model leaves part
    of the outline its points drew unbuilt (a roof cropped from above, bridged by a steep face)."""
    from .outline import filled_area

    if not outline_area > 0:
        return float("nan")
    return filled_area(footprint) / outline_area


def unobserved_share(footprint, points: np.ndarray, tolerance: float, max_samples: int = 4000) -> float:
    """The share of a model's plan ``footprint`` (shapely, metres) farther than ``tolerance``
    metres, in plan, from every one of the (N, 2+) observed ``points`` (same frame): the part
    of the model that stands over no scanned point, there a guess (a crop, an occlusion, a
    hole the model bridged). A regular grid of plan samples (step ``tolerance / 2``, widened to
    keep at most ``max_samples`` of them), so the figure needs no seed; NaN for an empty plan."""
    import shapely
    from scipy.spatial import cKDTree

    if footprint is None or footprint.is_empty or len(points) == 0 or not tolerance > 0:
        return float("nan")
    x0, y0, x1, y1 = footprint.bounds
    step = max(tolerance / 2.0, float(np.sqrt((x1 - x0) * (y1 - y0) / max_samples)))
    gx, gy = np.meshgrid(np.arange(x0 + step / 2, x1, step), np.arange(y0 + step / 2, y1, step))
    inside = shapely.contains_xy(footprint, gx.ravel(), gy.ravel())
    samples = np.column_stack([gx.ravel()[inside], gy.ravel()[inside]])
    if len(samples) == 0:
        return float("nan")
    distance, _ = cKDTree(np.asarray(points)[:, :2]).query(samples, k=1, distance_upper_bound=tolerance)
    return float(np.mean(~np.isfinite(distance)))


def _union(rings: list, holes: list | None = None):
    """The union of plan polygons given as (K, 2) rings (with ``holes``: each ring's list of hole
    rings), each mended first (buffer(0): a face's ring that touches itself, a pinched candidate
    face)."""
    import shapely

    holes = holes if holes is not None else [[]] * len(rings)
    return shapely.union_all([shapely.Polygon(r, [h for h in inner if len(h) >= 3]).buffer(0)
                              for r, inner in zip(rings, holes) if len(r) >= 3])


def plan_rings(geometry) -> list:
    """The (K, 2) rings (exteriors and holes) of a shapely Polygon or MultiPolygon."""
    out = []
    for part in getattr(geometry, "geoms", [geometry]):
        if part.geom_type != "Polygon" or part.is_empty:
            continue
        out.append(np.asarray(part.exterior.coords)[:-1, :2])
        out += [np.asarray(ring.coords)[:-1, :2] for ring in part.interiors]
    return out


# A face faces down when its normal's z is below -sin(1 degree) (polygons.label_for_normal's
# wall tolerance).
_DOWN_FACING = float(np.sin(np.radians(1.0)))


def footprint_faces(polygons: list) -> list:
    """The faces of a model whose plans make its footprint: those pointing down that lie wholly
    at its lowest point; for a model with none (a tilted bottom), every face pointing down,
    whose union is a closed solid's plan all the same.

    Not its ground faces (`polygons.label_for_normal`: its whole underside), which take in a
    raised part's bottom too: with them the plan of Building3D 10005's model took in an
    overhang 3.9 m above its ground, and the flags and the completion policy then judged
    another plan (`benchmarks/reconstruction.py`: 10005 completed and flagged, RMS 0.48 ->
    0.25 m). Which plan judges better is to be measured on its own."""
    down = [p for p in polygons if p.normal[2] < -_DOWN_FACING]
    if not down:
        return []
    bottom = min(float(p.outer[:, 2].min()) for p in polygons)
    return [p for p in down if float(p.outer[:, 2].max()) - bottom < 1e-3] or down
