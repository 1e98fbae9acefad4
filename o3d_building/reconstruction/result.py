"""What `reconstruct(..., return_result=True)` returns: the model, its faces and planes, and
every stage's report, in the input's coordinates unless a field says otherwise."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry.frame import Recentred
from .quality import FitReport
from .roof import RoofReport
from .select import SolverReport
from .walls import WallReport

__all__ = ["ReconstructionResult"]


@dataclass
class ReconstructionResult:
    """Everything `reconstruct(..., return_result=True)` reports.

    Attributes
    ----------
    mesh : o3d.geometry.TriangleMesh
        In the input's coordinates.
    polygons : list[Polygon]
        Planar faces after merging coplanar neighbours, labelled roof / wall / ground / ceiling
        (`polygons.label_for_normal`), in the input's coordinates.
    planes : list[Plane]
        Supporting planes in the local frame (``offset_frame`` maps it back).
    n_candidates : int
    timings : dict[str, float]
        Seconds per stage: ``input`` (thinning, the up axis, the one-building check),
        ``optimize``, ``planes``, ``roof``, ``walls``, ``candidates``, ``energy``, ``select``,
        ``mesh``, ``measure`` (fit and flags); where they ran, ``extent_check`` (the airborne
        completion model asked where the building ends), ``complete``, ``predicted`` and
        ``on_footprint``; with ``complete="auto"`` and two passes, ``other_pass``, the seconds
        of the pass whose model was not kept.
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
        The quality checks a closed model fails (`quality.QualityGate`): a doubtful model. With
        ``complete="auto"``, also ``"shape_from_completion"`` on a kept completion that changed
        the volume by more than 5% (`completion.policy.CompletionPolicy.carried_flags`); with predictions,
        ``"rests_on_predictions"`` when a face rests mainly on a network's points; with
        ``complete="auto"`` on an airborne scan not completed, ``"completion_extends"`` when the
        airborne completion model puts its points beyond the footprint
        (`completion.policy.CompletionPolicy.checks_extent`). Empty for a model that passes them.
    completion : str
        With ``complete="auto"``: why the scan was completed, or why the completion model was
        asked and its points not used ("" when neither).
    up : str
        The cloud's up axis (a key of `frame.UP_AXES`). When not ``"z"``, the cloud was turned
        Z-up for the reconstruction; ``mesh`` and ``polygons`` are in the cloud's own axes,
        ``planes`` and ``frame`` in the turned ones.
    outline_fill : float
        The area inside the model's footprint over the area inside its points' outline
        (`walls.WallReport.outline_area`; `quality.outline_fill`): under
        `quality.QualityGate.min_outline_fill` the model is flagged ``"outline_unfilled"``.
        NaN for an open model or where there is no outline.
    wall_share : float
        The share of the scanned points on near-vertical planes (`predicted.wall_share`): an
        airborne scan holds under about a tenth.
    unobserved : float
        The share of the model's plan that stands over no observed point (none within
        ``fit.tolerance`` in plan; `quality.unobserved_share`): there the model is a guess.
        Above `quality.QualityGate.max_unobserved` the model is flagged ``"plan_unobserved"``.
        NaN for an open model.
    oblique_edges : (E, 2, 2) float64
        The model's footprint edges more than `quality.QualityGate.oblique_deg` off its two main
        axes (`outline.oblique_edges`), each edge's two plan (x, y) ends in the input's frame
        (of the z-up cloud where ``up`` is not ``"z"``): where to look when the model is flagged
        ``"outline_oblique"``, a crop's edge or walls at odd angles. Empty for an open model.
    completion_outside : float
        With ``complete="auto"`` on an airborne scan's model that nothing else sent to
        completion (`completion.policy.CompletionPolicy.checks_extent`): the share of the airborne
        completion model's points off the scan and outside the scan's own model's footprint
        (`completion.policy.predictions_outside`); above `completion.policy.CompletionPolicy.max_outside` the model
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
    unobserved: float = float("nan")
    wall_share: float = 0.0
    oblique_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    completion_outside: float = float("nan")

    @property
    def usable(self) -> bool:
        """Closed, and explaining enough of its points to be a model of the building (not
        flagged ``"explains_little"``, `quality.QualityGate.min_explained`): what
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
