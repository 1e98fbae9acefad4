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

HiGHS gets the problem merged (`build_problem`): faces no closed model can keep have no
variable, and faces joined by a segment that only two live faces meet share one; and it solves the
linear relaxation first, which is integral for about half of the selections and then the MILP's
optimum, before any branch and bound (`solve_milp`).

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
from typing import NamedTuple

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


class SelectionMilp(NamedTuple):
    """The selection MILP (`build_problem`), in HiGHS's terms: minimise c.x, integral where
    ``integrality``, within ``lower``/``upper``, ``row_lower <= matrix @ x <= row_upper``.

    Variables: one x per face variable (``face_var``), then y per segment row, then s per
    segment that can be sharp. ``face_var`` (F,) int64 is each candidate face's variable, -1 for
    a face that no closed model can keep (merged problems leave those out).
    """

    c: np.ndarray
    integrality: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    matrix: object  # scipy.sparse.csr_matrix (m, n)
    row_lower: np.ndarray
    row_upper: np.ndarray
    face_var: np.ndarray

    @property
    def n_face_vars(self) -> int:
        return int(self.face_var.max(initial=-1)) + 1

    @property
    def n_segment_rows(self) -> int:
        return int(np.sum(self.row_upper == 0))  # the segment rows come first, equalities

    def selection(self, x: np.ndarray) -> np.ndarray:
        """(F,) bool: the faces a solution ``x`` keeps."""
        kept = np.zeros(len(self.face_var), dtype=bool)
        valid = self.face_var >= 0
        kept[valid] = x[self.face_var[valid]] > 0.5
        return kept


def build_problem(candidates: CandidateSet, energy: FaceEnergy, weights: EnergyConfig, merged: bool = True) -> SelectionMilp:
    """The selection MILP of the module docstring.

    With ``merged``, the same problem in fewer variables: a face that no closed model can keep
    (`_closable`) has none, and faces joined by a segment that only two such faces meet (they
    are kept together: 0 or 2 per segment) share one, which carries the cost of their sharp
    edge where they lie on two planes; that segment needs no row. Every closed selection has the
    objective it has in the full problem, and its linear relaxation is tighter (the faces of a
    two-face segment cannot take different fractions), so that `solve_milp` finds it integral
    more often. Merged, with the relaxation first, the select stage's median over the real
    buildings: Building3D 25.5 ms at f4869fe (scipy's HiGHS, the full problem) -> 11.1 ms, City3D
    20.3 -> 9.6 ms (`benchmarks/results/speed_ab.md`); of `benchmarks/reconstruction.py`'s 586
    models one moved, Building3D #1, whose full arrangement stops at its time limit.
    ``merged=False``: the full problem, as the module docstring writes it.
    """
    from scipy.sparse import coo_matrix

    n_faces = len(candidates.faces)
    plane_of = np.array([f.plane for f in candidates.faces], dtype=np.int64)
    sizes = np.diff(candidates.segment_face_start)
    segment_of = np.repeat(np.arange(len(sizes)), sizes)
    flat = candidates.segment_face_ids
    closable = _closable(flat, segment_of, n_faces) > 0.5
    n_multi = int(np.sum(sizes >= 2))  # the complexity term's normaliser, merged or not
    complexity = weights.complexity / max(n_multi, 1)
    c_face = (-weights.fitting * energy.support / energy.n_points
              + weights.coverage * (energy.area - energy.covered) / energy.box_area
              + weights.geometry * energy.area * energy.geometry / energy.box_area)
    if merged:
        live = closable[flat]
        count = np.bincount(segment_of[live], minlength=len(sizes))
        face_var, fold = _merged_faces(flat, segment_of, live, count, plane_of, closable)
        in_row = live & (count[segment_of] >= 3)
        n_vars = int(face_var.max(initial=-1)) + 1
        c_var = (np.bincount(face_var[closable], weights=c_face[closable], minlength=n_vars)
                 + complexity * np.bincount(fold, minlength=n_vars))
        upper_var = np.ones(n_vars)
    else:
        face_var, in_row = np.arange(n_faces), sizes[segment_of] >= 2
        n_vars, c_var, upper_var = n_faces, c_face, closable.astype(np.float64)
    n_rows, n_sharp, n_sharp_rows, row_ids, col_ids, values = _segment_rows(segment_of, flat, in_row, plane_of, face_var)
    n_all = n_vars + n_rows + n_sharp
    c = np.concatenate([c_var, np.zeros(n_rows), np.full(n_sharp, complexity)])
    matrix = coo_matrix((values, (row_ids, col_ids)), shape=(n_rows + n_sharp_rows, n_all)).tocsr()
    matrix.eliminate_zeros()
    integrality = np.zeros(n_all, dtype=int)
    integrality[: n_vars + n_rows] = 1
    upper = np.ones(n_all)
    upper[:n_vars] = upper_var
    return SelectionMilp(c, integrality, np.zeros(n_all), upper, matrix, np.zeros(n_rows + n_sharp_rows),
                         np.concatenate([np.zeros(n_rows), np.full(n_sharp_rows, np.inf)]), face_var)


