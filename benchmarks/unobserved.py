"""The ``plan_unobserved`` flag's threshold (`QualityGate.max_unobserved`) on real crops and whole buildings.

    python benchmarks/unobserved.py

Every real airborne building of City3D and Building3D, whole and cropped by 25% from each of
PF-Net's five viewpoints (`benchmarks/incomplete.py`'s real cases, ``--views 5``), reconstructed
with the defaults. For each model, `ReconstructionResult.unobserved`: the share of its plan over
no scanned point. Per set half (first: the threshold was chosen on it; second: held out), how
many models each threshold would flag among:

- the whole buildings that carry no other flag (none should be);
- the closed crops within 5% of the whole scan's model (a right guess over a hole);
- the closed crops more than 5% off that carry another flag;
- those more than 5% off that carry no other flag (silently wrong: the ones to catch).

Writes ``benchmarks/results/unobserved.md`` and ``unobserved.csv``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import incomplete  # noqa: E402
import tables  # noqa: E402

import o3d_building as ob  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
THRESHOLDS = (0.03, 0.05, 0.08, 0.1, 0.12, 0.15)
KINDS = ("whole", "right", "off_flagged", "off_silent")


def _row(label: str, stem: str, view: int, points: np.ndarray, truth_volume: float | None) -> dict:
    row = {"set": label.rsplit("_", 1)[0], "half": "tuning" if label.endswith("_first") else "held_out",
           "building": stem, "view": view}
    try:
        result = ob.reconstruct(points, return_result=True)
    except ob.BuildingError as error:
        return {**row, "kind": "error", "error": type(error).__name__}
    others = [f for f in result.flags if f != "plan_unobserved"]
    error = result.volume / truth_volume - 1.0 if truth_volume and result.watertight else float("nan")
    if not result.usable:
        kind = "open"
    elif view < 0:
        kind = "whole" if not others else "whole_flagged"
    else:
        kind = "right" if abs(error) <= 0.05 else ("off_flagged" if others else "off_silent")
    return {**row, "kind": kind, "unobserved": result.unobserved, "volume_error": error, "flags": ";".join(result.flags)}


def main() -> None:
    start = time.perf_counter()
    rows, wholes = [], set()
    for label, _, stem, view, kept, removed, _, volume, _ in incomplete.real_cases(25, views=5):
        if (label, stem) not in wholes:
            wholes.add((label, stem))
            rows.append(_row(label, stem, -1, np.concatenate([kept, removed]), None))
        rows.append(_row(label, stem, view, kept, volume))
        print(rows[-1]["set"], stem, view, rows[-1]["kind"], f"{rows[-1].get('unobserved', float('nan')):.3f}", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    tables.write_csv(RESULTS / "unobserved.csv", rows, ["set", "half", "building", "view", "kind", "unobserved",
                                                        "volume_error", "flags", "error"])
    lines = [f"# plan_unobserved's threshold ({time.strftime('%Y-%m-%d')}, {tables.commit()})", "",
             f"Command: `python benchmarks/unobserved.py` ({time.perf_counter() - start:.0f} s). Models flagged at each "
             "threshold of `QualityGate.max_unobserved` (flagged / models), by half (`tuning`: the threshold was chosen "
             "on it). `whole`: whole buildings with no other flag; `right`: closed crops within 5% of the whole scan's "
             "model; `off_flagged` / `off_silent`: more than 5% off, with / without another flag.", "",
             "| half | threshold | " + " | ".join(KINDS) + " |", "|---|---|" + "---|" * len(KINDS)]
    for half in ("tuning", "held_out"):
        for threshold in THRESHOLDS:
            cells = []
            for kind in KINDS:
                part = [r for r in rows if r["half"] == half and r["kind"] == kind]
                cells.append(f"{sum(r['unobserved'] > threshold for r in part)} / {len(part)}")
            lines.append(f"| {half} | {threshold} | " + " | ".join(cells) + " |")
    (RESULTS / "unobserved.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
