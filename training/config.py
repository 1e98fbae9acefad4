"""Training configurations: ``tiny`` (CI smoke test), ``cpu`` (2 cores), ``paper`` (accelerator).

Widths and point counts follow PF-Net / the paper at ``paper`` size; ``cpu`` narrows every
layer and the point counts so that a useful model trains on two cores.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Optional


@dataclass(frozen=True)
class TrainConfig:
    name: str
    n_points: int  # points sampled on each complete building surface
    n_high: int  # input resolution 1 (farthest point sampling)
    n_low: int  # input resolution 2
    n_coarse: int  # coarse centres of the missing region
    n_fine: int  # detail points of the missing region
    widths: tuple = (64, 128, 256, 512, 1024)  # CMLP widths; the last four are pooled
    fusion_width: int = 1024  # fused feature V
    detail_width: int = 1024  # fully connected width before the detail layer
    attention_width: int = 64
    # Gumbel-softmax / softmax temperature. Our choice: 20. At tau = 1 the Gumbel noise over
    # hundreds of points makes the weights nearly one-hot at random points, the pooled features
    # noise, and training stalls (tiny config, 60 epochs: reconstruction loss 0.18 at tau 1 against
    # 0.08 at tau 5, without the adversarial term). At tau = 5 the noise still scaled single
    # points' features by up to 9.5x in training (0.3-2.2x without it), and the 60-epoch cpu run
    # ended at val CD 0.0355, worse than the same run without attention (0.0277); a pilot at
    # tau = 20 reached 0.0382 by epoch 18 against 0.0454 at tau 5 (validation split).
    tau: float = 20.0
    # Our choice: gated attention, a layer's points scaled by 1 + g (N w - 1) with g learnt from
    # 0 (model.CMLP). Ungated (scaled by N w) the 60-epoch cpu run reached val CD 0.0305, worse
    # than no attention (0.0277); gated it ended at 0.0272.
    attention_gate: bool = True
    # Fusion of the resolutions' pooled vectors. "conv1x1" (ours and PF-Net): the vectors are
    # stacked and a 1x1 convolution takes a weighted sum of them, feature by feature, before the
    # fully connected layer to V; on the concatenation that is a linear layer tied to [a I | b I].
    # "mlp": one untied fully connected layer on the concatenation, as first built. With it, ours
    # averaged test CD 18.1 over five seeds, against 13.6 over five with "conv1x1"
    # (benchmarks/results/completion_cpu.md; the "mlp" runs are cpu_fc_*). An "mlp" started at the
    # tied average [I/2 | I/2] tracked the untied one (val CD 0.051 at epoch 5, against 0.042
    # untied and 0.021 with "conv1x1"): Adam moves every zero weight of it from the first steps.
    fusion: str = "conv1x1"
    # Dead units of V (benchmarks/results/completion_cpu.md, "dead units of V": units of the
    # fused vector off for every test building). Without latent_norm, the runs with 3-16 units
    # off at initialisation ended at best val CD 0.0120-0.0146, those with 60-103 off at
    # 0.0148-0.0238 (13 conv1x1 runs). The cause: V's inputs are max-pooled, all positive and
    # alike from building to building, so a unit of V is on for every building or off for
    # every one, and an off unit gets no gradient. Off at init, seeds
    # 0-4: ours 16, 15, 79, 81, 4 and PF-Net-like 94, 4, 103, 82, 60; the fast starts were ours
    # 0, 1, 4 and PF-Net-like 1. Our choice (latent_norm): BatchNorm on V's input, which centres
    # each feature over the batch: no unit off at init in any run, and ours seeds 2 and 3 went
    # from test CD 17.0 and 18.7 to 11.5 and 9.4. Tried first, not kept: BatchNorm after the
    # Linear of V and of both heads (fc_norm) kept every unit on but trained slower (cpu_bn_ours,
    # stopped at epoch 14: test CD 15.6 against 10.6); a LeakyReLU (slope 0.2) and a one-epoch
    # learning-rate warm-up (lr_warmup) each left most units of V off after the first epoch.
    latent_norm: bool = True
    fc_norm: bool = False
    lr_warmup: float = 0.0  # epochs of linear warm-up
    resolutions: int = 2  # 2 (ours) or 3 (PF-Net)
    attention: bool = True
    w_fine: float = 1.0
    w_coarse_max: float = 0.1  # coarse CD weight, ramped up from 0.01 (PF-Net)
    w_adv: float = 0.05  # against 0.95 for reconstruction (PF-Net)
    w_geo: float = 0.5  # geometric term: plane precision + crease coverage (losses.geometric)
    # GAN stabilisation (our choice): the adversarial term starts after this share of the
    # epochs (the generator first learns the shape from the Chamfer loss), the discriminator
    # learns at a fraction of the generator's rate, and real labels are smoothed to 0.9.
    # Without them the discriminator wins within five epochs and its term (0.05 x ~8) outweighs
    # the reconstruction (0.95 x ~0.25): the PF-Net-like row's val CD stalled at 0.23.
    adv_start: float = 0.2
    d_lr_ratio: float = 0.2
    label_smooth: float = 0.1
    lr_final: float = 0.05  # cosine decay of the learning rate to this fraction by the last epoch
    crop_fraction: tuple = (0.2, 0.3)  # missing share, drawn per sample
    occlusion_share: float = 0.3  # share of samples cropped by occlusion instead of viewpoint
    # Incomplete-scan patterns (synthetic.PATTERNS) and the share of samples each takes; empty:
    # the viewpoint / occlusion mix above (the configs the recorded tables were trained on).
    # With patterns, ``viewpoint`` crops draw their share from ``pattern_fraction``, bands their
    # width from ``band_width`` and ``airborne_part`` its roof crop from ``airborne_fraction``.
    patterns: tuple = ()
    pattern_fraction: tuple = (0.1, 0.5)
    band_width: tuple = (0.15, 0.35)
    airborne_fraction: tuple = (0.1, 0.3)
    # The frame the input is normalised in: "complete" (PF-Net: the unit sphere of the whole
    # building) or "partial" (the unit sphere of the incomplete input, all that the runtime has:
    # `complete.complete` normalises the user's cloud itself).
    frame: str = "complete"
    # Share of samples drawn from real airborne roofs (`data.real_roof_files`: tuning halves for
    # training, held-out halves for test) instead of synthetic buildings, and their crop share.
    real_roofs: float = 0.0
    real_fraction: tuple = (0.1, 0.4)
    # Share of samples left whole (real roofs and, with the airborne_part pattern, synthetic
    # airborne scans), the truth drawn from the whole roof, meant to teach the network to put
    # its points on the scanned roof where nothing is missing (see cpu_roof_whole: it did not).
    whole_share: float = 0.0
    n_train: int = 2000
    n_val: int = 200
    n_test: int = 200
    batch: int = 32
    epochs: int = 60
    lr: float = 1e-3
    minutes: float = 30.0  # wall-clock budget; training stops at whichever comes first
    # Epochs run before stopping (None: all of ``epochs``). The schedules (cosine, coarse ramp,
    # adversarial start) still span ``epochs``, so a stopped run is the run a time budget cut at
    # that epoch, but the same on a loaded machine: rows compared at equal epochs use it.
    stop_epoch: Optional[int] = None
    seed: int = 0
    train_seed: int = 0  # building seeds: train [0, n_train), val and test disjoint above
    val_seed: int = 1_000_000
    test_seed: int = 2_000_000

    def to_dict(self) -> dict:
        return asdict(self)


# cpu: 6000 training buildings seen 20 times, the same number of steps as 2000 seen 60 times.
# With 2000, every row overfitted: train Chamfer about 0.0155 against val 0.0274 at the end.
CONFIGS = {
    "tiny": TrainConfig("tiny", n_points=512, n_high=128, n_low=64, n_coarse=16, n_fine=64,
                        widths=(8, 16, 32, 64, 128), fusion_width=64, detail_width=64, attention_width=16,
                        n_train=32, n_val=8, n_test=8, batch=8, epochs=3, minutes=1.0),
    "cpu": TrainConfig("cpu", n_points=2048, n_high=256, n_low=128, n_coarse=32, n_fine=256,
                       widths=(16, 32, 64, 128, 256), fusion_width=256, detail_width=256, attention_width=16,
                       n_train=6000, n_val=200, n_test=200, batch=32, epochs=20, minutes=45.0),
    # cpu_mix: the cpu network trained on the patterns real incomplete scans have, normalised as
    # the runtime does (issue 15). Shares our choice: viewpoint crops are the benchmark's core
    # case, walls and the roof are what terrestrial and airborne scans lose.
    "cpu_mix": TrainConfig("cpu_mix", n_points=2048, n_high=256, n_low=128, n_coarse=32, n_fine=256,
                           widths=(16, 32, 64, 128, 256), fusion_width=256, detail_width=256, attention_width=16,
                           n_train=6000, n_val=200, n_test=200, batch=32, epochs=20, minutes=45.0,
                           patterns=(("viewpoint", 0.35), ("wall", 0.15), ("two_walls", 0.1), ("roof", 0.15),
                                     ("band", 0.1), ("airborne_part", 0.15)),
                           frame="partial"),
    # cpu_roof: the cpu network for airborne scans (issue 15): the synthetic model did not know
    # real roofs (real crops completed by it: 4% -> 5% within 5% volume, the true missing points
    # 80-100%). Three in four samples are real tuning-half roofs, the rest synthetic airborne
    # scans with a part of the roof cropped.
    "cpu_roof": TrainConfig("cpu_roof", n_points=2048, n_high=256, n_low=128, n_coarse=32, n_fine=256,
                            widths=(16, 32, 64, 128, 256), fusion_width=256, detail_width=256, attention_width=16,
                            n_train=6000, n_val=200, n_test=200, batch=32, epochs=20, minutes=30.0,
                            patterns=(("airborne_part", 1.0),), airborne_fraction=(0.1, 0.4), frame="partial",
                            real_roofs=0.75),
    # cpu_roof_whole: cpu_roof with one sample in four left whole (`whole_share`), tried so that
    # the extent check (`policy.CompletionPolicy.check_extent`) would stop flagging whole
    # L-shaped and courtyard buildings, whose notch the crop-trained network fills. It did not:
    # at the 5% threshold 52 of 100 whole synthetic airborne buildings flagged against 21, the
    # held-out whole Building3D 7 against 5 (`benchmarks/results/extent_check.md`); kept as a
    # row there (models/ablations/cpu_roof_whole.onnx), not used by the runtime.
    "cpu_roof_whole": TrainConfig("cpu_roof_whole", n_points=2048, n_high=256, n_low=128, n_coarse=32, n_fine=256,
                                  widths=(16, 32, 64, 128, 256), fusion_width=256, detail_width=256, attention_width=16,
                                  n_train=6000, n_val=200, n_test=200, batch=32, epochs=20, minutes=30.0,
                                  patterns=(("airborne_part", 1.0),), airborne_fraction=(0.1, 0.4), frame="partial",
                                  real_roofs=0.75, whole_share=0.25),
    # cpu_general (issue 41): cpu_mix's patterns on two in five samples' real roofs (the tuning
    # halves of City3D, Building3D and RoofN3D, `data.real_roof_files`), with 512 input points
    # (cpu_mix: 256, one point every 2-5 m on a house), trained twice as long; resumable.
    "cpu_general": TrainConfig("cpu_general", n_points=2048, n_high=512, n_low=256, n_coarse=32, n_fine=256,
                               widths=(16, 32, 64, 128, 256), fusion_width=256, detail_width=256, attention_width=16,
                               n_train=6000, n_val=200, n_test=200, batch=32, epochs=40, minutes=90.0,
                               patterns=(("viewpoint", 0.35), ("wall", 0.15), ("two_walls", 0.1), ("roof", 0.15),
                                         ("band", 0.1), ("airborne_part", 0.15)),
                               frame="partial", real_roofs=0.4),
    "paper": TrainConfig("paper", n_points=4096, n_high=2048, n_low=1024, n_coarse=128, n_fine=512,
                         n_train=8000, n_val=500, n_test=500, batch=32, epochs=200, minutes=600.0),
}

# cpu_general_1024 (issue 41, "measure 512, 1024 and 2048"): cpu_general with twice its input
# points (a 25% crop of the 2048 sampled leaves about 1500, enough for 1024 without repeats).
CONFIGS["cpu_general_1024"] = replace(CONFIGS["cpu_general"], name="cpu_general_1024", n_high=1024, n_low=512, minutes=180.0)

#: Ablation rows of the evaluation table: config overrides.
VARIANTS = {
    "ours": {},
    "no_attention": {"attention": False},
    "no_geometric_loss": {"w_geo": 0.0},
    "pfnet_like": {"attention": False, "w_geo": 0.0, "fusion": "conv1x1", "resolutions": 3},
}


def get_config(name: str, variant: str = "ours", **overrides) -> TrainConfig:
    return replace(CONFIGS[name], **{**VARIANTS[variant], **overrides})