def _merged_faces(flat, segment_of, live, count, plane_of, closable):
    """Each face's variable in the merged problem (-1: not closable), faces that a segment of
    two live faces joins sharing one; and, per such segment whose two faces lie on two planes,
    the variable that pays for its sharp edge."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n_faces = len(closable)
    pairs = flat[live & (count[segment_of] == 2)].reshape(-1, 2)  # entries run segment by segment
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n_faces, n_faces))
    label = connected_components(graph, directed=False)[1]
    _, var = np.unique(label[closable], return_inverse=True)
    face_var = np.full(n_faces, -1, dtype=np.int64)
    face_var[closable] = var.reshape(-1)
    return face_var, face_var[pairs[plane_of[pairs[:, 0]] != plane_of[pairs[:, 1]], 0]]


def _segment_rows(segment_of, flat, in_row, plane_of, face_var):
    """The rows of the segments whose entries ``in_row`` marks (its faces, as variables
    ``face_var``): sum of x - 2 y_e = 0; and, where the segment's faces (all of them) span two
    or more planes, s_e - x_f + (x of f's plane-mates at e) >= 0 for each face of the row.
    Returns (rows, sharp variables, sharp rows, row ids, column ids, values), the columns
    counted after the face variables."""
    n_vars = int(face_var.max(initial=-1)) + 1
    n_planes = int(plane_of.max(initial=0)) + 1
    planes_at = np.bincount(np.unique(segment_of * n_planes + plane_of[flat]) // n_planes, minlength=int(segment_of.max(initial=-1)) + 1)
    used = np.unique(segment_of[in_row])
    row_of_segment = np.full(len(planes_at), -1)
    row_of_segment[used] = np.arange(len(used))
    entry_row = row_of_segment[segment_of[in_row]]
    entry_face = flat[in_row]
    n_rows = len(used)
    owners = np.flatnonzero(planes_at[used] >= 2)
    sharp_var = np.full(n_rows, -1)
    sharp_var[owners] = np.arange(len(owners))
    sharp_entries = np.flatnonzero(planes_at[used][entry_row] >= 2)
    n_sharp_rows = len(sharp_entries)
    row_of = np.full(len(entry_face), -1)
    row_of[sharp_entries] = np.arange(n_sharp_rows)
    # Each entry's plane-mates: the other entries of its (row, plane) group.
    _, group = np.unique(entry_row * n_planes + plane_of[entry_face], return_inverse=True)
    group = group.reshape(-1)
    mate_a, mate_b = _same_group_pairs(group)
    keep = row_of[mate_a] >= 0
    mate_row, mate_face = row_of[mate_a[keep]], entry_face[mate_b[keep]]
    sharp_rows = n_rows + np.arange(n_sharp_rows)
    rows = np.concatenate([entry_row, np.arange(n_rows), sharp_rows, sharp_rows, n_rows + mate_row])
    cols = np.concatenate([face_var[entry_face], n_vars + np.arange(n_rows), n_vars + n_rows + sharp_var[entry_row[sharp_entries]],
                           face_var[entry_face[sharp_entries]], face_var[mate_face]])
    vals = np.concatenate([np.ones(len(entry_face)), np.full(n_rows, -2.0), np.ones(n_sharp_rows), -np.ones(n_sharp_rows),
                           np.ones(len(mate_row))])
    return n_rows, len(owners), n_sharp_rows, rows, cols, vals


def _same_group_pairs(group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair (a, b), a != b, of entries in one group (``group`` (K,) labels)."""
    order = np.argsort(group, kind="stable")
    size = np.bincount(group)
    first = np.cumsum(size) - size
    per = size[group[order]]  # partners of each entry, itself included
    a = np.repeat(order, per)
    b = order[np.repeat(first[group[order]], per) + np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)]
    return a[a != b], b[a != b]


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
    x0 = None if start is None else full_solution(problem, start)
    result, seconds = _solve(problem, config, config.time_limit, start=x0)
    if result.x is None:
        raise ReconstructionFailed(f"the MILP found no feasible selection ({result.status}: {result.message})")
    report = SolverReport(result.status, result.objective, result.gap, seconds, len(problem.c), problem.matrix.shape[0])
    selected = problem.selection(result.x)
    if result.status == "optimal":
        selected, report = _without_slivers(problem, candidates, energy, selected, report, config)
    return selected, report


