"""When to complete a scan, and which of two models to keep (``ReconstructionConfig.complete="auto"``).

A completion network's points help where the scan has a hole and hurt where it has none (they
add planes the building does not have). The scan's model without completion says which it is:

- it is not closed;
- with ``complete_unseen_roof`` only (off by default), the scan had no roof and the walls' tops
  are level (`roof.RoofReport`): a flat cap on them is a guess (flagged ``"roof_guessed"``), but
  so is any roof a network puts there, and sloped tops (gable ends, a shed's sides) show it;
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
`network.AIRBORNE_MODEL`), any other by the default one. An airborne scan that shows none of these
is still asked of that network: where it puts its points well beyond the model's footprint, the
model is flagged ``"completion_extends"`` and left as it is (`CompletionPolicy.checks_extent`): a
part cut off and an L's notch look alike in the points, the network fills both.

Only then is the scan completed and reconstructed again. Which model is kept depends on the hole:

- where the outline shows it (a crop, an occlusion, points the model misses), the first model is
  kept when it explains nearly all its observed points (``keep_explaining``): predictions can only
  add surface there that no point asked for. Otherwise the completed model is kept when closed
  and about as true to the observed points (``max_fit_loss``);
- where the roof was not seen, the share says nothing (a flat cap explains every wall point, and
  so does a hip roof): the completed model is kept when closed and about as true to the observed
  points (``max_fit_loss``);
- where the walls' sloped tops gave the roof, the first model is kept unless the completion
  took the tops for a cut (`roof.RoofReport.cut_top`);
- where an airborne outline looks cut, the completed model is kept when closed and about as true
  to the observed points (``max_fit_loss``): the first model explains its points whatever part
  was cut off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ModelFileError, NotEnoughPlanesError, ReconstructionFailed
from ..geometry.frame import as_points
from ..reconstruction.candidates import ArrangementTooLarge
from ..reconstruction.predicted import check_predicted, height_over_roof
from ..reconstruction.quality import open_plan
from ..reconstruction.steps import prepare, reconstruct_prepared
from .network import predict_missing

__all__ = ["CompletionPolicy", "predictions_outside", "reconstruct_auto", "complete_scan", "observed_sample", "extent_share", "extent_points"]

# `CompletionPolicy.reason`'s last case, which `CompletionPolicy.roof_shown` names.
_ROOF_FROM_SLOPED_TOPS = "the roof was inferred from the walls' sloped tops"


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
        A check of the surface's support by points (observed and predicted) against the first
        model's, where the roof was not seen, was here too: switched off (`python
        benchmarks/rules.py --try support_check:completion_policy.max_support_loss=1.0` at
        6a9dfac, `benchmarks/results/rules_removed.md`), none of the 499 default models moved
        (since ``keep_explaining`` and ``complete_unseen_roof`` it had nothing left to decide),
        and it went.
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
        The bundled model (`network.default_model_path`) that completes an airborne scan whose
        outline looks cut (`model_for`); "" for the default model. On those crops, through ``predicted=`` always,
        within 5% of the uncropped scan's volume: Building3D first (tuning) half 18% with the
        synthetic-trained model -> 29% with this one, second (held-out) 25% -> 36%, City3D
        17% -> 31%, 14% -> 31% (the true missing points: 73, 78, 52, 56%). Tried in its place,
        ``ablations/cpu_general`` (512 inputs, real roofs in two samples of five): on all 465
        of those crops, held-out halves 38 within 5% with ``"auto"`` against this one's 40, 64
        with ``complete=True`` against 81, the gain on the tuning halves only
        (`benchmarks/results/incomplete_real_views.md`, the ``_cpu_general`` rows).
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
        cut-off parts (`benchmarks/results/extent_check.md`), and neither do the network's points
        beyond the plan's convex hull nor those beyond no scanned wall (the five-view crops it
        flags rightly: 26 and 52 of 88 kept; `benchmarks/results/cut_signals.md`).
    complete_extending : bool or "holes"
        Complete a model flagged ``"completion_extends"`` with the airborne model's points (the
        ones the check drew, through ``predicted=``) and keep the completed model when it is
        closed and about as true to the observed points (`choose`); it then carries
        ``"shape_from_completion"`` where the volume changed by more than ``flag_change``.
        Off by default: it fills an L's notch as readily as a cut-off part (the flag cannot tell
        them apart; see ``max_outside``). For a user who knows the scans were cropped.
        ``"holes"``: only where more than ``max_outside`` of the network's points fall into a
        hole of the model's plan (`hole_share`): a roof cropped from the top leaves one, an
        L's notch does not, but a courtyard is one too. On `benchmarks/rules.py`'s cases
        (`benchmarks/results/rules_tried.md`, f6d5ceb): real crops from the top 11 better and
        1 worse (within 5%: 12 -> 17 of 46 on the tuning halves, 4 -> 7 of 47 held out), no
        whole real model moved, 3 of the 4 whole synthetic airborne courtyards filled (19-26%
        over, flagged); True: 16 better and 2 worse (4 -> 9 held out), but 7 whole synthetic
        L, T, U and courtyard buildings and 2 whole real ones filled (Building3D 10052, an L,
        by 23%). The 465 five-view real crops (`benchmarks/results/incomplete_real_views.md`,
        b98532c) within 5%: 78 by default, 86 with "holes" (all on the top view), 109 with True.
    complete_unseen_roof : bool
        Complete a scan that showed no roof and whose walls' tops are level (`_roof_unseen`)
        for that alone; off, its model keeps the flat cap at the walls' tops, flagged
        ``"roof_guessed"``, unless something else sends it to completion (a hole in its outline,
        points it misses). A flat roof and a hip one leave the same level tops: the networks
        put a sloped roof on both. Off by default, measured on houses of a generator no model
        was trained on (`benchmarks/results/generalisation.md`, roof pattern, 12 houses): on,
        the 3 flat boxes went from 1-3% off to 11-38% off, 2 of the 3 hips from 20-25% to
        10-15% off (all flagged either way), sheds and gables unchanged (their sloped tops show
        the roof): 6 of 12 within 5% against 9 off, 3 worse than plain against none. The
        project's own generator's roof-gone test scans (`incomplete.md`): on, the 3 flat ones
        1-2% off -> 3-31%, one multi 20% -> 32%; hips 11-14% -> 3-9%, pyramids 24% and 10% ->
        11% and 1%; within 5% 19 of 30 on, 18 off. Off, a flat roof stays flat and a guessed
        roof is flagged (`benchmarks/rules.py`, ``keep_unseen_cap``).
    max_shrink : float or None
        A completed model whose volume is more than this share below the first model's is not
        kept: a part missing from a scan is points missing, and the predictions for it add to
        the model; a completion that shrinks it took the network's points for the building (a
        roof pulled down, a part left out). With a footprint the walls stand on it, so a
        completion may add roof, never take away what the footprint shows: there a completed
        model smaller at all is not kept (the limit is 0, no number chosen). None: off, with a
        footprint too (the ``auto_shrinking`` rows of `benchmarks/results/generalisation.md`).
        The 0 with a footprint, against this share, on the 156 ``auto_footprint`` cases of
        `benchmarks/results/generalisation.md` (36 houses, 120 real crops; `python
        benchmarks/generalisation.py --rows auto_footprint --append` and the same with
        ``--no-houses --views 5 --first-view 2``): 3 completions kept had shrunk the model by
        2.6-4.3%. Now plain is kept: Building3D 10 (tuning, viewpoint 0) 4.0 -> 0.0% off and
        10038 (held out, viewpoint 2) 8.7 -> 6.2% off, better; Building3D 10 (viewpoint 1)
        0.4 -> 4.0% off, plain's own figure. Within 5% 121 -> 121; worse than plain 3 -> 1
        (City3D 62, a completion that grew the model).
        Without a footprint, a shrinking completion is kept where the first model fails the
        quality gate's fit check (``"misses_points"``: scanned points it does not explain)
        and the completed one passes it (`_fit_restored`): the scan's own points, not the
        network's, then show the first model too large. The failure it fixes: a courtyard
        building whose roof no scan saw came back a filled block (the roof stage's outline
        fills every hole), missing the courtyard walls' points (27-34% of them), and its
        completion, which kept the courtyard, was refused for shrinking it. With it, on
        `benchmarks/rules.py`'s 499 default cases 2 models moved, both roof-gone courtyards
        (tuning seed 38.7% -> 9.9% off, held-out seed 21.7% -> 6.0%); on the 465 five-view
        real crops 1 (City3D 58's view 3, held out: 7.2% over, flagged ``misses_points``, ->
        8.2% under, flagged ``shape_from_completion``); none of the 156 ``auto`` cases of
        `benchmarks/results/generalisation.md`; `speed_ab.py`'s three roofless courtyards RMS
        2.33 / 1.43 / 1.80 m -> 0.02 / 0.12 / 0.29 m.
        Tried and not kept (on e63f48f): a shrinking completion kept where it explains at least
        ``max_fit_loss`` more of the observed points. On `rules.py`'s cases 3 models better
        (Building3D 10053 whole, RMS 0.46 -> 0.19 m; two roofless courtyards 39% -> 10% and
        22% -> 6% off), none worse; but on the 465 five-view real crops (``ours_auto`` of
        `benchmarks/results/incomplete_real_views.md`, in a worktree) 1 crop better and 4 worse,
        City3D 6's view 2 from 22% over to 93% under, the count within 5% the same (79).
        The share itself was chosen with a footprint, before the 0 there, on the real 25% crops
        of `benchmarks/results/generalisation.md` (first two of PF-Net's viewpoints, 48 crops,
        ``auto_footprint``):
        every completion kept there that helped grew the volume (or shrank it by at most 3%);
        the 3 kept that shrank it by 22-32% each left the model 15-24 points further off than
        plain. On the crops from PF-Net's three other viewpoints (72, not looked at when
        choosing): within 5% 50 with the rule, 49 without (plain 48), worse than plain 2
        against 5.
        Without a footprint, not chosen again, measured on the 120 real 25% crops (``auto``
        against ``auto_shrinking``): worse than plain 8 -> 4 (tuning half 2 -> 1, held out 6 ->
        3); within 5% 23 -> 22 (held out: Building3D 10035 from viewpoint 1, whose first model
        was 56% over and which the completion shrank to 2% under); the houses unchanged. It
        never makes a model worse than plain (it keeps plain), but it loses completions that
        shrank a model rightly: in `benchmarks/results/rules.md` (``max_shrink``) switching it
        off helps 3 of the 140 synthetic incomplete test scans (within 5% 113 -> 114) and 1 of
        the 93 whole real buildings, and harms 1 of the 93 real top crops. Kept for "``auto``
        never worse than plain"; on all four sets, 5 models better with it, 5 worse.
    footprint_hole_only : bool
        With a footprint given, a model that misses its points (``min_within``) is completed
        only where part of its plan, the footprint, stands over no observed point (its
        ``unobserved`` share over `quality.QualityGate.max_unobserved`, that flag's threshold,
        not chosen again): the footprint gives the plan, and a roof whose details (dormers,
        chimneys, a mansard's steps) the model leaves out misses points that a network's
        cannot give. When it came, on the shared Amsterdam tiles (BAG footprints), 3 of the 9
        buildings the tiles hold whole were completed so and flagged ``"rests_on_predictions"``;
        with the rule none was (`benchmarks/party_walls.py`); and the City3D and Building3D
        scans given their whole model's plan (93) had 3 models change off, none for the better.
        Since then the completed models are no longer kept: off, no model of those 93 moves
        (`benchmarks/results/rules.md`, ``real_whole_footprint``), but 9 of the 92 closed ones
        run a completion pass against 2 with the rule, 23.0 s against 21.5 s in all
        (`benchmarks/results/footprint_passes.md`): the rule now saves time. The real 25% crops
        given the truth's plan (`benchmarks/results/generalisation.md`, the ``_footprint`` rows,
        240 crops): not one model changed, their crops leave more than 8% of the footprint
        unobserved.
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
    keep_explaining: float = 0.99
    flag_change: float = 0.05
    select_seconds: float = 2.0
    complete_cut_outlines: bool = True
    airborne_model: str = "cpu_roof.onnx"
    check_extent: bool = True
    max_outside: float = 0.05
    outside_margin: float = 1.0
    max_airborne_walls: float = 0.1
    complete_extending: bool | str = False
    complete_unseen_roof: bool = False
    max_shrink: float | None = 0.05
    footprint_hole_only: bool = True

    def __post_init__(self):
        if self.complete_extending not in (True, False, "holes"):
            raise ValueError(f"complete_extending must be True, False or 'holes', not {self.complete_extending!r}")

    def reason(self, result, max_unobserved: float | None = None) -> str | None:
        """Why a model without completion shows a hole (None: it shows none); ``max_unobserved``
        (with a footprint given and `footprint_hole_only`, the gate's
        `quality.QualityGate.max_unobserved`): a model that misses points shows a hole only
        where more than this share of its plan stands over no point."""
        if result is None or not result.watertight:
            return "no closed model"
        unseen = _roof_unseen(result)
        if unseen and self.complete_unseen_roof:
            return "the roof was not seen"
        if result.walls.hole_edges:
            return f"{result.walls.hole_edges} outline edge(s) of a hole"
        hole = max_unobserved is None or result.unobserved > max_unobserved
        if result.fit.within < self.min_within and hole:
            return f"the model misses {1 - result.fit.within:.0%} of its points"
        cut = self.outline_cut(result)
        if cut:
            return f"an airborne scan whose outline looks cut ({', '.join(cut)})"
        if result.roof.lacks_roof and not unseen:
            return _ROOF_FROM_SLOPED_TOPS
        return None

    def choose(self, plain, completed, footprint_given: bool = False):
        """The model to keep (see the module's docstring): the completed one when closed and
        about as true to the observed points, and then, where the first model's hole shows in
        its outline, when the first model misses some of its points. A completed model smaller
        than the first by over ``max_shrink`` is not kept, nor, with a footprint given, one
        smaller at all."""
        if completed is None or not completed.watertight:
            return plain if plain is not None else completed
        if plain is None or not plain.watertight:
            return completed
        if completed.fit.within < plain.fit.within - self.max_fit_loss:
            return plain
        # A scan with a part missing lacks points (and a footprint shows the plan): a
        # completion may add to the model, not take it away.
        if (self.max_shrink is not None and completed.volume < (1.0 - (0.0 if footprint_given else self.max_shrink)) * plain.volume
                and (footprint_given or not _fit_restored(plain, completed))):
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
        from .network import default_model_path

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
        from .network import default_model_path

        if given is not None or not self.airborne_model or n_points <= 0:
            return given
        from ..reconstruction.predicted import wall_share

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

    def completes_extending(self, predicted, outside, polygons) -> bool:
        """Whether a model (its ``polygons``) flagged ``"completion_extends"`` is completed with
        the check's points ``predicted`` (`complete_extending`), ``outside`` (M,) those of them
        the check found outside (`outside_mask`): always, never, or (``"holes"``) where more
        than `max_outside` of them fall into a hole of its plan (`hole_share`)."""
        if self.complete_extending != "holes":
            return bool(self.complete_extending)
        return hole_share(predicted, outside, polygons) > self.max_outside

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
    if len(predicted) == 0:
        return 0.0
    return _share(outside_mask(predicted, observed, footprint, keep_out, margin, seed))


def _share(outside: np.ndarray) -> float:
    """The share of an (M,) `outside_mask` that is set; 0 for no predictions."""
    return float(np.mean(outside)) if len(outside) else 0.0


def outside_mask(predicted: np.ndarray, observed: np.ndarray, footprint, keep_out: float, margin: float,
                 seed: int = 0) -> np.ndarray:
    """(M,) bool: whether each prediction lies off the scanned surface and outside ``footprint``
    grown by ``margin``, the points `predictions_outside` counts (the same parameters)."""
    import shapely
    from scipy.spatial import cKDTree

    from ..reconstruction.optimize import point_spacing

    tree = cKDTree(observed)
    spacing = point_spacing(observed, seed=seed, tree=tree)
    distance, _ = tree.query(predicted, k=1)
    outside = ~shapely.contains_xy(footprint.buffer(margin), predicted[:, 0], predicted[:, 1])
    return outside & (distance > keep_out * spacing)


def hole_share(predicted: np.ndarray, outside: np.ndarray, polygons: list) -> float:
    """The share of a completion's points ((M, 3), the frame of ``polygons``) that lie outside a
    model's plan (``outside`` (M,), `outside_mask` of its plan with its holes open) and over
    one of its holes (a courtyard, or where a roof was cropped from the top); 0 for none."""
    import shapely

    if len(predicted) == 0:
        return 0.0
    filled = shapely.union_all([shapely.Polygon(part.exterior) for part in shapely.get_parts(open_plan(polygons))])
    return float(np.mean(outside & shapely.contains_xy(filled, predicted[:, 0], predicted[:, 1])))


#: How ``completion`` ends on a first model kept over the completed one (`reconstruct_auto`).
NOT_KEPT = "completion tried, not kept"


def _fit_restored(plain, completed) -> bool:
    """The first model fails the quality gate's fit check (``"misses_points"``: scanned points
    it does not explain) and the completed one passes it."""
    return "misses_points" in plain.flags and "misses_points" not in completed.flags


def reconstruct_auto(world: np.ndarray, config, footprint=None):
    """``complete="auto"``: the scan's own model, completed only when it shows a hole.

    Parameters
    ----------
    world : (N, 3) float64
        The scan in the input's frame, Z-up (`pipeline.reconstruct` has checked it).
    config : ReconstructionConfig
    footprint : optional
        As `pipeline.reconstruct` takes it.

    Returns
    -------
    ReconstructionResult
        The model kept (`CompletionPolicy.choose`); ``completion`` says why it was completed or
        why not.
    """
    policy = config.completion_policy
    start = time.perf_counter()
    prepared, plain, plain_error = _first_pass(world, config, footprint)
    first = time.perf_counter() - start - (sum(prepared.timings.values()) if prepared is not None else 0.0)
    reason, predicted = _completion_reason(world, plain, footprint, config)
    if reason is None:
        return plain
    start = time.perf_counter()
    completed = _second_pass(world, plain, prepared, reason, predicted, footprint, config)
    second = time.perf_counter() - start
    if plain is None and completed is None:
        raise plain_error from None
    result = policy.choose(plain, completed, footprint_given=footprint is not None)
    # The seconds of the pass whose model was not kept (the scan's preparation, shared, is
    # counted once, in the kept model's stages).
    result.timings["other_pass"] = second if result is plain else first
    if plain is None and not result.watertight:
        raise plain_error  # the completion did not rescue a scan that failed on its own
    if result is plain and plain is not None:
        plain.completion = f"{reason}; {NOT_KEPT}"
    else:
        result.flags = [*policy.carried_flags(plain, result), *result.flags]
        result.completion_outside = plain.completion_outside if plain is not None else float("nan")
    return result


def _first_pass(world: np.ndarray, config, footprint):
    """The scan's prepared steps, its own model (None where it failed) and that failure."""
    prepared = None
    try:
        prepared = prepare(world, config)
        return prepared, reconstruct_prepared(prepared, config, footprint), None
    except ArrangementTooLarge:
        raise  # predicted points only add planes: the completed arrangement is larger still
    except (NotEnoughPlanesError, ReconstructionFailed) as error:
        return prepared, None, error


