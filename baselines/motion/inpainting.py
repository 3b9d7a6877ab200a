"""The paper's spatial-temporal inpainting model for transitions (Sec. 4.2, Fig. 3).

A window of ``window_frames`` frames with its middle ``mask_frames`` zeroed is
inpainted by two sub-models of one structure and separate weights, one for the
joint rotations and one for the root (rotation, velocity and height):

    frame encoder  6 Conv1d over time, each frame's parameters -> an ``embed_dim`` (84) vector
    2D U-Net       the (embed_dim x frames) matrix as an image: 4 stride-2 down layers and
                   4 up layers with skip connections, ``unet_channels`` (32) hidden states
    frame decoder  6 Conv1d, back to the frame's parameters

The paper's text reads "4 blocks, each made up of 4 downsample layers and 4
upsample layers, 32 hidden states"; here each layer is one 3x3 convolution
(down: stride 2; up: upsampled to the skip's size, concatenated with it). The
mask is given to the model as an extra channel, so a zero that is data and a
zero that is missing look different.

What the masked frames hold on input: the paper sets them to zero
(``masked_input='zeros'``). Here they are filled from the frames either side
and the input passes through to the output, with the decoder's last layer
(the U-Net's, without a frame encoder) starting at zero, so an untrained model
returns that fill and training learns what to add to it. The default fill is a
cubic curve that carries part of the known frames' velocity into the gap
(``'cubic'``, :func:`cubic_fill`); ``'blend'`` is the straight line, i.e. the
linear-blending baseline. The other layers take He initialisation: with
PyTorch's default the signal shrank through the 16 ReLU layers and the first
layers' gradients fell to about 1e-8, Adam's epsilon, on the release's
windows. With zeros the CPU-sized model did not learn on the release
(validation loss at 10.5 from the second to the fourth epoch, where the blend
scores 3.46); from the blend, 12 epochs moved it by 0.1 %.

Losses: the geodesic distance between predicted and true joint rotations,
summed over joints and averaged over frames (the paper sums over frames too;
the mean keeps the learning rate independent of the window), and L1 on the
root's parameters. Ablations: ``frame_encoder=False`` runs the U-Net on the
raw parameters; ``sub_models=False`` inpaints joints and root with one model
trained on the sum of both losses.

Tensor shapes: B windows, T frames, P parameters per frame, M = embed_dim.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

ROOT_PARAMS = 7  # root quaternion (4), horizontal velocity (2), height (1) per frame


@dataclass(frozen=True)
class InpaintConfig:
    """The model; the defaults are the CPU-sized one, :meth:`paper` the paper's widths.

    Both have the paper's structure (192-frame windows, 64 masked, 84-d frame
    embedding, 6 + 6 Conv1d layers, a 4-down 4-up U-Net); the CPU size narrows
    the coders' hidden layers (32 channels, kernel 3) and the U-Net (8 channels),
    which are 2 of every 3 multiply-adds: a step of 48 windows took 9 s with the
    paper's widths and 3.5 s with these on one thread of the loaded 2-core
    machine the figures in README.md come from.
    """

    window_frames: int = 192  # frames the model sees [frames]
    mask_frames: int = 64  # frames it fills, in the middle [frames]
    embed_dim: int = 84  # M: the frame embedding
    coder_layers: int = 6  # Conv1d layers of the frame encoder and of the decoder
    coder_width: int = 32  # channels of their hidden layers (the paper: 84)
    coder_kernel: int = 3  # their kernel over time [frames] (the paper does not say; 5 with paper())
    unet_depth: int = 4  # down layers (and up layers)
    unet_channels: int = 8  # hidden states of the U-Net (the paper: 32)
    # what the masked frames hold on input: 'cubic' (a Hermite curve through the frames around, with their velocity),
    # 'blend' (the straight line between them) or 'zeros' (the paper)
    masked_input: str = "cubic"
    frame_encoder: bool = True  # ablation: False = the U-Net works on the raw parameters
    sub_models: bool = True  # ablation: False = one model for joints and root

    def __post_init__(self) -> None:
        if not 0 < self.mask_frames < self.window_frames - 1:
            raise ValueError(
                f"the mask ({self.mask_frames} frames) must leave known frames on both sides of a "
                f"{self.window_frames}-frame window"
            )
        if self.masked_input not in ("blend", "cubic", "zeros"):
            raise ValueError(f"masked_input is 'blend', 'cubic' or 'zeros', got {self.masked_input!r}")
        if self.coder_layers < 1 or self.unet_depth < 1:
            raise ValueError(
                f"coder_layers and unet_depth must be at least 1, got {self.coder_layers}, {self.unet_depth}"
            )

    @classmethod
    def paper(cls, **changes) -> "InpaintConfig":
        """The paper's widths: 84-channel coders, a 32-channel U-Net."""
        return cls(**{"coder_width": 84, "coder_kernel": 5, "unet_channels": 32, **changes})

    @property
    def mask_start(self) -> int:
        return (self.window_frames - self.mask_frames) // 2


