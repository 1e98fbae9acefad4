"""Stage 5, face selection: a binary labelling of candidate faces by a MILP (HiGHS via scipy).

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
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from .candidates import CandidateSet
from .energy import EnergyConfig, FaceEnergy
from .errors import ReconstructionFailed

__all__ = ["SelectConfig", "SolverReport", "select_faces", "build_problem"]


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
    """

    time_limit: float = 10.0
    grace: float = 2.0
    mip_gap: float = 1e-4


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
    """

    status: str
    objective: float
    gap: float | None
    seconds: float
    n_variables: int
    n_constraints: int
    attempts: int = 1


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


def select_faces(
    candidates: CandidateSet,
    energy: FaceEnergy,
    weights: EnergyConfig = EnergyConfig(),
    config: SelectConfig = SelectConfig(),
):
    """Solve the selection MILP.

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
    from scipy.optimize import Bounds, LinearConstraint, milp

    c, integrality, lower, upper, matrix, row_lo, row_hi, n_faces = build_problem(candidates, energy, weights)
    outcome: dict = {}

    def solve():
        try:
            outcome["result"] = milp(
                c,
                integrality=integrality,
                bounds=Bounds(lower, upper),
                constraints=[LinearConstraint(matrix, row_lo, row_hi)] if matrix.shape[0] else [],
                options={"time_limit": float(config.time_limit), "mip_rel_gap": config.mip_gap, "disp": False},
            )
        except Exception as exc:  # surfaced below as a typed error
            outcome["error"] = exc

    start = time.perf_counter()
    worker = threading.Thread(target=solve, daemon=True)
    worker.start()
    worker.join(config.time_limit + config.grace)
    seconds = time.perf_counter() - start
    if worker.is_alive():
        raise ReconstructionFailed(
            f"the face-selection MILP ({len(c)} variables) did not return within "
            f"{config.time_limit + config.grace:.1f} s; raise SelectConfig.time_limit or reduce candidates"
        )
    if "error" in outcome:
        raise ReconstructionFailed(f"the MILP solver failed: {outcome['error']}") from outcome["error"]
    result = outcome["result"]
    status = {0: "optimal", 1: "time_limit", 2: "infeasible"}.get(result.status, "error")
    if result.x is None:
        raise ReconstructionFailed(f"the MILP found no feasible selection ({status}: {result.message})")
    gap = getattr(result, "mip_gap", None)
    report = SolverReport(status, float(result.fun), None if gap is None else float(gap), seconds, len(c), matrix.shape[0])
    selected = np.asarray(result.x[:n_faces]) > 0.5
    return selected, report