def _completion_reason(world: np.ndarray, plain, footprint, config):
    """Why the scan is to be completed (None: it is not), and the predictions to use where they
    are known already (None: the second pass asks the network)."""
    policy = config.completion_policy
    hole_only = footprint is not None and policy.footprint_hole_only
    reason = policy.reason(plain, config.quality.max_unobserved if hole_only else None)
    predicted = None
    if reason is None and footprint is None and policy.checks_extent(plain):
        # A footprint the caller gave is where the building ends, whatever a network sees.
        start = time.perf_counter()
        extending = _flag_if_the_completion_extends(world, plain, config)
        plain.timings["extent_check"] = time.perf_counter() - start
        if extending is not None:
            if policy.completes_extending(*extending, plain.polygons):
                reason, predicted = plain.completion, extending[0]
            else:
                plain.completion += "; not completed"
    if reason == _ROOF_FROM_SLOPED_TOPS:
        # The walls showed the roof: only a cut (the network's points well above it) overturns
        # it, and the predictions alone tell, before any second reconstruction.
        predicted = _predictions_if_cut(world, plain, config)
        if predicted is None:
            plain.completion = f"{reason}; the completion's points lie about that roof: not completed"
            reason = None
    return reason, predicted


def _second_pass(world: np.ndarray, plain, prepared, reason: str, predicted, footprint, config):
    """The completed model (None where no completion model is installed, or none helps), its
    selections limited to `CompletionPolicy.select_seconds`."""
    policy = config.completion_policy
    select = replace(config.select, time_limit=min(config.select.time_limit, policy.select_seconds))
    # The scan's own model showed a hole: its outline does not give the whole building, which
    # `predicted.roofless_walls` takes it to (measured with it on here: 3 of the 210 synthetic
    # scans worse by more than a point, none better; two were bands that took a wing's end or a
    # courtyard's walls).
    try:
        second = replace(config, complete=predicted is None, select=select, completion_model=policy.model_for(plain, config.completion_model),
                         predicted=replace(config.predicted, roofless_margin=None))
        given = check_predicted(predicted, world, second.predicted) if predicted is not None else np.zeros((0, 3))
        prepared = prepared if prepared is not None else prepare(world, second)
        timings = {}
        if predicted is None:
            start = time.perf_counter()
            given = complete_scan(world, prepared, second)
            timings["complete"] = time.perf_counter() - start
        completed = reconstruct_prepared(prepared, second, footprint, given, timings=timings)
    except (NotEnoughPlanesError, ReconstructionFailed, ModelFileError):
        return None
    completed.completion = reason
    return completed


