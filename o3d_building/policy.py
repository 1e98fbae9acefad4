"""When to complete a scan, and which of two models to keep (``ReconstructionConfig.complete="auto"``).

A completion network's points help where the scan has a hole and hurt where it has none (they
add planes the building does not have). The scan's model without completion says which it is:

- it is not closed, or the scan had no roof and the walls' tops are level
  (`roof.RoofReport`): a flat cap on them is a guess, while sloped tops (gable ends, a shed's
  sides) show the roof;
- the walls stage left outline edges to close as a hole's edges (`walls.WallReport.hole_edges`):
  a crop or an occlusion cut the building there;
- the model misses its own points: fewer than ``min_within`` of the observed points lie within
  two spacings of it (a sliver, a part left out);
- the roof was inferred from the walls' sloped tops: they show the roof, unless the scan was cut
  off from above and its walls' tops are the cut's edge, which only the completion's points can
  tell (`roof.RoofReport.cut_top`);
- an airborne scan (walls not seen) whose model's outline looks cut (`QualityGate`'s
  ``"outline_oblique"`` or ``"outline_unfilled"``): a roof with a part missing explains its
  points as a smaller building, and only the outline shows the cut.

An airborne scan is completed by the network trained on real roofs (`CompletionPolicy.model_for`,
`complete.AIRBORNE_MODEL`), any other by the default one. An airborne scan that shows none of these
is still asked of that network: where it puts its points well beyond the model's footprint, the
model is flagged ``"completion_extends"`` and left as it is (`CompletionPolicy.checks_extent`): a
part cut off and an L's notch look alike in the points, the network fills both.

Only then is the scan completed and reconstructed again. Which model is kept depends on the hole:

- where the outline shows it (a crop, an occlusion, points the model misses), the first model is
  kept when it explains nearly all its observed points (``keep_explaining``): predictions can only
  add surface there that no point asked for. Otherwise the completed model is kept when closed
  and about as true to the observed points (``max_fit_loss``);
- where the roof was not seen, the share says nothing (a flat cap explains every wall point, and
  so does a hip roof): the completed model must also have its surface about as well supported by
  points (observed and predicted) as the first (``max_support_loss``);
- where the walls' sloped tops gave the roof, the first model is kept unless the completion
  took the tops for a cut (`roof.RoofReport.cut_top`);
- where an airborne outline looks cut, the completed model is kept when closed and about as true
  to the observed points (``max_fit_loss``): the first model explains its points whatever part
  was cut off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .predicted import WALLED_SHARE

__all__ = ["FitReport", "CompletionPolicy", "QualityGate", "model_fit", "surface_support", "plan_footprint", "plan_rings", "outline_fill",
           "predictions_outside"]

# `CompletionPolicy.reason`'s last case, which `CompletionPolicy.roof_shown` names.
_ROOF_FROM_SLOPED_TOPS = "the roof was inferred from the walls' sloped tops"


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
    from .evaluate import points_to_mesh

    if len(points) == 0 or len(triangles) == 0:
        return FitReport(tolerance=tolerance)
    distance = points_to_mesh(points, vertices, triangles)
    return FitReport(float(np.sqrt(np.mean(distance**2))), float(np.mean(distance <= tolerance)), tolerance)


def surface_support(mesh, points: np.ndarray, tolerance: float, n_samples: int = 4000, seed: int = 0) -> float:
    """Share of a mesh's surface (area-uniform samples) within ``tolerance`` metres of a point
    of (N, 3) ``points`` (same frame; projected coordinates are fine)."""
    from scipy.spatial import cKDTree

    from .evaluate import sample_mesh

    vertices, triangles = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    if len(triangles) == 0 or len(points) == 0:
        return 0.0
    centre = points.mean(axis=0)
    samples = sample_mesh(vertices - centre, triangles, n_samples, seed)
    distance, _ = cKDTree(points - centre).query(samples, k=1)
    return float(np.mean(distance <= tolerance))


@dataclass(frozen=True)
class CompletionPolicy:
    """The constants of ``complete="auto"``.

    Attributes
    ----------
    min_within : float
        A model with fewer of its observed points within two spacings misses part of the scan.
        0.9: complete synthetic and real airborne models keep 0.95 and more (see
        ``benchmarks/results/incomplete.md``).
    max_fit_loss : float
        The completed model is kept only if its share of observed points within two spacings is
        at most this much lower than the first model's.
    support_factor, max_support_loss : float
        ... and if the share of its surface within ``support_factor`` x the fit tolerance of a
        point (`surface_support`) is at most ``max_support_loss`` lower than the first model's.
        Chosen on the incomplete benchmark's first two test seeds a kind (crop 25/40%, wall and
        roof gone; the third seed is not used for it): mean |volume error| 0.126 at 0, 0.117 at
        0.05, 0.103 at 0.1, the wall-gone row unchanged (0.009); without the check a wrong
        completion of a wall-gone L was kept (83% volume error). Since ``keep_explaining``
        came, the check applies only when the roof was not seen.
    keep_explaining : float
        A first model whose hole shows in the outline is kept when at least this share of its
        observed points lie within two spacings of it. Chosen on tuning seeds 50-55 of the
        incomplete benchmark's scans (crop 25/40%; 50-53 for wall, two walls, roof and band
        gone), never on its test seeds: crops' mean |volume error| 0.087 -> 0.060 (0.98: 0.061,
        0.995: 0.061), the other patterns 0.024 -> 0.023, no pattern worse. A crop's first
        model that misses points is a sliver cut at the crop's edge, one that explains them
        all is closed where the building is; the surface-support check had kept many slivers
        (their inferred walls stand where the scan's points end).
    flag_change : float
        A kept completed model whose volume differs from the first model's by more than this
        share (or that is the only closed one) is flagged ``"shape_from_completion"``: its
        shape there rests on the network's points, where the scan had none. 0.05: on the
        incomplete benchmark's tuning seeds 50-53 (all patterns), 26 of the 53 completed models
        kept were more than 5% off the true volume, 13 of them with no flag; every kept
        completion but 5 changed the volume by more than 5%, and 1 of those 5 was off.
    select_seconds : float
        Seconds each face selection of the completed reconstruction may take (its
        `select.SelectConfig.time_limit`, never more than the caller's): the limit a wider
        arrangement gets once a closed model is in hand, where the scan's own reconstruction
        gives a restricted one 3 s. A network's points add planes, and on a real airborne roof
        the completed arrangements can take the solver to its limit on every attempt: Building3D
        1 spent 9.8 s on a completion the policy did not keep, 7.3 s at 2 s (2.5 s without
        completion); 10005 6.1 s, 4.6 s at 2 s. Not 1 s: the full completed arrangement of the
        incomplete benchmark's crop 40% U 3000701 then stopped on a worse incumbent (with the
        2025 model, volume error 0.07 -> 0.68), and five more test scans got worse. Nor three
        times as long (6 s an attempt, with the pipeline's 3 s and 2 s attempt limits tripled
        for that pass), measured side by side with 2 s on the five-view real crops: 80 of 465
        within 5% against 77, mean |volume error| 0.249 against 0.251, 29 completed selections
        still at their limit against 37, 53% more time in all. Two runs at 2 s of the same
        code differ by as much (78 and 78 within 5%, 40 of 465 crops different). All of these
        were measured with PolyFit's pairwise sharp-edge rows; with the per-face rows
        (`select.build_problem`) 24 of the 1148 selections of those crops stop at 2 s, and two
        runs give the same 465 models.
    complete_cut_outlines : bool
        Complete an airborne scan whose model's outline looks cut (`outline_cut`). On every real
        airborne building cropped by 25% from each of PF-Net's five viewpoints
        (`benchmarks/results/incomplete_real_views.md`, ``ours_auto``), within 5% of the whole
        scan's volume: Building3D first (tuning) half 7 -> 13 of 105, second (held-out) 3 -> 12
        of 110, City3D 17 -> 26 and 19 -> 28 of 125; as many left wrong and unflagged as
        before. It completes the whole buildings flagged so too (walls at odd angles: 4 of 93
        changed, all flagged before and after; `reconstruction.md`).
    airborne_model : str
        The bundled model (`complete.default_model_path`) that completes an airborne scan whose
        outline looks cut (`model_for`); "" for the default model. On those crops, through ``predicted=`` always,
        within 5% of the uncropped scan's volume: Building3D first (tuning) half 18% with the
        synthetic-trained model -> 29% with this one, second (held-out) 25% -> 36%, City3D
        17% -> 31%, 14% -> 31% (the true missing points: 73, 78, 52, 56%).
    check_extent : bool
        Ask `airborne_model` of an airborne scan's closed model that nothing else sent to
        completion (`checks_extent`), and flag it ``"completion_extends"`` where more than
        ``max_outside`` of the network's points lie off the scanned surface and outside the
        model's footprint grown by ``outside_margin`` (metres; `predictions_outside`). One
        network call (about 10 ms); the model is not changed. Not where the caller gave the
        footprint: it says where the building ends.
    max_outside, outside_margin : float
        Chosen on the tuning halves of the five-view real crops (`benchmarks/results/
        incomplete_real_views.md`, ``ours_auto`` before the check): of the closed crops more than
        5% off that carried no flag, Building3D 34 of 38 and City3D 9 of 34 flagged, none of the
        14 + 1 right unflagged crops nor of the 17 + 23 unflagged whole buildings. Held-out
        halves: 36 of 44 and 12 of 35; none of the right crops, but 5 of the 19 unflagged whole
        Building3D buildings (L-shaped: the network, trained on crops, fills the notch) and
        none of the 20 City3D. Completing the flagged crops instead would bring 15-17 of 34-36
        (Building3D) within 5% but fill those five Ls: flagged, not completed by default
        (`complete_extending`). `benchmarks/extent_check.py` measures the check for every
        airborne model and threshold: no other threshold, second seed, ablation row, agreement
        of two of them, or a network trained with whole roofs too separates the Ls from the
        cut-off parts (`benchmarks/results/extent_check.md`).
    complete_extending : bool
        Complete a model flagged ``"completion_extends"`` with the airborne model's points (the
        ones the check drew, through ``predicted=``) and keep the completed model when it is
        closed and about as true to the observed points (`choose`); it then carries
        ``"shape_from_completion"`` where the volume changed by more than ``flag_change``.
        Off by default: it fills an L's notch as readily as a cut-off part (the flag cannot tell
        them apart; see ``max_outside``). For a user who knows the scans were cropped.
    max_airborne_walls : float
        ``complete=True`` without a caller's model completes a scan whose near-vertical planes
        (within 10 degrees) hold under this share of its thinned points with `airborne_model`
        (`model_for_planes`). Measured on the incomplete benchmark's scans: every synthetic
        scan with walls (210, every pattern) 0.21 and more, the roof-gone ones 0.97; the 465
        five-view real crops 0 (Building3D) and at most 0.29 (City3D, median 0). On those crops
        the airborne model through ``predicted=`` brings 29 / 36 / 31 / 31% within 5% of the
        whole scan's volume (Building3D first, second half, City3D first, second), the default
        model 18 / 25 / 17 / 14% (`benchmarks/results/incomplete_real_views.md`, ``ours_roof``
        and ``ours``).
    """

    min_within: float = 0.9
    max_fit_loss: float = 0.02
    support_factor: float = 2.0
    max_support_loss: float = 0.1
    keep_explaining: float = 0.99
    flag_change: float = 0.05
    select_seconds: float = 2.0
    complete_cut_outlines: bool = True
    airborne_model: str = "cpu_roof.onnx"
    check_extent: bool = True
    max_outside: float = 0.05
    outside_margin: float = 1.0
    max_airborne_walls: float = 0.1
    complete_extending: bool = False

    def reason(self, result) -> str | None:
        """Why a model without completion shows a hole (None: it shows none)."""
        if result is None or not result.watertight:
            return "no closed model"
        if _roof_unseen(result):
            return "the roof was not seen"
        if result.walls.hole_edges:
            return f"{result.walls.hole_edges} outline edge(s) of a hole"
        if result.fit.within < self.min_within:
            return f"the model misses {1 - result.fit.within:.0%} of its points"
        cut = self.outline_cut(result)
        if cut:
            return f"an airborne scan whose outline looks cut ({', '.join(cut)})"
        if result.roof.lacks_roof:
            return _ROOF_FROM_SLOPED_TOPS
        return None

    def choose(self, plain, completed, observed: np.ndarray | None = None):
        """The model to keep (see the module's docstring): the completed one when closed and
        about as true to the observed points, and then, where the first model's hole shows in
        its outline, when the first model misses some of its points; where the roof was not
        seen, when its surface is at least as well supported by points (observed, and its kept
        predictions, ``completed.predictions``) as the first model's: a completion that gives
        the roof puts points where the first model has only a guessed cap, one that goes wrong
        builds surface that no point asked for."""
        if completed is None or not completed.watertight:
            return plain if plain is not None else completed
        if plain is None or not plain.watertight:
            return completed
        if completed.fit.within < plain.fit.within - self.max_fit_loss:
            return plain
        if self.outline_cut(plain) or "completion_extends" in plain.flags:
            # An airborne roof with a part cut off explains its points as a smaller building:
            # the share of points explained says nothing, the completion gives the rest.
            return completed
        if self.roof_shown(plain):
            # The walls showed the roof: only a completion that found them cut off from above
            # (its points nearly all well over the walls' tops) overturns it.
            return completed if completed.roof.cut_top else plain
        if not _roof_unseen(plain):
            return plain if plain.fit.within >= self.keep_explaining else completed
        if observed is not None:
            tolerance = self.support_factor * max(plain.fit.tolerance, completed.fit.tolerance)
            with_predictions = np.concatenate([observed, completed.predictions]) if len(completed.predictions) else observed
            if surface_support(completed.mesh, with_predictions, tolerance) < surface_support(plain.mesh, observed, tolerance) - self.max_support_loss:
                return plain
        return completed

    def outline_cut(self, result) -> list[str]:
        """The outline flags (`QualityGate`: ``"outline_oblique"``, ``"outline_unfilled"``) of an
        airborne scan's model (walls not seen, `walls.WallReport.lacks_walls`, roof seen): its
        outline runs across at odd angles, or it leaves part of its points' outline unbuilt, as
        where a part of the roof was cut off. Empty for a scan with its walls (a hole shows in
        their outline, `walls.WallReport.hole_edges`) or when ``complete_cut_outlines`` is off."""
        if not self.complete_cut_outlines or result is None or not result.walls.lacks_walls or result.roof.lacks_roof:
            return []
        return [flag for flag in ("outline_oblique", "outline_unfilled") if flag in result.flags]

    def model_for(self, plain, given=None):
        """The completion model for a scan: ``given`` (the caller's) when there is one; else, for
        an airborne scan whose outline looks cut (`outline_cut`), the bundled `airborne_model`
        when installed; else None (the default model).

        Not for an airborne scan completed for another reason (its model misses points, or is
        not closed): on the whole real buildings of `benchmarks/reconstruction.py` that
        ``"auto"`` completed so, the airborne model's completion lowered the roof RMS of 3
        models by 30-65% (Building3D 10005, 10060, City3D 48) and raised that of 3 by 50-210%
        (Building3D 10030, 10053, City3D 78): no ground to change the default."""
        from .complete import default_model_path

        if given is not None or not self.airborne_model or not self.outline_cut(plain):
            # The default named: the completed reconstruction (``complete=True``) would
            # otherwise choose by its planes (`model_for_planes`).
            return given if given is not None else str(default_model_path())
        path = default_model_path(self.airborne_model)
        return str(path) if path.exists() else str(default_model_path())

    def model_for_planes(self, planes: list, n_points: int, given=None):
        """``complete=True``'s model: ``given`` (the caller's) when there is one; else
        `airborne_model`, when installed, for a scan whose near-vertical planes hold under
        ``max_airborne_walls`` of its ``n_points`` (thinned) points (`planes.Plane` list, as
        detected); else None (the default model)."""
        from .complete import default_model_path

        if given is not None or not self.airborne_model or n_points <= 0:
            return given
        from .predicted import wall_share

        path = default_model_path(self.airborne_model)
        return str(path) if wall_share(planes, n_points) < self.max_airborne_walls and path.exists() else None

    def checks_extent(self, result) -> bool:
        """Whether `check_extent` applies: a closed model of an airborne scan (walls not seen,
        roof seen) that nothing sent to completion (`reason` None) and an `airborne_model` to ask."""
        return (self.check_extent and bool(self.airborne_model) and result is not None and result.watertight
                and result.walls.lacks_walls and not result.roof.lacks_roof and self.reason(result) is None)

    def extends(self, share_outside: float) -> bool:
        """Whether a completion with this share of its points outside the model's footprint
        (`predictions_outside`) says the building reaches beyond the model."""
        return share_outside > self.max_outside

    def roof_shown(self, result) -> bool:
        """The scan showed no roof, its walls' sloped tops gave it, and nothing else points at a
        hole (`reason`'s last case): only a completion that finds the tops a cut's edge
        overturns that roof."""
        return self.reason(result) == _ROOF_FROM_SLOPED_TOPS

    def carried_flags(self, plain, kept) -> list[str]:
        """The flags a closed completed model that replaced the first model takes on.

        - The first model's ``"roof_guessed"``: a completed roof that replaced a guessed cap
          stands on predictions where the scan saw none, as much a guess.
        - ``"shape_from_completion"`` when the completion changed the volume by more than
          ``flag_change`` (or gave the only closed model): half the completions kept on the
          benchmark's tuning scans were more than 5% off, so the shape there is a guess.
        """
        if kept is plain or kept is None or not kept.watertight:
            return []
        carried = [flag for flag in ("roof_guessed",) if plain is not None and flag in plain.flags and flag not in kept.flags]
        if (plain is None or not plain.watertight or not plain.volume > 0
                or abs(kept.volume / plain.volume - 1.0) > self.flag_change):
            carried.append("shape_from_completion")
        return carried


def _roof_unseen(result) -> bool:
    """The scan showed no roof and its walls' tops are level: the roof is a guess. Sloped tops
    (gable ends, a shed's sides) show it."""
    return result.roof.lacks_roof and result.roof.from_walls != "sloped"


@dataclass(frozen=True)
class QualityGate:
    """When a closed model is doubtful, measured against its own points (3DBAG-style checks).

    Attributes
    ----------
    min_within : float
        ``"misses_points"`` below this share of observed points within two spacings.
    min_within_walled, walled_share : float
        ... and below ``min_within_walled`` for a scan that saw its walls (near-vertical planes
        hold at least ``walled_share`` of its points, `predicted.wall_share`): it saw the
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
        ``min_within``. 0.25: `predicted.WALLED_SHARE`, as for `predicted.roofless_walls`.
    min_explained : float
        ``"explains_little"`` below this share of observed points within two spacings: the
        closed model is no model of the scanned building (a near-empty box, a sliver left by a
        face selection stopped at its time limit on a huge arrangement). `pipeline.reconstruct`
        raises `errors.ReconstructionFailed` for it, and a result that carries the flag is not
        `pipeline.ReconstructionResult.usable`. 0.15: of the 5 115 real five-view crop models
        of `benchmarks/results/incomplete_real_views.csv` (every row, before the flag), 45
        closed ones explain under 0.2 of their points: 44 are more than 29% off the uncropped
        scan's volume (42 more than 80%), and the one within 10% explains 0.1996 (Building3D
        1, an ablation row; the whole scan's model explains 0.41). The 38 under 0.15 are all
        more than 90% off. None of the 586 whole models of `reconstruction.csv` explains under
        0.36; of the 10 874 closed synthetic ones of `incomplete.csv` one under 0.2 (0.179,
        93% off) and none under 0.15.
    max_rms : float
        ``"rms_over_1m"`` above this RMS (metres) of the observed points to the model.
    min_footprint : float
        ``"footprint_too_small"`` when the model's plan area is below this share of the points'
        plan hull area (a sliver, a part cut off).
    min_height : float
        ``"too_low"`` when the model's height is below this share of the points' height span.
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
        Held-out halves (47 buildings): 82 of 184, and 4.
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
    """

    min_within: float = 0.8
    min_within_walled: float = 0.9
    min_explained: float = 0.15
    walled_share: float = WALLED_SHARE
    max_rms: float = 1.0
    min_footprint: float = 0.6
    min_height: float = 0.6
    flag_roof_guess: bool = True
    flag_predicted_faces: bool = True
    max_oblique_share: float = 0.15
    oblique_deg: float = 10.0
    min_outline_fill: float = 0.9

    def flags(self, fit: FitReport, points: np.ndarray, vertices: np.ndarray, roof=None, guessed_faces: int = 0,
              ground_rings: list | None = None, outline_area: float = 0.0, footprint_given: bool = False,
              footprint=None, wall_share: float = 0.0) -> list[str]:
        """The checks a model fails; ``points`` (N, 3) observed, ``vertices`` (V, 3) the model's,
        one frame (metres); ``roof`` the model's `roof.RoofReport`, when there is one;
        ``guessed_faces`` its faces resting mainly on a network's predictions; ``ground_rings``
        the (K, 2) plan rings of its ground faces; ``outline_area`` the area inside the scan's
        outline (`walls.WallReport.outline_area`; 0: none); ``footprint_given``: the caller gave
        the outline, whose shape is then no evidence; ``footprint`` the ground faces' union
        when the caller has it (`plan_footprint`; default: made from ``ground_rings``);
        ``wall_share`` the share of the scan's points on its near-vertical planes
        (`predicted.wall_share`)."""
        from scipy.spatial import ConvexHull, QhullError

        from .outline import oblique_share

        out = []
        if self.flag_roof_guess and roof is not None and roof.lacks_roof and roof.from_walls == "flat":
            out.append("roof_guessed")
        if self.flag_predicted_faces and guessed_faces > 0:
            out.append("rests_on_predictions")
        min_within = self.min_within_walled if wall_share >= self.walled_share else self.min_within
        if np.isfinite(fit.within) and fit.within < min_within:
            out.append("misses_points")
        if np.isfinite(fit.within) and fit.within < self.min_explained:
            out.append("explains_little")
        if np.isfinite(fit.rms) and fit.rms > self.max_rms:
            out.append("rms_over_1m")
        if len(vertices) >= 3 and len(points) >= 3:
            try:
                ratio = ConvexHull(vertices[:, :2]).volume / ConvexHull(points[:, :2]).volume
            except QhullError:
                ratio = 0.0
            if ratio < self.min_footprint:
                out.append("footprint_too_small")
            span = float(np.ptp(points[:, 2]))
            if span > 0 and float(np.ptp(vertices[:, 2])) < self.min_height * span:
                out.append("too_low")
        if ground_rings or footprint is not None:
            # One footprint from the ground faces (a footprint split into faces, without the
            # edges they share), for both checks of its shape.
            footprint = plan_footprint(ground_rings) if footprint is None else footprint
            if not footprint_given and oblique_share(plan_rings(footprint), self.oblique_deg) > self.max_oblique_share:
                out.append("outline_oblique")
            if outline_fill(footprint, outline_area) < self.min_outline_fill:
                out.append("outline_unfilled")
        return out


def plan_footprint(ground_rings: list, holes: list | None = None):
    """A model's plan footprint: the union (shapely) of its ground faces' (K, 2) rings; with
    ``holes`` (per ring, the list of its faces' hole rings, (M, 2) each), without them (a
    courtyard). Default: holes filled."""
    return _union(ground_rings or [], holes)


def outline_fill(footprint, outline_area: float) -> float:
    """The area inside a model's plan ``footprint`` (`plan_footprint`; holes filled) over
    ``outline_area``, the area inside its scan's outline (`walls.WallReport.outline_area`,
    m^2); NaN where there is no outline to measure against. Under 1: the model leaves part
    of the outline its points drew unbuilt (a roof cropped from above, bridged by a steep face)."""
    from .outline import filled_area

    if not outline_area > 0:
        return float("nan")
    return filled_area(footprint) / outline_area


def predictions_outside(predicted: np.ndarray, observed: np.ndarray, footprint, keep_out: float, margin: float,
                        seed: int = 0) -> float:
    """The share of a completion's points that lie off the scanned surface and outside a model's
    footprint.

    Parameters
    ----------
    predicted : (M, 3) float64
        The completion's points; ``observed`` (N, 3) the scanned ones, the same frame (metres).
    footprint : shapely geometry
        The model's plan footprint with its holes (`plan_footprint`), the same frame: a
        prediction over a courtyard is outside (a roof cropped from the top can leave one).
    keep_out : float
        A prediction within this many observed point spacings (the median distance from a point
        to its nearest neighbour, on a sample drawn with ``seed``) of an observed point lies on
        the scanned surface and counts as inside.
    margin : float
        The footprint is grown by this (metres) first.

    Returns
    -------
    float
        In [0, 1]; 0 for no predictions.
    """
    import shapely
    from scipy.spatial import cKDTree

    from .optimize import point_spacing

    if len(predicted) == 0:
        return 0.0
    tree = cKDTree(observed)
    spacing = point_spacing(observed, seed=seed, tree=tree)
    distance, _ = tree.query(predicted, k=1)
    outside = ~shapely.contains_xy(footprint.buffer(margin), predicted[:, 0], predicted[:, 1])
    return float(np.mean(outside & (distance > keep_out * spacing)))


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
