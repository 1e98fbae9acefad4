"""The completion GAN: geometric attention, two-resolution CMLP encoder, two-level generator,
discriminator (torch only).

Attention: min-max curvature + position (4 numbers a point) -> shared MLP -> one logit a point
-> Gumbel-softmax at temperature tau in training, softmax(logit / tau) otherwise (and in ONNX).
CMLP (PF-Net): shared per-point MLP; the last four layers' outputs are weighted by the attention
(scaled by N so that uniform attention is weight 1) and max-pooled with ``amax`` over points.
The resolutions' vectors (two for ours, three for PF-Net-like) are stacked and fused by a 1x1
convolution, a per-feature weighted sum (on their concatenation, a linear layer tied to
[a I | b I]), then a BatchNorm of that vector (``latent_norm``: without it some seeds start
with a third of V's units off for every building, and those never learn) and a fully
connected layer to V. ``fusion="mlp"`` puts one untied fully connected layer on the
concatenation instead (diagnostic runs; see ``TrainConfig.fusion``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import TrainConfig


def _dense(in_features: int, out_features: int, norm: bool) -> list:
    """Linear -> [BatchNorm] -> ReLU, as a flat list so that the layer indices of checkpoints
    trained without the norm stay the same."""
    return [nn.Linear(in_features, out_features)] + ([nn.BatchNorm1d(out_features)] if norm else []) + [nn.ReLU()]


def _shared_mlp(widths, in_ch):
    layers, prev = nn.ModuleList(), in_ch
    for w in widths:
        layers.append(nn.Sequential(nn.Conv1d(prev, w, 1), nn.BatchNorm1d(w), nn.ReLU()))
        prev = w
    return layers


class GeometricAttention(nn.Module):
    def __init__(self, width: int, tau: float):
        super().__init__()
        self.tau = tau
        self.mlp = nn.Sequential(nn.Conv1d(4, width, 1), nn.ReLU(), nn.Conv1d(width, width, 1), nn.ReLU(), nn.Conv1d(width, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, N, 4) -> weights (B, N) summing to 1 over the points."""
        logits = self.mlp(x.transpose(1, 2)).squeeze(1)
        if self.training:
            return F.gumbel_softmax(logits, tau=self.tau, dim=-1)
        return torch.softmax(logits / self.tau, dim=-1)


class CMLP(nn.Module):
    def __init__(self, widths, gate: bool = False):
        super().__init__()
        self.layers = _shared_mlp(widths, 3)
        self.out_dim = sum(widths[1:])
        # Gated attention (config.attention_gate): a pooled layer's points are scaled by
        # 1 + g (N w - 1), with one learnt g a layer starting at 0, so that training starts
        # from the unweighted CMLP and takes as much of the attention as helps.
        self.gates = nn.Parameter(torch.zeros(len(widths) - 1)) if gate else None

    def forward(self, xyz: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
        """xyz (B, N, 3), weights (B, N) or None -> (B, sum of the last four widths)."""
        h = xyz.transpose(1, 2)
        pooled = []
        for index, layer in enumerate(self.layers):
            h = layer(h)
            if index >= 1:
                # w / mean(w) = N w, written so that the exported graph takes any point count.
                scale = None if weights is None else weights / weights.mean(dim=-1, keepdim=True)
                if scale is not None and self.gates is not None:
                    scale = 1.0 + self.gates[index - 1] * (scale - 1.0)
                weighted = h if scale is None else h * scale.unsqueeze(1)
                pooled.append(torch.amax(weighted, dim=-1))
        return torch.cat(pooled, dim=1)


class Generator(nn.Module):
    def __init__(self, config: TrainConfig):
        super().__init__()
        self.config = config
        self.attention = GeometricAttention(config.attention_width, config.tau) if config.attention else None
        self.encoders = nn.ModuleList([CMLP(config.widths, config.attention and config.attention_gate)
                                       for _ in range(config.resolutions)])
        latent = self.encoders[0].out_dim
        # config.latent_norm: the fused vector's input centred and scaled feature by feature.
        fused_in = latent * config.resolutions if config.fusion == "mlp" else latent
        self.latent_norm = nn.BatchNorm1d(fused_in) if config.latent_norm else nn.Identity()
        if config.fusion == "mlp":
            self.fuse = nn.Sequential(*_dense(fused_in, config.fusion_width, config.fc_norm))
        else:
            # Made after fuse_conv, as before: the order of the modules' random initialisation
            # is what a seed reproduces.
            self.fuse_conv = nn.Conv1d(config.resolutions, 1, 1)
            self.fuse = nn.Sequential(*_dense(fused_in, config.fusion_width, config.fc_norm))
        self.coarse = nn.Sequential(*_dense(config.fusion_width, config.detail_width, config.fc_norm),
                                    nn.Linear(config.detail_width, config.n_coarse * 3))
        per_centre = config.n_fine // config.n_coarse
        self.detail = nn.Sequential(*_dense(config.fusion_width, config.detail_width, config.fc_norm),
                                    nn.Linear(config.detail_width, config.n_coarse * per_centre * 3))
        self.per_centre = per_centre

    def attention_weights(self, x: torch.Tensor) -> torch.Tensor | None:
        return None if self.attention is None else self.attention(x)

    def forward(self, high: torch.Tensor, low: torch.Tensor, lowest: torch.Tensor | None = None):
        """(B, N1, 4), (B, N2, 4)[, (B, N3, 4)] -> coarse (B, n_coarse, 3), fine (B, n_fine, 3)."""
        inputs = [high, low] + ([lowest] if self.config.resolutions == 3 else [])
        vectors = [enc(x[..., :3], self.attention_weights(x)) for enc, x in zip(self.encoders, inputs)]
        if self.config.fusion == "mlp":
            v = self.fuse(self.latent_norm(torch.cat(vectors, dim=1)))
        else:
            v = self.fuse(self.latent_norm(self.fuse_conv(torch.stack(vectors, dim=1)).squeeze(1)))
        batch = high.shape[0]
        coarse = self.coarse(v).view(batch, self.config.n_coarse, 3)
        offsets = 0.1 * torch.tanh(self.detail(v)).view(batch, self.config.n_coarse, self.per_centre, 3)
        fine = (coarse.unsqueeze(2) + offsets).reshape(batch, self.config.n_coarse * self.per_centre, 3)
        return coarse, fine


class Discriminator(nn.Module):
    """PointNet-style judge of a missing region (B, M, 3) -> logit (B,)."""

    def __init__(self, widths=(64, 128, 256)):
        super().__init__()
        self.layers = _shared_mlp(widths, 3)
        self.head = nn.Sequential(nn.Linear(widths[-1], 64), nn.ReLU(), nn.Linear(64, 1))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        h = points.transpose(1, 2)
        for layer in self.layers:
            h = layer(h)
        return self.head(torch.amax(h, dim=-1)).squeeze(-1)