def complete_scan(world: np.ndarray, prepared, config) -> np.ndarray:
    """The completion network's points for a scan ((M, 3), the input's frame): the airborne
    model for a scan whose planes hold hardly any wall (`CompletionPolicy.model_for_planes`),
    ``config.completion_draws`` draws."""
    model = config.completion_policy.model_for_planes(prepared.planes, len(prepared.points), config.completion_model)
    return predict_missing(world, model, seed=config.seed, draws=config.completion_draws)


def _predictions_if_cut(cloud, plain, config):
    """The completion's points (the cloud's frame) when they lie nearly all well above the roof
    the walls' sloped tops gave the first model (`PredictedConfig.cut_top_share`: the tops are a
    cut's edge); None when they do not, or no completion model is installed."""
    roof_points = plain.roof.roof_points
    try:
        predicted = predict_missing(cloud, config.completion_model, seed=config.seed)
    except ModelFileError:
        return None
    if roof_points is None or len(roof_points) == 0:
        return predicted
    rise = height_over_roof(plain.frame.to_local(predicted), roof_points)
    return predicted if config.predicted.marks_a_cut(rise) else None


def observed_sample(cloud, seed: int, size: int = 20000) -> np.ndarray:
    """The scanned points the policy measures models against: all of them, or ``size`` drawn at
    random (seeded) from a denser cloud."""
    observed = as_points(cloud, name="cloud")
    if len(observed) > size:
        observed = observed[np.random.default_rng(seed).choice(len(observed), size, replace=False)]
    return observed


