"""Stage 5, face selection: a binary labelling of candidate faces by a MILP (HiGHS, through highspy).

Variables: x_f (face kept, binary), y_e (segment used, binary: sum of its faces' x = 2 y_e, the
"0 or 2 faces per edge" rule that makes the result closed and manifold) and s_e (segment is a
sharp edge, continuous in [0, 1]). A kept segment is sharp unless its two faces lie on one
plane, so for every face f at a segment whose faces span two or more planes,
s_e >= x_f - (sum of x over the other faces of f's plane at e): a kept face whose plane-mate is
not kept makes the edge sharp. Since s_e has a positive cost, the optimum sets it to the max of
those, which at integer x is exactly "sharp", so it needs no integrality. PolyFit's rows,
s_e >= x_f + x_g - 1 for each pair of non-coplanar faces, describe the same integer models; in
the linear relaxation these rows are never weaker (the x at e sum to at most 2, so of two faces
f, g on different planes one has plane-mates whose x sum to at most 1 minus the other's x) and
where a segment is half used by two faces of different planes much stronger (0.5 against 0:
half of a sharp edge, where PolyFit's rows see none), which is what lets HiGHS prove large
arrangements optimal: on the 8 slowest selections of 60 real five-view crops, 0.06-1.8 s
against 1.4 s to over 20 s, the same optima where both finished.

HiGHS's time limit is checked between its own steps and can overrun; the solver therefore runs
in a worker thread that the caller waits on for the configured wall-clock limit plus a grace
period. The best incumbent HiGHS reports at its limit is used.

Slivers: a face of the model (the connected part of one plane that it keeps) far narrower or
smaller than a building's faces is a piece of the arrangement that the energy keeps by a hair,
where the neighbouring planes could close the model about as well (`SelectConfig.sliver_width`).
After an optimal selection that has one, the MILP is solved again without it, and that
selection is kept when it leaves few points unsupported and changes little of the model
(`SelectConfig.sliver_support`, ``sliver_change``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .candidates import CandidateSet
from .energy import EnergyConfig, FaceEnergy
from ..errors import ReconstructionFailed

__all__ = ["SelectConfig", "SolverReport", "select_faces", "build_problem", "model_faces", "sliver_faces"]


@dataclass(frozen=True)
class SelectConfig:
    """Parameters of the MILP.

    Attributes
    ----------
    time_limit : float
        Wall-clock limit of the solve (seconds); HiGHS gets it as its own limit too.
    grace : float
        Extra seconds allowed for HiGHS to notice its limit before we stop waiting.
    mip_gap : float
        Relative optimality gap at which HiGHS may stop.
    sliver_width, sliver_area : float or None, float
        A face of the model narrower than ``sliver_width`` metres (twice its area over its
        perimeter: a strip's width, a thin triangle's half height) or smaller than
        ``sliver_area`` square metres is a sliver (`sliver_faces`). None: slivers are kept.
        0.2 m and 1 m^2: with the paper's energy, 3 of the 200 whole synthetic models of
        `benchmarks/reconstruction.py` had one (0.19-0.33 m^2: a roof triangle of the
        complete L-2, a face of 0.2 m^2 in each U-5; the truth has none) and 18 of its 93 real
        airborne ones (2 to 43 cm wide, 0.06 to 2 m^2), pieces of roof or wall between planes
        that meet at a sharp angle.
    sliver_support : float
        After an optimal selection with slivers, the selection solved without them (within the
        time left of ``time_limit``) is kept when it is optimal and leaves at most
        ``sliver_support`` of the points (`energy.FaceEnergy.n_points`) without the support the
        first one's faces gave them. Chosen on the first halves of the real sets (City3D,
        Building3D: 46 buildings): where the neighbours close the model as well, leaving the
        slivers out left at most 0.1% of the points (City3D 12, 30, Building3D 10007, 10022 a
        face fewer, 10004 as many faces, volume within 0.1%, the same RMS); where a sliver
        explains its points, 0.46-0.78% of them. On the second halves it refused Building3D
        10060's (0.8% of the points; without the rule its RMS went 0.087 -> 0.100 m). Switched
        off (1.0): 22 of `benchmarks/rules.py`'s 499 default models move, 3 worse, none better
        (`--try sliver_support:select.sliver_support=1.0`, `benchmarks/results/rules_tried.md`).
        A bound on the objective's rise (0.5% of its magnitude) was here too: switched off
        (`python benchmarks/rules.py --try sliver_cost:select.sliver_cost=1e9` at 6a9dfac,
        `benchmarks/results/rules_removed.md`), none of those 499 models moved, and it went.
    sliver_change : float
        ... and when it differs from the first in at most this share of the first one's face
        area (candidate faces in one and not the other): leaving a sliver out is a local edit,
        not a new model. 0.05: the removals kept above changed 0.02% to 3% of the area; on the
        five-view real crops of `benchmarks/incomplete.py`, without this rule, the full
        arrangement of Building3D 10016's view 1 changed 50% (volume -11%, from 4% over the
        whole scan's to 7% under), 10005's view 1 17%.
    """

    time_limit: float = 10.0
    grace: float = 2.0
    mip_gap: float = 1e-4
    sliver_width: float | None = 0.2
    sliver_area: float = 1.0
    sliver_support: float = 0.002
    sliver_change: float = 0.05


@dataclass
class SolverReport:
    """What the solver said.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"time_limit"`` (best incumbent used), ``"infeasible"`` or ``"error"``.
    objective : float
    gap : float or None
        Relative MIP gap at stop when HiGHS reports it.
    seconds : float
        Wall-clock time of the solve.
    n_variables, n_constraints : int
    attempts : int
        Candidate sets tried (the arrangement is widened when no closed model is found).
    slivers_removed : int
        Sliver faces of the first optimal selection that the one kept leaves out
        (`SelectConfig.sliver_width`); ``objective`` is then the kept selection's.
    with_slivers : tuple or None
        Where ``slivers_removed``: the first optimal selection, (F,) bool, and its report, for a
        caller whose mesh of the kept selection is not closed (the MILP rules out open edges,
        not a vertex where two parts of the surface touch).
    """

    status: str
    objective: float
    gap: float | None
    seconds: float
    n_variables: int
    n_constraints: int
    attempts: int = 1
    slivers_removed: int = 0
    with_slivers: tuple | None = field(default=None, repr=False, compare=False)


def build_problem(candidates: CandidateSet, energy: FaceEnergy, weights: EnergyConfig):
    """Objective, integrality, bounds and constraint matrix of the selection MILP.

    Returns
    -------
    c : (n,) float64
    integrality : (n,) int
    lower, upper : (n,) float64
    matrix : scipy.sparse.csr_matrix (m, n)
    row_lower, row_upper : (m,) float64
    n_faces : int
    """
    from scipy.sparse import coo_matrix

    n_faces = len(candidates.faces)
    plane_of = np.array([f.plane for f in candidates.faces], dtype=np.int64)
    sizes = np.diff(candidates.segment_face_start)
    flat = candidates.segment_face_ids
    seg_start = candidates.segment_face_start[:-1]
    multi = np.flatnonzero(sizes >= 2)
    n_multi = len(multi)
    counts = sizes[multi]
    entries = np.repeat(seg_start[multi], counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    entry_segment = np.repeat(np.arange(n_multi), counts)
    entry_face = flat[entries]
    # The faces of one plane at one segment are plane-mates; a segment whose faces span two or
    # more planes gets a sharp indicator, and each of its faces one row.
    n_planes = int(plane_of.max()) + 1 if n_faces else 1
    groups, group, group_size = np.unique(entry_segment * n_planes + plane_of[entry_face], return_inverse=True,
                                          return_counts=True)
    group = group.reshape(-1)
    planes_at = np.bincount(groups // n_planes, minlength=n_multi)
    owners = np.flatnonzero(planes_at >= 2)
    n_sharp = len(owners)
    sharp_var = np.full(n_multi, -1)
    sharp_var[owners] = np.arange(n_sharp)
    sharp_entries = np.flatnonzero(planes_at[entry_segment] >= 2)
    n_sharp_rows = len(sharp_entries)
    row_of = np.full(len(entry_face), -1)
    row_of[sharp_entries] = np.arange(n_sharp_rows)
    # Each row's plane-mates, by group size (two faces a plane at most, in practice): the entries
    # sorted by group, each group's members one run.
    by_group = np.argsort(group, kind="stable")
    first = np.cumsum(group_size) - group_size
    sharp_group = planes_at[groups // n_planes] >= 2
    mate_row, mate_face = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for m in np.unique(group_size[sharp_group & (group_size >= 2)]).tolist():
        members = by_group[first[sharp_group & (group_size == m)][:, None] + np.arange(m)]
        own, mate = np.nonzero(~np.eye(m, dtype=bool))
        mate_row.append(row_of[members[:, own]].reshape(-1))
        mate_face.append(entry_face[members[:, mate]].reshape(-1))
    mate_row, mate_face = np.concatenate(mate_row), np.concatenate(mate_face)
    n_vars = n_faces + n_multi + n_sharp

    c = np.zeros(n_vars)
    c[:n_faces] = (
        -weights.fitting * energy.support / energy.n_points
        + weights.coverage * (energy.area - energy.covered) / energy.box_area
        + weights.geometry * energy.area * energy.geometry / energy.box_area
    )
    c[n_faces + n_multi:] = weights.complexity / max(n_multi, 1)

    # Rows: sum of a multi segment's faces - 2 y_e = 0, one a segment; then
    # s_e - x_f + (x of f's plane-mates at e) >= 0, one a face at a segment that can be sharp.
    sharp_rows = n_multi + np.arange(n_sharp_rows)
    rows = np.concatenate([entry_segment, np.arange(n_multi), sharp_rows, sharp_rows, n_multi + mate_row])
    cols = np.concatenate([entry_face, n_faces + np.arange(n_multi), n_faces + n_multi + sharp_var[entry_segment[sharp_entries]],
                           entry_face[sharp_entries], mate_face])
    vals = np.concatenate([np.ones(len(entries)), np.full(n_multi, -2.0), np.ones(n_sharp_rows), -np.ones(n_sharp_rows),
                           np.ones(len(mate_row))])
    matrix = coo_matrix((vals, (rows, cols)), shape=(n_multi + n_sharp_rows, n_vars)).tocsr()
    integrality = np.zeros(n_vars, dtype=int)
    integrality[: n_faces + n_multi] = 1
    lower = np.zeros(n_vars)
    upper = np.ones(n_vars)
    upper[:n_faces] = _closable(flat, np.repeat(np.arange(len(sizes)), sizes), n_faces)
    row_lo = np.zeros(n_multi + n_sharp_rows)
    row_hi = np.concatenate([np.zeros(n_multi), np.full(n_sharp_rows, np.inf)])
    return c, integrality, lower, upper, matrix, row_lo, row_hi, n_faces


def _closable(flat: np.ndarray, segment_of: np.ndarray, n_faces: int) -> np.ndarray:
    """Faces that may be in a closed model: 1.0, the others 0.0.

    A face with an edge that no other face meets can never be kept (the edge would be open),
    and once it is out, a neighbour may be left alone on one of its edges: the rule is applied
    until nothing changes. ``flat`` lists the faces of every segment one after another,
    ``segment_of`` the segment of each entry.
    """
    alive = np.ones(n_faces, dtype=bool)
    n_segments = int(segment_of.max()) + 1 if len(segment_of) else 0
    while True:
        live_entry = alive[flat]
        count = np.bincount(segment_of, weights=live_entry, minlength=n_segments)
        lonely = flat[live_entry & (count[segment_of] == 1)]
        if not len(lonely):
            return alive.astype(np.float64)
        alive[lonely] = False


def model_faces(candidates: CandidateSet, selected: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The faces of a closed selection as the model has them: each connected part of one plane.

    Parameters
    ----------
    candidates : CandidateSet
    selected : (F,) bool
        A closed selection (every segment used by 0 or 2 of its faces).

    Returns
    -------
    part : (F,) int64
        The model face each candidate face belongs to (ids 0..P-1; unselected faces get ids too,
        one each, unused).
    area, perimeter : (P,) float64
        Each model face's area (square metres) and the length of its edges with faces of other
        planes (metres, holes' edges included).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n_faces = len(candidates.faces)
    plane = np.array([f.plane for f in candidates.faces], dtype=np.int64)
    area = np.array([f.area for f in candidates.faces])
    sizes = np.diff(candidates.segment_face_start)
    segment_of = np.repeat(np.arange(len(sizes)), sizes)
    entry_face = candidates.segment_face_ids
    live = selected[entry_face]
    used = np.bincount(segment_of[live], minlength=len(sizes)) == 2
    # A used segment's two selected faces, one row a segment (the entries run segment by segment).
    in_use = live & used[segment_of]
    pairs = entry_face[in_use].reshape(-1, 2)
    segments = segment_of[in_use][::2]
    same = plane[pairs[:, 0]] == plane[pairs[:, 1]]
    graph = coo_matrix((np.ones(int(same.sum())), (pairs[same, 0], pairs[same, 1])), shape=(n_faces, n_faces))
    n_parts, part = connected_components(graph, directed=False)
    ends = candidates.vertices[candidates.segments[segments[~same]]]
    length = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1)
    perimeter = (np.bincount(part[pairs[~same, 0]], weights=length, minlength=n_parts)
                 + np.bincount(part[pairs[~same, 1]], weights=length, minlength=n_parts))
    return part, np.bincount(part, weights=np.where(selected, area, 0.0), minlength=n_parts), perimeter


def sliver_faces(candidates: CandidateSet, selected: np.ndarray, config: SelectConfig = SelectConfig()) -> np.ndarray:
    """(F,) bool: the selected candidate faces that make up a sliver of the model, a model face
    (`model_faces`) narrower than ``config.sliver_width`` (twice its area over its perimeter)
    or smaller than ``config.sliver_area``. All False when ``sliver_width`` is None."""
    if config.sliver_width is None or not selected.any():
        return np.zeros(len(selected), dtype=bool)
    part, area, perimeter = model_faces(candidates, selected)
    width = 2.0 * area / np.maximum(perimeter, 1e-12)
    thin = (width < config.sliver_width) | (area < config.sliver_area)
    return selected & thin[part]


@dataclass
class MilpOutcome:
    """What one HiGHS run returned.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"time_limit"``, ``"infeasible"`` or ``"error"`` (any other stop).
    x : (n,) float64 or None
        The best solution found; None where HiGHS holds no feasible one.
    objective : float
    gap : float or None
        Relative MIP gap at stop.
    nodes : int
        Branch-and-bound nodes.
    message : str
        HiGHS's own word for its model status.
    """

    status: str
    x: np.ndarray | None
    objective: float
    gap: float | None
    nodes: int
    message: str


def select_faces(
    candidates: CandidateSet,
    energy: FaceEnergy,
    weights: EnergyConfig = EnergyConfig(),
    config: SelectConfig = SelectConfig(),
    start: np.ndarray | None = None,
):
    """Solve the selection MILP, then again without the first selection's slivers when they
    cost few points their support (`SelectConfig.sliver_support`).

    Parameters
    ----------
    start : (F,) bool, optional
        A selection to start from (a closed one of a coarser arrangement, mapped onto this one:
        `candidates.refined_selection`): HiGHS keeps it as its first incumbent when it is
        feasible, so a solve stopped at its time limit returns at least as good a selection.

    Returns
    -------
    selected : (F,) bool
        Faces kept.
    report : SolverReport

    Raises
    ------
    ReconstructionFailed
        When the solver finds no feasible non-empty selection within the limit.
    """
    problem = build_problem(candidates, energy, weights)
    c, n_faces = problem[0], problem[-1]
    x0 = None if start is None else full_solution(problem, start)
    result, seconds = _solve(problem, config, config.time_limit, start=x0)
    if result.x is None:
        raise ReconstructionFailed(f"the MILP found no feasible selection ({result.status}: {result.message})")
    report = SolverReport(result.status, result.objective, result.gap, seconds, len(c), problem[4].shape[0])
    selected = result.x[:n_faces] > 0.5
    if result.status == "optimal":
        selected, report = _without_slivers(problem, candidates, energy, selected, report, config)
    return selected, report


def full_solution(problem: tuple, selected: np.ndarray) -> np.ndarray:
    """(n,) float64: every variable of `build_problem`'s MILP at the face selection
    ``selected`` (F,) bool: y_e the half count of a segment's kept faces, s_e the least that
    its rows allow. Infeasible (a segment with one or three kept faces) where ``selected`` is
    not closed; HiGHS then ignores it as a start."""
    c, _, _, upper, matrix, _, row_hi, n_faces = problem
    x = np.zeros(len(c))
    x[:n_faces] = selected & (upper[:n_faces] > 0.5)
    n_multi = int(np.sum(row_hi == 0))  # the segment rows come first, equalities
    x[n_faces:n_faces + n_multi] = (matrix[:n_multi, :n_faces] @ x[:n_faces]) / 2.0
    # A sharp row reads s_e - x_f + mates >= 0: s_e is the largest x_f - mates of its rows.
    sharp_rows = matrix[n_multi:]
    slack = sharp_rows[:, :n_faces + n_multi] @ x[:n_faces + n_multi]
    owner = sharp_rows[:, n_faces + n_multi:].tocoo()
    s = np.zeros(len(c) - n_faces - n_multi)
    np.maximum.at(s, owner.col, -slack[owner.row])
    x[n_faces + n_multi:] = s
    return x


def solve_milp(problem: tuple, time_limit: float, mip_gap: float, upper: np.ndarray | None = None,
               start: np.ndarray | None = None) -> MilpOutcome:
    """HiGHS (through highspy, its own binding) on `build_problem`'s tuple, ``upper`` replacing
    its upper bounds and ``start`` (all variables, `full_solution`) its first incumbent."""
    try:
        import highspy
    except ImportError as error:  # a runtime requirement (setup.cfg); a lean install may lack it
        raise ImportError("the face selection needs highspy, HiGHS's own binding: pip install highspy") from error

    c, integrality, lower, default_upper, matrix, row_lo, row_hi, _ = problem
    upper = default_upper if upper is None else upper
    columns = matrix.tocsc()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = len(c), matrix.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, lower, upper
    lp.row_lower_, lp.row_upper_ = row_lo, row_hi
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = columns.indptr, columns.indices, columns.data
    lp.integrality_ = [highspy.HighsVarType.kInteger if k else highspy.HighsVarType.kContinuous for k in integrality]
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("time_limit", float(time_limit))
    highs.setOptionValue("mip_rel_gap", float(mip_gap))
    highs.passModel(lp)
    if start is not None:
        solution = highspy.HighsSolution()
        solution.col_value = start.tolist()
        solution.value_valid = True
        highs.setSolution(solution)
    highs.run()
    model_status = highs.getModelStatus()
    info = highs.getInfo()
    kinds = {highspy.HighsModelStatus.kOptimal: "optimal", highspy.HighsModelStatus.kTimeLimit: "time_limit",
             highspy.HighsModelStatus.kInfeasible: "infeasible"}
    feasible = info.primal_solution_status == 2  # HiGHS's kSolutionStatusFeasible
    x = np.asarray(highs.getSolution().col_value, dtype=np.float64) if feasible else None
    gap = float(info.mip_gap) if feasible and np.isfinite(info.mip_gap) else None
    return MilpOutcome(kinds.get(model_status, "error"), x, float(info.objective_function_value) if feasible else float("nan"),
                       gap, int(info.mip_node_count), highs.modelStatusToString(model_status))


def _solve(problem: tuple, config: SelectConfig, time_limit: float, upper: np.ndarray | None = None,
           start: np.ndarray | None = None):
    """`solve_milp` in a worker thread waited on for ``time_limit + config.grace`` seconds:
    (its outcome, seconds)."""
    outcome: dict = {}

    def solve():
        try:
            outcome["result"] = solve_milp(problem, time_limit, config.mip_gap, upper, start)
        except Exception as exc:  # surfaced below as a typed error
            outcome["error"] = exc

    start_time = time.perf_counter()
    worker = threading.Thread(target=solve, daemon=True)
    worker.start()
    worker.join(time_limit + config.grace)
    seconds = time.perf_counter() - start_time
    if worker.is_alive():
        raise ReconstructionFailed(
            f"the face-selection MILP ({len(problem[0])} variables) did not return within "
            f"{time_limit + config.grace:.1f} s; raise SelectConfig.time_limit or reduce candidates"
        )
    if "error" in outcome:
        raise ReconstructionFailed(f"the MILP solver failed: {outcome['error']}") from outcome["error"]
    return outcome["result"], seconds


def _without_slivers(problem: tuple, candidates: CandidateSet, energy: FaceEnergy, selected: np.ndarray,
                     report: SolverReport, config: SelectConfig) -> tuple[np.ndarray, SolverReport]:
    """The optimal ``selected`` (its `report`), or the optimal selection without its slivers
    (`sliver_faces`) where that leaves at most ``config.sliver_support`` of the points
    unsupported, changes at most ``config.sliver_change`` of the face area, and is found within
    the time left of ``config.time_limit``. The report counts both solves' seconds."""

    sliver = sliver_faces(candidates, selected, config)
    left = config.time_limit - report.seconds
    if not sliver.any() or left <= 0:
        return selected, report
    n_faces = problem[-1]
    upper = problem[3].copy()
    upper[:n_faces][sliver] = 0.0
    try:
        result, seconds = _solve(problem, config, left, upper)
    except ReconstructionFailed:
        return selected, replace(report, seconds=report.seconds + left + config.grace)
    first = report
    report = replace(report, seconds=report.seconds + seconds)
    if result.status != "optimal" or result.x is None:
        return selected, report
    without = result.x[:n_faces] > 0.5
    if ((energy.support[selected].sum() - energy.support[without].sum()) > config.sliver_support * energy.n_points
            or energy.area[without ^ selected].sum() > config.sliver_change * energy.area[selected].sum()):
        return selected, report
    part = model_faces(candidates, selected)[0]
    return without, replace(report, objective=result.objective, slivers_removed=len(np.unique(part[sliver])),
                            with_slivers=(selected, first))
