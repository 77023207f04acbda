#!/usr/bin/env python3
"""Generates the PyTorch reference files used by crates/model/tests/reference.rs.

Run (not needed for the tests, which only read the committed outputs):

    python3 -m venv "$VENV"                 # VENV: any folder outside the repository
    "$VENV/bin/pip" install torch safetensors numpy
    "$VENV/bin/python" crates/model/tests/data/make_reference.py

It writes, next to itself:

* tiny_resnet_torchvision.safetensors / .pth: a tiny ResNet (basic blocks, [1, 1, 1, 1],
  width 4) in torchvision's key layout, including `fc.*` and `num_batches_tracked`, with
  random weights and random batch-norm statistics;
* tiny_resnet_expected.json: that network's output on the deterministic test image;
* tiny_motdetr.safetensors: a tiny MOT-DETR-3D (two such backbones, C = 16, d_model 32,
  2 heads, FFN 64, 2 + 2 layers, 6 queries, 2 classes, 5 identities) written as PyTorch
  would write it, with the transformer keys renamed to this crate's module paths;
* tiny_motdetr_expected.json: its logits, boxes, embeddings and ID logits.

The PyTorch network is written from the published facts of the reference implementation
(torchvision ResNet with frozen BN, nn.Transformer(norm_first=True), DETR sine positions
added once to the encoder input, queries as decoder input), not from the authors' code.
"""
import json
import math
import os

import torch
import torch.nn as nn
from safetensors.torch import save_file

HERE = os.path.dirname(os.path.abspath(__file__))
torch.manual_seed(0)


def test_image(h, w, phase):
    """[1, 3, H, W]: 0.5 + 0.5 sin(0.37 x + 0.23 y + 1.3 c + phase); same formula in Rust."""
    y = torch.arange(h, dtype=torch.float64).view(1, h, 1)
    x = torch.arange(w, dtype=torch.float64).view(1, 1, w)
    c = torch.arange(3, dtype=torch.float64).view(3, 1, 1)
    return (0.5 + 0.5 * torch.sin(0.37 * x + 0.23 * y + 1.3 * c + phase)).float().unsqueeze(0)


class FrozenBN(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.register_buffer("weight", torch.rand(c) + 0.5)
        self.register_buffer("bias", torch.randn(c) * 0.1)
        self.register_buffer("running_mean", torch.randn(c) * 0.1)
        self.register_buffer("running_var", torch.rand(c) + 0.5)

    def forward(self, x):
        scale = self.weight * (self.running_var + 1e-5).rsqrt()
        shift = self.bias - self.running_mean * scale
        return x * scale.view(1, -1, 1, 1) + shift.view(1, -1, 1, 1)


class Basic(nn.Module):
    def __init__(self, cin, w, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, w, 3, stride, 1, bias=False)
        self.bn1 = FrozenBN(w)
        self.conv2 = nn.Conv2d(w, w, 3, 1, 1, bias=False)
        self.bn2 = FrozenBN(w)
        self.downsample = None
        if stride != 1 or cin != w:
            self.downsample = nn.Sequential(nn.Conv2d(cin, w, 1, stride, bias=False), FrozenBN(w))

    def forward(self, x):
        idt = x if self.downsample is None else self.downsample(x)
        out = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(out)) + idt)


class TinyResNet(nn.Module):
    def __init__(self, width=4, with_fc=False):
        super().__init__()
        self.conv1 = nn.Conv2d(3, width, 7, 2, 3, bias=False)
        self.bn1 = FrozenBN(width)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        cin = width
        for k in range(4):
            w = width << k
            setattr(self, f"layer{k + 1}", nn.Sequential(Basic(cin, w, 1 if k == 0 else 2)))
            cin = w
        self.fc = nn.Linear(cin, 10) if with_fc else None
        self.out_channels = cin

    def forward(self, x):
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


def sine_positions(h, w, d, temperature=10000.0):
    f = d // 2
    i = torch.arange(f, dtype=torch.float64)
    dim_t = temperature ** (2 * torch.div(i, 2, rounding_mode="floor") / f)
    ys = torch.arange(1, h + 1, dtype=torch.float64).view(h, 1, 1).expand(h, w, 1)
    xs = torch.arange(1, w + 1, dtype=torch.float64).view(1, w, 1).expand(h, w, 1)

    def enc(v):
        a = v / dim_t
        out = torch.empty_like(a)
        out[..., 0::2] = a[..., 0::2].sin()
        out[..., 1::2] = a[..., 1::2].cos()
        return out

    return torch.cat([enc(ys), enc(xs)], dim=-1).reshape(1, h * w, d).float()


