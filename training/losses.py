"""Losses: multi-level Chamfer, adversarial, and the geometric constraint (torch only).

Geometric constraint (our choice among METHOD.md's options), two parts with equal weight:
- precision: each predicted detail point's squared distance to the local plane of its nearest
  truth point (that point's surface normal), which pulls predictions onto the building's planar
  faces rather than merely near its points;
- edges: the truth->prediction Chamfer direction restricted to the truth's crease points (where
  a point's neighbours carry normals of another face: ridges, eaves, wall corners), so that the
  features LoD-2 reconstruction needs are covered and not smoothed over.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def chamfer(pred: torch.Tensor, truth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean squared nearest-neighbour distances (pred->truth, truth->pred), each (B,)."""
    d = torch.cdist(pred, truth) ** 2
    return d.min(dim=2).values.mean(dim=1), d.min(dim=1).values.mean(dim=1)


def chamfer_distance(pred, truth) -> torch.Tensor:
    a, b = chamfer(pred, truth)
    return (a + b).mean()


def plane_distance(pred: torch.Tensor, truth: torch.Tensor, truth_normals: torch.Tensor) -> torch.Tensor:
    """Mean squared distance of predicted points to their nearest truth point's plane."""
    nearest = torch.cdist(pred, truth).argmin(dim=2)
    points = torch.gather(truth, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))
    normals = torch.gather(truth_normals, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))
    return (((pred - points) * normals).sum(-1) ** 2).mean()


def edge_weights(truth: torch.Tensor, truth_normals: torch.Tensor, k: int = 8) -> torch.Tensor:
    """Crease weight in [0, 1] of each truth point (B, M): 1 - min |n_i . n_j| over its k nearest
    truth neighbours (0 inside a planar face, 1 at a right-angled edge)."""
    k = min(k, truth.shape[1])
    neighbours = torch.cdist(truth, truth).topk(k, dim=2, largest=False).indices
    gathered = torch.gather(truth_normals.unsqueeze(1).expand(-1, truth.shape[1], -1, -1), 2,
                            neighbours.unsqueeze(-1).expand(-1, -1, -1, 3))
    cosines = (gathered * truth_normals.unsqueeze(2)).sum(-1).abs()
    return (1.0 - cosines.min(dim=2).values).clamp(0.0, 1.0)


def edge_coverage(pred: torch.Tensor, truth: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Crease-weighted mean squared distance from truth points to the prediction."""
    d = (torch.cdist(truth, pred) ** 2).min(dim=2).values
    return ((d * weights).sum(dim=1) / weights.sum(dim=1).clamp_min(1e-6)).mean()


def geometric(pred: torch.Tensor, truth: torch.Tensor, truth_normals: torch.Tensor) -> torch.Tensor:
    """The geometric constraint term: plane precision + crease coverage (see the module docstring)."""
    with torch.no_grad():
        weights = edge_weights(truth, truth_normals)
    return plane_distance(pred, truth, truth_normals) + edge_coverage(pred, truth, weights)


def adversarial(logits: torch.Tensor, real: bool, smooth: float = 0.0) -> torch.Tensor:
    """Binary cross-entropy against 1 (real, minus ``smooth``: one-sided label smoothing) or 0."""
    target = torch.full_like(logits, 1.0 - smooth) if real else torch.zeros_like(logits)
    return F.binary_cross_entropy_with_logits(logits, target)