def _flag_if_the_completion_extends(cloud, plain, config):
    """Flag ``plain`` ``"completion_extends"`` where the airborne completion model puts its
    points well beyond the model's footprint (`completion.policy.CompletionPolicy.checks_extent`); the
    model stays as it is. Returns those points ((M, 3), the cloud's frame) and which of them lie
    outside (`outside_mask`, (M,)) when flagged, else None; nothing happens without that model
    installed."""
    from .network import default_model_path

    policy = config.completion_policy
    path = default_model_path(policy.airborne_model)
    if not path.exists():
        return None
    predicted, outside = extent_points(observed_sample(cloud, config.seed), plain.polygons, str(path), config)
    share = _share(outside)
    plain.completion_outside = share
    if policy.extends(share):
        plain.flags.append("completion_extends")
        plain.completion = (f"the airborne completion model puts {share:.0%} of its points beyond the model's footprint: "
                            "a part may be missing")
        return predicted, outside
    return None


def extent_share(observed: np.ndarray, polygons: list, model, config) -> tuple[np.ndarray, float]:
    """A completion model's points for ``observed`` ((N, 3), the scanned points or the policy's
    sample of them, `observed_sample`) and the share of them off the scan and beyond the plan
    footprint of ``polygons`` (a model's, the same frame), courtyards open
    (`predictions_outside`). ``model``: a path or a loaded `network.CompletionModel`."""
    predicted, outside = extent_points(observed, polygons, model, config)
    return predicted, _share(outside)


def extent_points(observed: np.ndarray, polygons: list, model, config) -> tuple[np.ndarray, np.ndarray]:
    """`extent_share`'s points ((M, 3), the frame of ``observed``) and, point by point, whether
    each lies outside ((M,) bool, `outside_mask`): the extent check's own test."""
    # The spacing, and so the distance to the scanned surface, are those of the same sample.
    predicted = predict_missing(observed, model, seed=config.seed)
    if not len(predicted):
        return predicted, np.zeros(0, dtype=bool)
    return predicted, outside_mask(predicted, observed, open_plan(polygons), config.predicted.keep_out,
                                   config.completion_policy.outside_margin, seed=config.seed)