class FrameCoder(nn.Module):
    """Conv1d stack over time: (B, C_in, T) -> (B, C_out, T); ReLU between layers."""

    def __init__(self, c_in: int, c_out: int, width: int, layers: int, kernel: int):
        super().__init__()
        chans = [c_in] + [width] * (layers - 1) + [c_out]
        self.convs = nn.ModuleList(nn.Conv1d(a, b, kernel, padding=kernel // 2) for a, b in zip(chans[:-1], chans[1:]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for k, conv in enumerate(self.convs):
            x = conv(x)
            if k < len(self.convs) - 1:
                x = F.relu(x)
        return x


class UNet2d(nn.Module):
    """(B, 2, H, T) image (values, mask) -> (B, 1, H, T): stride-2 down layers, up layers with skips."""

    def __init__(self, depth: int, channels: int):
        super().__init__()
        self.down = nn.ModuleList(
            nn.Conv2d(2 if k == 0 else channels, channels, 3, stride=2, padding=1) for k in range(depth)
        )
        self.up = nn.ModuleList(
            nn.Conv2d(channels + (2 if k == depth - 1 else channels), channels, 3, padding=1) for k in range(depth)
        )
        self.out = nn.Conv2d(channels, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = [x]
        h = x
        for conv in self.down:
            h = F.relu(conv(h))
            skips.append(h)
        skips.pop()  # the deepest map is h itself
        for conv in self.up:
            s = skips.pop()
            h = F.interpolate(h, size=s.shape[-2:], mode="nearest")
            h = F.relu(conv(torch.cat([h, s], dim=1)))
        return self.out(h)


def lerp_fill(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, P, T) with each row's masked span (one run of frames, not at the edges) linearly interpolated from its
    neighbours."""
    B, P, T = x.shape
    mf = mask.to(torch.float32)
    s = mf.argmax(dim=1)  # (B,) first masked frame
    e = T - mf.flip(1).argmax(dim=1)  # (B,) one past the last
    left = x.gather(2, (s - 1).clamp(0, T - 1)[:, None, None].expand(B, P, 1))  # (B, P, 1)
    right = x.gather(2, e.clamp(0, T - 1)[:, None, None].expand(B, P, 1))
    t = torch.arange(T, device=x.device)[None, :]
    w = ((t - s[:, None] + 1).to(x.dtype) / (e - s + 1)[:, None].to(x.dtype)).clamp(0, 1)[:, None, :]  # (B, 1, T)
    return torch.where(mask[:, None, :], left + w * (right - left), x)


def cubic_fill(x: torch.Tensor, mask: torch.Tensor, slope_frames: int = 4, tangent_weight: float = 0.4) -> torch.Tensor:
    """(B, P, T) with each row's masked span filled by a cubic Hermite curve between the known frames either side.

    Each end's tangent is ``tangent_weight`` of the velocity the known frames had there (over ``slope_frames``
    frames, fewer where the window ends) plus the rest of the straight line's slope: 0 gives
    :func:`lerp_fill`, 1 carries the measured velocity fully into the gap. The line stops a moving limb
    dead at both ends of the gap; the full velocity overshoots where the limb turns within it.
    Measured on the 1421 training windows of the release's recordings (192 frames, the middle 64 masked, 80 fps;
    geodesic distance per joint and frame): 0.255 rad for the line, 0.274 at weight 1, 0.242 at 0.35-0.4
    (chosen there), so the weight is 0.4.
    """
    B, P, T = x.shape
    mf = mask.to(torch.float32)
    s = mf.argmax(dim=1)  # (B,) first masked frame
    e = T - mf.flip(1).argmax(dim=1)  # (B,) one past the last

    def at(i: torch.Tensor) -> torch.Tensor:  # (B,) frame indices -> (B, P, 1)
        return x.gather(2, i.clamp(0, T - 1)[:, None, None].expand(B, P, 1))

    a, b = (s - 1).clamp(0, T - 1), e.clamp(0, T - 1)  # the known frames either side
    ka = (a - (a - slope_frames).clamp_min(0)).clamp_min(1)  # (B,) frames the left slope is measured over
    kb = ((b + slope_frames).clamp_max(T - 1) - b).clamp_min(1)
    left, right = at(a), at(b)  # (B, P, 1)
    n = (b - a).clamp_min(1)[:, None, None].to(x.dtype)  # frames from the left known frame to the right one
    chord = (right - left) / n  # the line's slope per frame
    w = tangent_weight
    t_left = w * (left - at(a - ka)) / ka[:, None, None].to(x.dtype) + (1 - w) * chord  # (B, P, 1) per frame
    t_right = w * (at(b + kb) - right) / kb[:, None, None].to(x.dtype) + (1 - w) * chord
    u = ((torch.arange(T, device=x.device)[None, None, :] - a[:, None, None]).to(x.dtype) / n).clamp(0, 1)
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    curve = h00 * left + h10 * n * t_left + h01 * right + h11 * n * t_right  # (B, P, T)
    return torch.where(mask[:, None, :], curve, x)


FILLS = {"blend": lerp_fill, "cubic": cubic_fill}


class SubModel(nn.Module):
    """Frame encoder -> U-Net -> frame decoder on (B, P, T) parameters and (B, T) mask."""

    def __init__(self, n_params: int, cfg: InpaintConfig):
        super().__init__()
        self.cfg = cfg
        M = cfg.embed_dim
        if cfg.frame_encoder:
            self.encoder = FrameCoder(n_params + 1, M, cfg.coder_width, cfg.coder_layers, cfg.coder_kernel)
            self.decoder = FrameCoder(M, n_params, cfg.coder_width, cfg.coder_layers, cfg.coder_kernel)
        self.unet = UNet2d(cfg.unet_depth, cfg.unet_channels)
        for mod in self.modules():
            if isinstance(mod, (nn.Conv1d, nn.Conv2d)):
                # He initialisation: with PyTorch's default the signal shrinks through 16 ReLU layers and the
                # first layers' gradients fall to Adam's epsilon (measured: 1e-8 on the release's windows)
                nn.init.kaiming_normal_(mod.weight, nonlinearity="relu")
                nn.init.zeros_(mod.bias)
        last = self.decoder.convs[-1] if cfg.frame_encoder else self.unet.out
        nn.init.zeros_(
            last.weight
        )  # the correction starts at zero; Adam's first steps give the layers before it a gradient

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        m = mask[:, None, :].to(x.dtype)  # (B, 1, T)
        x = FILLS[self.cfg.masked_input](x, mask) if self.cfg.masked_input in FILLS else x * (1 - m)
        if self.cfg.frame_encoder:
            e = self.encoder(torch.cat([x, m], dim=1))  # (B, M, T)
        else:
            e = x  # (B, P, T)
        img = torch.stack([e, m.expand_as(e)], dim=1)  # (B, 2, M or P, T)
        e = e + self.unet(img)[:, 0]  # (B, M or P, T): the U-Net learns what to add
        # the input (its masked frames filled) passes through, and the network learns what to add to it:
        # the decoder's last layer starts at zero (see __init__), so an untrained model returns its input
        return x + (self.decoder(e) if self.cfg.frame_encoder else e - x)  # (B, P, T)


class InpaintModel(nn.Module):
    """Joint rotations (B, 4*J, T) and root parameters (B, 7, T) in; the same, inpainted, out."""

    def __init__(self, n_rot_joints: int, cfg: InpaintConfig):
        super().__init__()
        self.cfg, self.n_rot_joints = cfg, n_rot_joints
        P = 4 * n_rot_joints
        if cfg.sub_models:
            self.joints = SubModel(P, cfg)
            self.root = SubModel(ROOT_PARAMS, cfg)
        else:
            self.both = SubModel(P + ROOT_PARAMS, cfg)

    def forward(
        self, joints: torch.Tensor, root: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if self.cfg.sub_models:
            qj, r = self.joints(joints, mask), self.root(root, mask)
        else:
            out = self.both(torch.cat([joints, root], dim=1), mask)
            qj, r = out[:, : joints.shape[1]], out[:, joints.shape[1] :]
        B, _, T = qj.shape
        q = qj.view(B, self.n_rot_joints, 4, T)
        q = q / q.norm(dim=2, keepdim=True).clamp_min(1e-6)  # unit quaternions
        return q.view(B, -1, T), r


def geodesic_loss(pred: torch.Tensor, true: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """(B, 4*J, T) unit quaternions -> mean over (B, T) of the summed joint angles [rad], frames weighted by ``weight``
    (B, T).

    A differentiable form of ``||log(R R_hat^T)||``: for unit quaternions the
    rotation angle is ``4 atan2(|q - q'|, |q + q'|)`` with the sign of q' that
    makes it smallest (q and -q are one rotation); unlike ``2 acos(|<q, q'>|)``
    its gradient stays finite when the rotations agree. scipy has no autograd,
    so this one formula is written out; tests check it against scipy.
    """
    B, P, T = pred.shape
    p = pred.view(B, P // 4, 4, T)
    t = true.view(B, P // 4, 4, T)
    minus = ((p - t) ** 2).sum(dim=2).add(1e-12).sqrt()
    plus = ((p + t) ** 2).sum(dim=2).add(1e-12).sqrt()
    angle = 4 * torch.atan2(torch.minimum(minus, plus), torch.maximum(minus, plus))  # (B, J, T)
    per_frame = angle.sum(dim=1)  # (B, T)
    return (per_frame * weight).mean() if weight is not None else per_frame.mean()
