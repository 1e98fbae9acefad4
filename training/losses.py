"""Losses: multi-level Chamfer, adversarial, and the geometric constraint (torch only).

Geometric constraint (our choice among METHOD.md's options): each predicted detail point's
squared distance to the local plane of its nearest truth point (that point's surface normal),
which pulls predictions onto the building's planar faces rather than merely near its points.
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


def adversarial(logits: torch.Tensor, real: bool) -> torch.Tensor:
    target = torch.ones_like(logits) if real else torch.zeros_like(logits)
    return F.binary_cross_entropy_with_logits(logits, target)