def full_solution(problem: SelectionMilp, selected: np.ndarray) -> np.ndarray | None:
    """(n,) float64: every variable of `build_problem`'s MILP at the face selection
    ``selected`` (F,) bool (faces no closed model can keep left out): y_e the half count of a
    segment's kept faces, s_e the least that its rows allow. Infeasible (a segment with one or
    three kept faces) where ``selected`` is not closed, and HiGHS then ignores it as a start;
    None where faces that share a variable disagree (no closed selection does that)."""
    n_vars, n_rows = problem.n_face_vars, problem.n_segment_rows
    valid = problem.face_var >= 0
    valid[valid] = problem.upper[problem.face_var[valid]] > 0.5
    kept = np.bincount(problem.face_var[valid], weights=selected[valid], minlength=n_vars)
    if np.any((kept > 0) & (kept < np.bincount(problem.face_var[valid], minlength=n_vars))):
        return None
    x = np.zeros(len(problem.c))
    x[:n_vars] = kept > 0
    matrix = problem.matrix
    x[n_vars:n_vars + n_rows] = (matrix[:n_rows, :n_vars] @ x[:n_vars]) / 2.0
    # A sharp row reads s_e - x_f + mates >= 0: s_e is the largest x_f - mates of its rows.
    sharp_rows = matrix[n_rows:]
    slack = sharp_rows[:, :n_vars + n_rows] @ x[:n_vars + n_rows]
    owner = sharp_rows[:, n_vars + n_rows:].tocoo()
    s = np.zeros(len(problem.c) - n_vars - n_rows)
    np.maximum.at(s, owner.col, -slack[owner.row])
    x[n_vars + n_rows:] = s
    return x


