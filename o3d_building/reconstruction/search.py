"""Widen and retry: the arrangement search that turns planes into a closed model.

Candidate faces are first cut from a restricted arrangement (each plane cut only near its own
support), which is small and fast to select from. When its selection gives no closed model, or
one that explains too little of the support or leaves a detected roof part out, the support
margin is widened and the selection made again, at last on PolyFit's full arrangement (every
plane cut by every other). Of the closed models found, the one that explains most support is
kept. All in the recentred local frame (metres).

Each wider arrangement's selection starts from the last selection made, carried onto its finer
faces (`candidates.refined_selection`): HiGHS holds that closed model as its incumbent from its
first node, so a solve stopped at its time limit returns at least as good a one. With it (and
HiGHS through highspy in place of scipy's), City3D's large block without its footprint: its
5198-face full arrangement gave no closed model in 2 s before; now one that explains 56% of the
support (36% on the restricted one; 53% from highspy unstarted), RMS 8.6 -> 5.0 m. Building3D #1:
9 -> 22 faces, RMS 2.96 -> 1.89 m. The other 92 real buildings and `benchmarks/reconstruction.py`'s
other 585 models: the same (`python benchmarks/speed_ab.py --base 9bb5166 --set building3d city3d
city3d_large`, `python benchmarks/solver_limits.py`). Without the start (measured at 08ba387,
which had a switch: `python benchmarks/rules.py --try no_warm_start:search.warm_start=False`), of
`rules.py`'s 499 cases one real model and one real crop of the tuning halves move, none held
out: Building3D #1's completion pass stops its full arrangement at the limit, started at the lower
objective, unstarted at the lower RMS.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ReconstructionFailed
from .candidates import ArrangementTooLarge, generate_candidates, refined_selection
from .energy import compute_energy
from .mesh import assemble_mesh
from .select import select_faces

__all__ = ["SearchConfig", "Selection", "search_arrangements"]


@dataclass(frozen=True)
class SearchConfig:
    """When the arrangement is widened, and how long each selection may take.

    Attributes
    ----------
    margin_spacings : float
        Support margin of the restricted arrangement, in point spacings (at least
        `CandidateConfig.margin`): inliers stop short of a face's true edge by about a
        normal-estimation neighbourhood. Eight: with four, 18 of 43 Building3D roofs needed a
        wider retry; eight gave the same models and RMS on City3D and Building3D and the same
        synthetic face counts, in 0.155 s median instead of 0.188 s (Building3D).
    widenings : tuple of float
        The factors of that margin tried in turn; the last one cuts every plane by every other
        (PolyFit's full arrangement).
    min_explained : float
        A closed model that explains less than this share of the (weighted) support is a
        sliver between near-coincident planes, not the building: the arrangement is widened.
    early_seconds : float
        Seconds a selection on a restricted arrangement may take before the next, wider one is
        tried: a restricted one that is hard to solve seldom holds the building (City3D #58
        spent 3.6 s proving a sliver optimal that explained 14% of the points). Not less: City3D's
        large block (with its footprint, 6400 variables) took 0.8-1.9 s to optimality, and at
        1 s its model hung on the machine's speed.
    improve_seconds : float
        Seconds the full arrangement may take once any closed model is in hand: it can only
        improve on it (Building3D #1 took 4.5 s to gain 2 cm of RMS). With no closed model the
        full arrangement is the search for the building itself and gets the caller's
        `SelectConfig.time_limit`. It had that after a sliver too (a closed model explaining
        under ``min_explained``): City3D's large block without its footprint spent 10.2 s of its
        14.2 s on a 5198-face full arrangement that found nothing closed, and now takes 5.9 s
        with the same model; on the 93 real buildings no full arrangement after a sliver took
        over 0.15 s, and `benchmarks/reconstruction.py` (586 models) and `rules.py`'s 406
        default cases give the same models either way. One second, not two, since the warm
        start (the module's docstring) holds the model in hand as HiGHS's incumbent: of `rules.py`'s
        499 cases none moved (`--try improve_1s:search.improve_seconds=1.0`,
        `benchmarks/results/rules_tried.md`); the large block without its footprint, whose two
        passes each stop a full arrangement at this limit, 7.4-7.9 s -> 5.5 s on one machine,
        the same model. At 0.5 s (4.8 s there) none of those 499 moved either, but of
        `benchmarks/reconstruction.py`'s 586 models one did (a 0.57 s solve cut short; `rules_tried.md`):
        not kept, a slower machine would cut more.
    dropped_roof : float or None
        A closed model that keeps no face of detected roof planes holding more than this share
        of the scanned points is not accepted at once: the arrangement is widened (such a part
        may need cuts the restricted arrangement lacks). With no allowance every dropped
        chimney-sized plane counts: 21 of 43 Building3D roofs went on to the full arrangement;
        at 0.02, 16; at 0.05, 12, with the same median RMS on the first half of City3D
        (0.155 m); at 0.1 that RMS rose to 0.167 m. None: the rule is off.
    """

    margin_spacings: float = 8.0
    widenings: tuple = (1.0, 2.0, 1e6)
    min_explained: float = 0.45
    early_seconds: float = 3.0
    improve_seconds: float = 1.0
    dropped_roof: float | None = 0.05

    def __post_init__(self):
        if not self.widenings or any(not (w > 0) for w in self.widenings):
            raise ValueError(f"widenings must be positive factors, not {self.widenings!r}")


@dataclass
class Selection:
    """One selection the search made: the arrangement, the faces kept and their mesh.

    Attributes
    ----------
    candidates : CandidateSet
    selected : (F,) bool
        Per candidate face.
    report : SolverReport
        ``attempts`` counts the arrangements the search tried.
    model : ModelMesh
    explained : float
        Share of the (weighted) support on the selected faces.
    dropped_roof : float
        Share of the scanned points on detected roof planes of which no face is kept.
    """

    candidates: object
    selected: np.ndarray
    report: object
    model: object
    explained: float
    dropped_roof: float = 0.0

    @property
    def closed(self) -> bool:
        return bool(self.model.watertight)


@dataclass
class _Search:
    """The state of one search: the best closed model so far and the last optimal arrangement."""

    planes: list
    points: np.ndarray
    n_scanned: int
    coverage_spacing: float
    weights: object
    config: object  # ReconstructionConfig: candidates, planes, select, search
    timings: dict
    best: Selection | None = None
    previous: object = None  # the last arrangement whose selection was solved to optimality
    samples: dict = field(default_factory=dict)  # each plane's energy samples, shared by the arrangements
    last: tuple | None = None  # (candidates, selected) of the last selection made: the next one's start

    @contextmanager
    def timed(self, stage: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[stage] = self.timings.get(stage, 0.0) + time.perf_counter() - start

    def arrangement(self, factor: float):
        normals = np.array([p.normal for p in self.planes])
        offsets = np.array([p.offset for p in self.planes])
        support = [self.points[p.inliers] for p in self.planes]
        box = np.stack([self.points.min(axis=0), self.points.max(axis=0)])
        margin = max(self.config.candidates.margin, self.config.search.margin_spacings * self.coverage_spacing)
        with self.timed("candidates"):
            return generate_candidates(normals, offsets, support, box, replace(self.config.candidates, margin=margin * factor))

    def select_config(self, final: bool):
        limits, select = self.config.search, self.config.select
        if not final:
            return replace(select, time_limit=min(select.time_limit, limits.early_seconds))
        if self.best is not None:
            return replace(select, time_limit=min(select.time_limit, limits.improve_seconds))
        return select

    def solve(self, candidates, final: bool) -> Selection | None:
        """The selection from ``candidates`` and its mesh; None where the solver could not settle
        it in time and a wider arrangement (or the closed model in hand) remains."""
        with self.timed("energy"):
            energy = compute_energy(candidates, self.points, [p.inliers for p in self.planes], self.coverage_spacing,
                                    self.config.planes.distance, self.weights, n_scanned=self.n_scanned, cache=self.samples)
        try:
            with self.timed("select"):
                start = None
                if self.last is not None:
                    start = refined_selection(*self.last, candidates)
                selected, report = select_faces(candidates, energy, self.weights, self.select_config(final), start)
        except ReconstructionFailed:
            if final and self.best is None:
                raise
            return None
        with self.timed("mesh"):
            model = assemble_mesh(candidates, selected)
            if not model.watertight and report.slivers_removed:
                # Without its slivers the selection meshed into no closed surface: keep them.
                selected, first = report.with_slivers
                report = replace(first, seconds=report.seconds)
                model = assemble_mesh(candidates, selected)
        self.previous = candidates if report.status == "optimal" else None
        self.last = (candidates, selected)
        explained = float(energy.support[selected].sum() / energy.n_points)
        dropped = self.dropped_roof_support(candidates, selected) if self.config.search.dropped_roof is not None else 0.0
        return Selection(candidates, selected, report, model, explained, dropped)

    def dropped_roof_support(self, candidates, selected: np.ndarray) -> float:
        """Share of the scanned points that are inliers of detected roof planes (not vertical) of
        which the selection keeps no face."""
        kept = {candidates.faces[f].plane for f in np.flatnonzero(selected)}
        dropped = sum(int(np.sum(p.inliers < self.n_scanned)) for k, p in enumerate(self.planes)
                      if p.kind == "detected" and abs(p.normal[2]) >= 0.1 and k not in kept)
        return dropped / max(self.n_scanned, 1)

    def accepts(self, tried: Selection) -> bool:
        """Whether a selection ends the search: closed, explaining enough, no roof part left out."""
        limits = self.config.search
        return (tried.closed and tried.explained >= limits.min_explained
                and (limits.dropped_roof is None or tried.dropped_roof <= limits.dropped_roof))

    def keep_if_best(self, tried: Selection) -> None:
        """Keep a closed model that explains more support than the best so far, or as much (to
        rounding: wider arrangements often keep the same faces) at a lower energy."""
        if not tried.closed:
            return
        best = self.best
        if best is None or (tried.explained > best.explained if abs(tried.explained - best.explained) > 1e-9
                            else tried.report.objective < best.report.objective):
            self.best = tried


def search_arrangements(planes: list, points: np.ndarray, n_scanned: int, coverage_spacing: float, weights, config,
                        timings: dict) -> Selection:
    """Select a closed model from ever wider arrangements of ``planes``.

    Parameters
    ----------
    planes : list[Plane]
        Detected, predicted and inferred planes (local frame).
    points : (N, 3) float64
        Their support: scanned points first (``n_scanned`` of them), then virtual ones.
    coverage_spacing : float
        Metres: the coverage rasters' cell.
    weights : EnergyConfig
    config : ReconstructionConfig
        Its ``candidates``, ``planes``, ``select`` and ``search``.
    timings : dict
        Seconds per stage, added to ("candidates", "energy", "select", "mesh").

    Returns
    -------
    Selection
        The first selection `_Search.accepts`, else the best closed one, else the last one made
        (open: the caller says so).

    Raises
    ------
    ArrangementTooLarge, ReconstructionFailed
        When no closed model was found before an arrangement grew too large or could not be
        solved.
    """
    search = _Search(planes, points, n_scanned, coverage_spacing, weights, config, timings)
    widenings = config.search.widenings
    last = None
    for attempt, factor in enumerate(widenings):
        final = attempt == len(widenings) - 1
        try:
            candidates = search.arrangement(factor)
        except ArrangementTooLarge:
            if search.best is None:
                raise  # a wider arrangement only grows
            return _tried(search.best, attempt)
        if _same_arrangement(candidates, search.previous):
            continue  # a wider margin admitted no new cut: the optimal selection would be the last one
        tried = search.solve(candidates, final)
        if tried is None:
            if final:
                return _tried(search.best, attempt)
            continue
        last = tried
        if search.accepts(tried):
            return _tried(tried, attempt)
        search.keep_if_best(tried)
    best = search.best
    if best is not None and (not last.closed or last.explained < best.explained):
        return _tried(best, attempt)
    return _tried(last, attempt)


def _tried(selection: Selection, attempt: int) -> Selection:
    selection.report.attempts = attempt + 1
    return selection


def _same_arrangement(candidates, previous) -> bool:
    """Whether two arrangements hold the same vertices and faces (a widened margin that added no cut)."""
    return (previous is not None and len(candidates.faces) == len(previous.faces)
            and len(candidates.segments) == len(previous.segments) and bool(np.array_equal(candidates.vertices, previous.vertices)))