class MLP(nn.Module):
    def __init__(self, dims):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x):
        for i, l in enumerate(self.layers):
            x = l(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


class TinyMotDetr(nn.Module):
    def __init__(self, c=16, heads=2, ffn=64, layers=2, queries=6, classes=2, ids=5, reid=128):
        super().__init__()
        d = 2 * c
        self.rgb_backbone = TinyResNet()
        self.xyz_backbone = TinyResNet()
        feat = self.rgb_backbone.out_channels
        self.rgb_proj = nn.Conv2d(feat, c, 1)
        self.xyz_proj = nn.Conv2d(feat, c, 1)
        self.transformer = nn.Transformer(
            d, heads, layers, layers, ffn, dropout=0.0, activation="relu",
            batch_first=True, norm_first=True)
        self.queries = nn.Parameter(torch.randn(queries, d))
        self.class_head = nn.Linear(d, classes + 1)
        self.bbox = MLP([d, d, d, 4])
        self.reid = MLP([d, d, reid])
        self.id_classifier = nn.Linear(reid, ids)
        self.s_det = nn.Parameter(torch.tensor([-1.85]))
        self.s_id = nn.Parameter(torch.tensor([-1.05]))
        self.d = d

    def forward(self, rgb, xyz):
        f = torch.cat([self.rgb_proj(self.rgb_backbone(rgb)), self.xyz_proj(self.xyz_backbone(xyz))], 1)
        b, d, h, w = f.shape
        src = f.flatten(2).transpose(1, 2) + sine_positions(h, w, d)
        hs = self.transformer(src, self.queries.unsqueeze(0).expand(b, -1, -1))
        emb = self.reid(hs)
        return {
            "logits": self.class_head(hs),
            "boxes": self.bbox(hs).sigmoid(),
            "embeddings": emb,
            "id_logits": self.id_classifier(emb),
        }


def burn_keys(sd):
    """PyTorch state_dict -> this crate's module paths (the loader then applies the same
    torchvision remapping as for ImageNet weights and PyTorchToBurnAdapter's Linear
    transposes and LayerNorm weight/bias -> gamma/beta)."""
    out = {}
    enc_norm = {"norm1": "norm_2", "norm2": "norm_1"}
    dec_norm = {"norm1": "norm_3", "norm2": "norm_1", "norm3": "norm_2"}
    for k, v in sd.items():
        parts = k.split(".")
        if parts[0] == "transformer":
            stack, rest = parts[1], parts[2:]
            if rest[0] == "norm":
                out[f"transformer.{stack}_norm.{rest[1]}"] = v
                continue
            i, sub, tail = rest[1], rest[2], rest[3:]
            prefix = (f"transformer.encoder.layers.{i}" if stack == "encoder"
                      else f"transformer.decoder.{i}.layers.0")
            if sub in ("self_attn", "multihead_attn"):
                name = "mha" if stack == "encoder" else ("self_attn" if sub == "self_attn" else "cross_attn")
                if tail[0].startswith("in_proj"):
                    kind = "weight" if tail[0] == "in_proj_weight" else "bias"
                    for part, t in zip(("query", "key", "value"), v.chunk(3, 0)):
                        out[f"{prefix}.{name}.{part}.{kind}"] = t.contiguous()
                else:  # out_proj.weight / out_proj.bias
                    out[f"{prefix}.{name}.output.{tail[1]}"] = v
            elif sub in ("linear1", "linear2"):
                out[f"{prefix}.pwff.{'linear_inner' if sub == 'linear1' else 'linear_outer'}.{tail[0]}"] = v
            elif sub.startswith("norm"):
                m = enc_norm if stack == "encoder" else dec_norm
                out[f"{prefix}.{m[sub]}.{tail[0]}"] = v
            else:
                raise KeyError(k)
        elif parts[0] == "class_head":
            out["heads.class." + parts[1]] = v
        elif parts[0] in ("bbox", "reid", "id_classifier"):
            out["heads." + k] = v
        elif parts[0] in ("s_det", "s_id"):
            out["uncertainty." + k] = v
        else:
            out[k] = v
    return out


def tolist(t):
    return [round(float(v), 7) for v in t.detach().flatten()]


@torch.no_grad()
def main():
    # 1. Tiny torchvision-layout ResNet.
    net = TinyResNet(with_fc=True).eval()
    sd = {k: v.contiguous() for k, v in net.state_dict().items()}
    for k in list(sd):
        if k.startswith("bn1") or ".bn" in k or "downsample.1" in k:
            if k.endswith("running_var"):
                sd[k.replace("running_var", "num_batches_tracked")] = torch.tensor(7, dtype=torch.int64)
    save_file(sd, os.path.join(HERE, "tiny_resnet_torchvision.safetensors"))
    torch.save(sd, os.path.join(HERE, "tiny_resnet_torchvision.pth"))
    x = test_image(64, 96, 0.0)
    y = net(x)
    with open(os.path.join(HERE, "tiny_resnet_expected.json"), "w") as f:
        json.dump({"input": [1, 3, 64, 96], "shape": list(y.shape), "output": tolist(y)}, f)

    # 2. Tiny MOT-DETR-3D.
    model = TinyMotDetr().eval()
    sd = {k: v.contiguous() for k, v in burn_keys(model.state_dict()).items()}
    save_file(sd, os.path.join(HERE, "tiny_motdetr.safetensors"))
    rgb, xyz = test_image(64, 96, 0.0), test_image(64, 96, 0.7)
    out = model(rgb, xyz)
    with open(os.path.join(HERE, "tiny_motdetr_expected.json"), "w") as f:
        json.dump({k: {"shape": list(v.shape), "values": tolist(v)} for k, v in out.items()}, f)
    # Parameters as a plain BatchNorm2d network counts them: the frozen BN's weight and bias
    # are buffers here but parameters in torchvision's (unfrozen) ResNet.
    n = sum(v.numel() for v in model.parameters())
    n += sum(b.numel() for name, b in model.named_buffers() if name.endswith((".weight", ".bias")))
    print("tiny MOT-DETR parameters (BatchNorm2d convention):", n)


if __name__ == "__main__":
    main()
