"""Stage 5, face selection: a binary labelling of candidate faces by a MILP (HiGHS via scipy).

Variables: x_f (face kept, binary), y_e (segment used, binary: sum of its faces' x = 2 y_e, the
"0 or 2 faces per edge" rule that makes the result closed and manifold) and s_e (segment is a
sharp edge, continuous in [0, 1]: s_e >= x_f + x_g - 1 for every pair of non-coplanar faces at
e; since s_e has a positive cost, the optimum sets it to the max of those, i.e. exactly the AND
of the binaries, so it needs no integrality).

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
    # Every pair of faces at a multi segment, grouped by the segment's face count (each group
    # one array), then put in the order (segment, first face, second face).
    pair_seg, pair_a, pair_b, pair_rank = [], [], [], []
    for m in np.unique(sizes[multi]).tolist():
        segs = np.flatnonzero(sizes[multi] == m)
        faces = flat[seg_start[multi[segs]][:, None] + np.arange(m)]
        first, second = np.triu_indices(m, 1)
        pair_seg.append(np.repeat(segs, len(first)))
        pair_a.append(faces[:, first].reshape(-1))
        pair_b.append(faces[:, second].reshape(-1))
        pair_rank.append(np.tile(np.arange(len(first)), len(segs)))
    pair_seg, pair_a, pair_b, pair_rank = (np.concatenate(x) if x else np.zeros(0, dtype=np.int64)
                                           for x in (pair_seg, pair_a, pair_b, pair_rank))
    # One sharp indicator per segment that joins faces of different planes.
    sharp = plane_of[pair_a] != plane_of[pair_b]
    order = np.lexsort((pair_rank[sharp], pair_seg[sharp]))
    pair_seg, pair_a, pair_b = pair_seg[sharp][order], pair_a[sharp][order], pair_b[sharp][order]
    owners, sharp_var = np.unique(pair_seg, return_inverse=True)
    n_sharp = len(owners)
    n_pairs = len(pair_a)
    n_vars = n_faces + n_multi + n_sharp

    c = np.zeros(n_vars)
    c[:n_faces] = (
        -weights.fitting * energy.support / energy.n_points
        + weights.coverage * (energy.area - energy.covered) / energy.box_area
        + weights.geometry * energy.area * energy.geometry / energy.box_area
    )
    c[n_faces + n_multi:] = weights.complexity / max(n_multi, 1)

    # Rows: sum of a multi segment's faces - 2 y_e = 0, one a segment; then s_e - x_a - x_b >= -1,
    # one a sharp pair.
    counts = sizes[multi]
    entries = np.repeat(seg_start[multi], counts) + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    rows = np.concatenate([np.repeat(np.arange(n_multi), counts), np.arange(n_multi), n_multi + np.tile(np.arange(n_pairs), 3)])
    cols = np.concatenate([flat[entries], n_faces + np.arange(n_multi), n_faces + n_multi + sharp_var.reshape(-1), pair_a, pair_b])
    vals = np.concatenate([np.ones(len(entries)), np.full(n_multi, -2.0), np.ones(n_pairs), -np.ones(2 * n_pairs)])
    matrix = coo_matrix((vals, (rows, cols)), shape=(n_multi + n_pairs, n_vars)).tocsr()
    integrality = np.zeros(n_vars, dtype=int)
    integrality[: n_faces + n_multi] = 1
    lower = np.zeros(n_vars)
    upper = np.ones(n_vars)
    upper[:n_faces] = _closable(flat, np.repeat(np.arange(len(sizes)), sizes), n_faces)
    row_lo = np.concatenate([np.zeros(n_multi), np.full(n_pairs, -1.0)])
    row_hi = np.concatenate([np.zeros(n_multi), np.full(n_pairs, np.inf)])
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