def solve_milp(problem: SelectionMilp, time_limit: float, mip_gap: float, upper: np.ndarray | None = None,
               start: np.ndarray | None = None, options: dict | None = None) -> MilpOutcome:
    """HiGHS (through highspy, its own binding) on `build_problem`'s MILP, ``upper`` replacing
    its upper bounds and ``start`` (all variables, `full_solution`) its first incumbent;
    ``options``: HiGHS options for the branch and bound, over its defaults.

    The linear relaxation is solved first: where its optimum is integral it is the MILP's, and
    HiGHS's branch and bound (presolve, cuts, heuristics: ten times the relaxation's time on
    these problems) is not needed. The branch and bound keeps HiGHS's defaults. On the real
    buildings' 103 fractional selections, its feasibility-jump heuristic off takes a solve's
    median time to 0.80 of the defaults', presolve off to 0.77, both to 0.53; but without the
    heuristic the solves stopped at their limit keep worse incumbents (or none), and without
    presolve one selection in a hundred changes for another of the same objective
    (`benchmarks/results/solver_options.md`)."""
    try:
        import highspy
    except ImportError as error:  # a runtime requirement (setup.cfg); a lean install may lack it
        raise ImportError("the face selection needs highspy, HiGHS's own binding: pip install highspy") from error

    if not len(problem.c):  # no face that a closed model could keep: the empty selection
        return MilpOutcome("optimal", np.zeros(0), 0.0, 0.0, 0, "no variables")
    began = time.perf_counter()
    highs = _relaxation(highspy, problem, problem.upper if upper is None else upper, time_limit)
    highs.run()
    integer = np.flatnonzero(problem.integrality)
    if highs.getModelStatus() == highspy.HighsModelStatus.kOptimal:
        x = np.asarray(highs.getSolution().col_value, dtype=np.float64)
        if np.all(np.abs(x[integer] - np.round(x[integer])) <= 1e-9):
            x[integer] = np.round(x[integer])
            return MilpOutcome("optimal", x, float(problem.c @ x), 0.0, 0, "integral linear relaxation")
    highs.changeColsIntegrality(len(integer), integer, np.full(len(integer), highspy.HighsVarType.kInteger))
    highs.setOptionValue("time_limit", max(float(time_limit) - (time.perf_counter() - began), 1e-3))
    highs.setOptionValue("mip_rel_gap", float(mip_gap))
    for name, value in (options or {}).items():
        if highs.setOptionValue(name, value) != highspy.HighsStatus.kOk:
            raise ValueError(f"HiGHS refuses the option {name}={value!r}")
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


def _relaxation(highspy, problem: SelectionMilp, upper: np.ndarray, time_limit: float):
    """A HiGHS instance holding the linear relaxation of ``problem`` with ``upper`` bounds."""
    columns = problem.matrix.tocsc()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = len(problem.c), problem.matrix.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = problem.c, problem.lower, upper
    lp.row_lower_, lp.row_upper_ = problem.row_lower, problem.row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = columns.indptr, columns.indices, columns.data
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("time_limit", float(time_limit))
    highs.passModel(lp)
    return highs


def _solve(problem: SelectionMilp, config: SelectConfig, time_limit: float, upper: np.ndarray | None = None,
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


def _without_slivers(problem: SelectionMilp, candidates: CandidateSet, energy: FaceEnergy, selected: np.ndarray,
                     report: SolverReport, config: SelectConfig) -> tuple[np.ndarray, SolverReport]:
    """The optimal ``selected`` (its `report`), or the optimal selection without its slivers
    (`sliver_faces`) where that leaves at most ``config.sliver_support`` of the points
    unsupported, changes at most ``config.sliver_change`` of the face area, and is found within
    the time left of ``config.time_limit``. The report counts both solves' seconds."""

    sliver = sliver_faces(candidates, selected, config)
    left = config.time_limit - report.seconds
    if not sliver.any() or left <= 0:
        return selected, report
    upper = problem.upper.copy()
    upper[problem.face_var[sliver & (problem.face_var >= 0)]] = 0.0
    try:
        result, seconds = _solve(problem, config, left, upper)
    except ReconstructionFailed:
        return selected, replace(report, seconds=report.seconds + left + config.grace)
    first = report
    report = replace(report, seconds=report.seconds + seconds)
    if result.status != "optimal" or result.x is None:
        return selected, report
    without = problem.selection(result.x)
    if ((energy.support[selected].sum() - energy.support[without].sum()) > config.sliver_support * energy.n_points
            or energy.area[without ^ selected].sum() > config.sliver_change * energy.area[selected].sum()):
        return selected, report
    part = model_faces(candidates, selected)[0]
    return without, replace(report, objective=result.objective, slivers_removed=len(np.unique(part[sliver])),
                            with_slivers=(selected, first))
