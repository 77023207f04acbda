#!/usr/bin/env python3
"""PyTorch peer of the training steps of `cargo xtask bench-model`: one full step (forward, loss
with the Hungarian matching, backward, AdamW update) of the same networks, random weights, CPU.

Install (the PyPI wheel; `pip install --no-deps torch` alone does not import, it needs the CUDA
runtime libraries even on a CPU, so let pip bring them):

    python3 -m venv $VENV
    $VENV/bin/pip install numpy scipy torch
    $VENV/bin/python crates/model/peers/torch_train.py [--threads 2] [--runs 5] [--warmup 2]
        [--case paper-3d --case tiny-3d --case tiny-2d] [--json]

Output as crates/model/peers/torch_forward.py's: median and fastest of `--runs` timed steps
after `--warmup` untimed ones, one line per case, or with `--json` one JSON object per line
({"case", "batch", "width", "height", "threads", "runs", "warmup", "median_ms", "min_ms"}).
Other modes: `--params` prints each case's parameter count (PyTorch convention, as `cargo xtask
params --json`: the frozen batch norms' weight and bias counted, their running statistics not;
"cnn" = the backbones), `--steps N` trains N steps on the fixed batch and prints the loss parts
(the correctness check; `--size WxH` changes the input size), `--print-targets` prints the
synthetic targets as JSON.

Cases (the networks of crates/model/src, same layers and parameter shapes, same loss terms):

* `paper-3d`: batch 2, 256 x 256, the `bench-model` step. Two ResNet34 (frozen BN) on RGB and
  XYZ, 1x1 conv 512 -> 128 each, concat to 256, sine positions added once at the encoder input,
  6 + 6 pre-norm layers (8 heads, FFN 2048, dropout 0.1) with final LayerNorms, 30 learnable
  queries as the decoder input, class / box / re-ID (128) / ID classifier (1000 identities)
  heads, FairMOT's s_det / s_id. Loss = `LossConfig::new()`: CE (background weight 1) + 5 L1 +
  2 GIoU on the last layer, ID CE over all identities. AdamW lr 1e-4, backbones 1e-5, weight
  decay 1e-4 (`TrainConfig::new()`). Inputs as bench_case.rs: rgb = torch.rand, xyz = the same
  tensor; each image's targets are the boxes (cx, cy, w, h) = (0.4, 0.4, 0.1, 0.1) and
  (0.7, 0.6, 0.2, 0.1), class 0, ids 3 and 10.
* `tiny-3d` / `tiny-2d`: batch 4, 480 x 270 (tensors [4, 3, 270, 480]), as docs/RECIPE.md
  section 2 trains them (`--queries 30 --aux-loss --background-weight 0.1 --query-source
  selected-with-content --box-size-init 0.05 --id-classes sequence --lr 5e-4
  --backbone-lr-factor 1`, dropout 0.1). ResNet-10 (basic blocks [1, 1, 1, 1]) at width 20,
  output stride 16 (the last stage at stride 1: with one block per stage DC5 changes its
  stride only, its dilation stays 1, as torchvision's `replace_stride_with_dilation`), one per
  input; C 32 (d_model 64; tiny-2d projects 160 -> 64 directly), 4 heads, FFN 128, 2 + 2
  layers, 30 queries. Two-stage query selection (query_selection.rs): a Linear(64, 1)
  objectness head on the encoder memory, the 30 best tokens per image (ties: lower index)
  give the reference points (logits of the token centres) and, token queries, each query's
  content = learnable query + Linear(LayerNorm(memory at its token)); the query input is that
  content + the sine encoding of the reference point. Box head: centre = sigmoid(raw + ref),
  its (w, h) bias starts at logit(0.05). Heads on both decoder layers (aux loss). ID
  classifier over 1,873 identities (the recipe's data: 48 sequences). Loss: per decoder layer
  its own matching and CE (background weight 0.1) + 5 L1 + 2 GIoU, plus the objectness focal
  loss (alpha 0.25, gamma 2, targets 1 at each box centre's token, / num_boxes), the ID CE of
  the last layer over the identities of the box's sequence (others masked at -1e9), FairMOT
  weighting. AdamW lr 5e-4 for everything, weight decay 1e-4. Inputs rgb, xyz = two
  torch.rand tensors (seed 0).

Synthetic targets of the tiny cases (`synthetic_targets`; same numbers in Rust):
  splitmix64 from state 19: `state += 0x9E3779B97F4A7C15; z = state; z = (z ^ (z >> 30)) *
  0xBF58476D1CE4E5B9; z = (z ^ (z >> 27)) * 0x94D049BB133111EB; return z ^ (z >> 31)` (u64,
  wrapping), `u() = (next() >> 11) * 2^-53` (f64 in [0, 1)). Identities 0..1873 in 48
  sequences, sequence s = [floor(1873 s / 48), floor(1873 (s + 1) / 48)) (39 or 40 each).
  For image i = 0..B-1 in order: s = next() % 48, k = next() % size(s); then 10 boxes,
  j = 0..9, each drawing in this order w_px = 10 + 25 u(), a = 0.8 + 0.4 u(),
  h_px = min(35, max(10, w_px * a)), cx_px = w_px / 2 + u() (W - w_px), cy_px = h_px / 2 +
  u() (H - h_px); box (cx_px / W, cy_px / H, w_px / W, h_px / H) (normalised cxcywh, W x H =
  480 x 270), class 0, id = first(s) + (k + j) % size(s), and the image's id_classes = all
  identities of s. All arithmetic in f64; 40 boxes in all (num_boxes 40).
  Check values: the first next() is 0xbc4075f2ef431a44; the images' sequences are 36, 39, 6, 3
  and their first ids 1430, 1536, 268, 145; image 0's first box is (0.7727491133627672,
  0.9313729313350404, 0.039771076730627526, 0.05890200424190808). `--print-targets` prints all.

Parameter counts (`--params`, the same as the Rust networks'): paper-3d 60,433,136 (CNN
42,569,344; params.rs's test), tiny-3d 1,411,746 (CNN 964,680; the recipe-trained
assets/tiny-3d checkpoint holds exactly these tensors), tiny-2d 929,406 (CNN 482,340).
`cargo xtask params --preset tiny-3d --num-ids 1873` reports 5,633 fewer: it cannot set the
recipe's flags, and 20 more queries (1,280), the objectness head (65) and the token-content
LayerNorm + Linear (4,288) are those: built with the preset's 10 queries and without those
switches the peer's tiny-3d / tiny-2d count 1,406,113 / 923,773, as `params` does.

Deviations from the Rust network, none in the shapes or the loss: the initial weights (PyTorch's
defaults; the attention projections are Xavier-uniform with zero biases where Burn draws them
Kaiming-uniform like its other Linears, the rest the same distributions), the attention
(nn.MultiheadAttention with one packed in-projection, the same parameter count as Burn's
query / key / value Linears), the random streams (dropout, inputs), and AdamW's epsilon, set to
Burn's 1e-5 (PyTorch's default is 1e-8). Neither side times the input pipeline.
"""
import argparse
import json
import math
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

MASK64 = (1 << 64) - 1
TINY_IDS = 1873
TINY_SEQUENCES = 48


# ----------------------------------------------------------------------------- targets


class SplitMix64:
    def __init__(self, state):
        self.state = state & MASK64

    def next(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        return z ^ (z >> 31)

    def uniform(self):
        return (self.next() >> 11) * 2.0**-53


def sequence_ids(s, num_ids=TINY_IDS, sequences=TINY_SEQUENCES):
    return list(range(num_ids * s // sequences, num_ids * (s + 1) // sequences))


def synthetic_targets(batch, width, height, boxes_per_image=10, seed=19):
    """The tiny cases' targets (module docstring): per image a dict of boxes (normalised
    cxcywh), classes, ids and id_classes."""
    rng = SplitMix64(seed)
    out = []
    for _ in range(batch):
        s = rng.next() % TINY_SEQUENCES
        members = sequence_ids(s)
        k = rng.next() % len(members)
        boxes, ids = [], []
        for j in range(boxes_per_image):
            w = 10.0 + 25.0 * rng.uniform()
            a = 0.8 + 0.4 * rng.uniform()
            h = min(35.0, max(10.0, w * a))
            cx = w / 2.0 + rng.uniform() * (width - w)
            cy = h / 2.0 + rng.uniform() * (height - h)
            boxes.append([cx / width, cy / height, w / width, h / height])
            ids.append(members[(k + j) % len(members)])
        out.append({"sequence": s, "boxes": boxes, "classes": [0] * boxes_per_image, "ids": ids,
                    "id_classes": members})
    return out


def paper_targets(batch):
    """bench_case.rs's targets, the same for every image; ids over all identities."""
    return [{"boxes": [[0.4, 0.4, 0.1, 0.1], [0.7, 0.6, 0.2, 0.1]], "classes": [0, 0],
             "ids": [3, 10], "id_classes": None} for _ in range(batch)]


# ----------------------------------------------------------------------------- network


class FrozenBN(nn.Module):
    """y = x * scale + shift from fixed weight / bias / statistics (frozen_bn.rs). weight and
    bias are parameters without gradients (counted, as PyTorch counts a BatchNorm2d's), the
    statistics buffers; identity statistics, as a fresh network."""

    def __init__(self, c):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(c), requires_grad=False)
        self.bias = nn.Parameter(torch.zeros(c), requires_grad=False)
        self.register_buffer("running_mean", torch.zeros(c))
        self.register_buffer("running_var", torch.ones(c))

    def forward(self, x):
        scale = self.weight * (self.running_var + 1e-5).rsqrt()
        shift = self.bias - self.running_mean * scale
        return x * scale.view(1, -1, 1, 1) + shift.view(1, -1, 1, 1)


def conv(cin, cout, k, stride=1, dilation=1):
    c = nn.Conv2d(cin, cout, k, stride, dilation * (k // 2), dilation=dilation, bias=False)
    nn.init.kaiming_normal_(c.weight, mode="fan_out", nonlinearity="relu")
    return c


class Basic(nn.Module):
    def __init__(self, cin, w, stride, dilation):
        super().__init__()
        self.conv1 = conv(cin, w, 3, stride, dilation)
        self.bn1 = FrozenBN(w)
        self.conv2 = conv(w, w, 3, 1, dilation)
        self.bn2 = FrozenBN(w)
        self.downsample = None
        if stride != 1 or cin != w:
            self.downsample = nn.Sequential(conv(cin, w, 1, stride), FrozenBN(w))

    def forward(self, x):
        idt = x if self.downsample is None else self.downsample(x)
        out = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(out)) + idt)


class ResNet(nn.Module):
    """torchvision's trunk without avgpool / fc (backbone/resnet.rs), basic blocks; output
    stride 16 runs the last stage without its stride, dilated as torchvision does."""

    def __init__(self, layers, width, output_stride=32):
        super().__init__()
        self.conv1 = conv(3, width, 7, 2)
        self.bn1 = FrozenBN(width)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        dilated = {32: 0, 16: 1, 8: 2}[output_stride]
        cin, dilation = width, 1
        for k, n in enumerate(layers):
            w = width << k
            previous = dilation
            if k == 0:
                stride = 1
            elif k >= 4 - dilated:
                dilation *= 2
                stride = 1
            else:
                stride = 2
            blocks = []
            for b in range(n):
                blocks.append(Basic(cin, w, stride if b == 0 else 1, previous if b == 0 else dilation))
                cin = w
            setattr(self, f"layer{k + 1}", nn.Sequential(*blocks))
        self.out_channels = cin

    def forward(self, x):
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


def sine_inv(d, temperature=10000.0):
    f = d // 2
    i = torch.arange(f, dtype=torch.float64)
    return 1.0 / temperature ** (2 * torch.div(i, 2, rounding_mode="floor") / f)


def sine_positions(h, w, d):
    """[h * w, d] DETR sine table (position.rs), 1-based rows / columns, [pos_y, pos_x]."""
    inv = sine_inv(d)
    ys = torch.arange(1, h + 1, dtype=torch.float64).view(h, 1, 1).expand(h, w, 1)
    xs = torch.arange(1, w + 1, dtype=torch.float64).view(1, w, 1).expand(h, w, 1)

    def enc(v):
        a = v * inv
        out = torch.empty_like(a)
        out[..., 0::2] = a[..., 0::2].sin()
        out[..., 1::2] = a[..., 1::2].cos()
        return out

    return torch.cat([enc(ys), enc(xs)], dim=-1).reshape(h * w, d).float()


def sine_encode(points, d):
    """points [..., 2] as (x, y) in 1-based token units -> [..., d] (SinePositionConfig::encode)."""
    inv = sine_inv(d).float()
    even = torch.zeros_like(inv)
    even[0::2] = 1.0

    def axis(v):
        a = v.unsqueeze(-1) * inv
        return a.sin() * even + a.cos() * (1.0 - even)

    return torch.cat([axis(points[..., 1]), axis(points[..., 0])], dim=-1)


class MLP(nn.Module):
    def __init__(self, dims):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x):
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


class TokenContent(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.norm = nn.LayerNorm(d)
        self.proj = nn.Linear(d, d)

    def forward(self, x):
        return self.proj(self.norm(x))


class MotDetr(nn.Module):
    """motdetr.rs's MotDetr (without box refinement, reference points or DETR's positions in
    every layer, which none of the cases uses)."""

    def __init__(self, three_d, layers, width, output_stride, c, heads, ffn, depth, queries,
                 num_ids, dropout=0.1, aux_loss=False, query_selection=False, token_queries=False,
                 box_size_init=None, reid=128, classes=1):
        super().__init__()
        d = 2 * c
        self.d, self.aux_loss = d, aux_loss
        self.rgb_backbone = ResNet(layers, width, output_stride)
        feat = self.rgb_backbone.out_channels
        self.rgb_proj = nn.Conv2d(feat, c if three_d else d, 1)
        self.xyz_backbone = ResNet(layers, width, output_stride) if three_d else None
        self.xyz_proj = nn.Conv2d(feat, c, 1) if three_d else None
        self.encoder = nn.ModuleList(
            nn.TransformerEncoderLayer(d, heads, ffn, dropout, activation="relu", batch_first=True,
                                       norm_first=True) for _ in range(depth))
        self.encoder_norm = nn.LayerNorm(d)
        self.decoder = nn.ModuleList(
            nn.TransformerDecoderLayer(d, heads, ffn, dropout, activation="relu", batch_first=True,
                                       norm_first=True) for _ in range(depth))
        self.decoder_norm = nn.LayerNorm(d)
        self.queries = nn.Parameter(torch.randn(queries, d))
        self.class_head = nn.Linear(d, classes + 1)
        self.bbox = MLP([d, d, d, 4])
        self.reid = MLP([d, d, reid])
        self.id_classifier = nn.Linear(reid, num_ids)
        self.s_det = nn.Parameter(torch.tensor([-1.85]))
        self.s_id = nn.Parameter(torch.tensor([-1.05]))
        self.objectness = nn.Linear(d, 1) if query_selection else None
        self.token_content = TokenContent(d) if token_queries else None
        if box_size_init is not None:
            with torch.no_grad():
                self.bbox.layers[-1].bias[2:] = math.log(box_size_init / (1 - box_size_init))

    def backbones(self):
        return [m for m in (self.rgb_backbone, self.xyz_backbone) if m is not None]

    def features(self, rgb, xyz):
        f = self.rgb_proj(self.rgb_backbone(rgb))
        if self.xyz_backbone is not None:
            f = torch.cat([f, self.xyz_proj(self.xyz_backbone(xyz))], 1)
        return f

    def detect(self, hs, reference):
        raw = self.bbox(hs)
        if reference is not None:
            raw = raw + torch.cat([reference, torch.zeros_like(reference)], -1)
        return self.class_head(hs), raw.sigmoid()

    def forward(self, rgb, xyz):
        f = self.features(rgb, xyz)
        b, d, h, w = f.shape
        tokens = f.flatten(2).transpose(1, 2)
        x = tokens + sine_positions(h, w, d).unsqueeze(0)
        for layer in self.encoder:
            x = layer(x)
        memory = self.encoder_norm(x)
        n = self.queries.shape[0]
        content = self.queries.unsqueeze(0)
        reference, scores = None, None
        if self.objectness is not None:
            scores = self.objectness(memory).squeeze(-1)  # [B, S]
            order = torch.sort(scores.detach(), dim=1, descending=True, stable=True).indices
            s = scores.shape[1]
            best = order[:, torch.arange(n) % s]  # [B, N], best first
            cx = ((best % w).double() + 0.5) / w
            cy = ((best // w).double() + 0.5) / h
            reference = torch.stack([torch.logit(cx), torch.logit(cy)], -1).float()  # [B, N, 2]
            if self.token_content is not None:
                picked = torch.gather(memory, 1, best.unsqueeze(-1).expand(b, n, d))
                content = content + self.token_content(picked)
            scale = torch.tensor([float(w), float(h)])
            queries = content + sine_encode(reference.sigmoid() * scale + 0.5, d)
        else:
            queries = content
        x = queries.expand(b, n, d)
        outputs = []
        for i, layer in enumerate(self.decoder):
            x = layer(x, memory)
            if self.aux_loss or i == len(self.decoder) - 1:
                outputs.append(self.decoder_norm(x))
        hs = outputs[-1]
        layers = [self.detect(o, reference) for o in outputs]
        emb = self.reid(hs)
        return {"layers": layers, "embeddings": emb, "id_logits": self.id_classifier(emb),
                "objectness": scores, "grid": (h, w)}


# ----------------------------------------------------------------------------- loss


def cxcywh_to_xyxy(b):
    cx, cy, w, h = b.unbind(-1)
    return torch.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], -1)


def giou(a, b):
    """GIoU of xyxy boxes, broadcasting over leading dims (box_ops.rs's clamps)."""
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    iw = (torch.minimum(a[..., 2], b[..., 2]) - torch.maximum(a[..., 0], b[..., 0])).clamp(min=0)
    ih = (torch.minimum(a[..., 3], b[..., 3]) - torch.maximum(a[..., 1], b[..., 1])).clamp(min=0)
    inter = iw * ih
    union = (area_a + area_b - inter).clamp(min=1e-12)
    hw = torch.maximum(a[..., 2], b[..., 2]) - torch.minimum(a[..., 0], b[..., 0])
    hh = torch.maximum(a[..., 3], b[..., 3]) - torch.minimum(a[..., 1], b[..., 1])
    hull = (hw * hh).clamp(min=1e-12)
    return inter / union - (hull - union) / hull


@torch.no_grad()
def match(logits, boxes, targets):
    """matcher.rs: per image, cost = -p(class) + L1 + -GIoU (weights 1), Hungarian (scipy),
    pairs sorted by query."""
    probs = logits.softmax(-1)
    out = []
    for i, t in enumerate(targets):
        if not t["boxes"]:
            out.append(([], []))
            continue
        tb = t["tensor_boxes"]
        p = probs[i][:, t["tensor_classes"]]  # [N, T]
        l1 = (boxes[i].unsqueeze(1) - tb.unsqueeze(0)).abs().sum(-1)
        g = giou(cxcywh_to_xyxy(boxes[i]).unsqueeze(1), cxcywh_to_xyxy(tb).unsqueeze(0))
        cost = (-p + l1 - g).double().numpy()
        q, j = linear_sum_assignment(cost)
        out.append((q.tolist(), j.tolist()))
    return out


def detection_terms(logits, boxes, targets, num_boxes, background_weight):
    """CE over all B * N queries (unmatched: background, weighted), L1 and 1 - GIoU over the
    matched pairs / num_boxes (criterion.rs)."""
    b, n, k1 = logits.shape
    matches = match(logits, boxes, targets)
    classes = torch.full((b, n), k1 - 1, dtype=torch.long)
    flat, tgt = [], []
    for i, (q, j) in enumerate(matches):
        for qq, jj in zip(q, j):
            classes[i, qq] = targets[i]["classes"][jj]
            flat.append(i * n + qq)
            tgt.append(targets[i]["boxes"][jj])
    weight = torch.ones(k1)
    weight[-1] = background_weight
    ce = F.cross_entropy(logits.reshape(b * n, k1), classes.reshape(-1), weight=weight)
    if flat:
        pred = boxes.reshape(b * n, 4)[torch.tensor(flat)]
        tgt = torch.tensor(tgt, dtype=torch.float32)
        l1 = (pred - tgt).abs().sum() / num_boxes
        gi = (1.0 - giou(cxcywh_to_xyxy(pred), cxcywh_to_xyxy(tgt))).sum() / num_boxes
    else:
        l1 = gi = logits.sum() * 0.0
    return ce, l1, gi, matches


def objectness_loss(scores, targets, h, w, num_boxes):
    """objectness.rs: sigmoid focal loss (alpha 0.25, gamma 2) against 1 at each box centre's
    token, summed / num_boxes."""
    t = torch.zeros_like(scores)
    for i, tg in enumerate(targets):
        for cx, cy, _, _ in tg["boxes"]:
            t[i, min(int(cx * w), w - 1) + w * min(int(cy * h), h - 1)] = 1.0
    p = scores.sigmoid()
    bce = F.binary_cross_entropy_with_logits(scores, t, reduction="none")
    p_t = p * t + (1 - p) * (1 - t)
    alpha_t = 0.25 * t + 0.75 * (1 - t)
    return (alpha_t * (1 - p_t) ** 2 * bce).sum() / num_boxes


def id_loss(id_logits, targets, matches):
    """Mean CE of the ID classifier over the matched queries (last layer), softmax over the
    image's id_classes when given (others at -1e9)."""
    b, n, k = id_logits.shape
    idx, ids, masks = [], [], []
    for i, (q, j) in enumerate(matches):
        for qq, jj in zip(q, j):
            idx.append(i * n + qq)
            ids.append(targets[i]["ids"][jj])
            masks.append(targets[i].get("tensor_mask"))
    if not idx:
        return id_logits.sum() * 0.0
    logits = id_logits.reshape(b * n, k)[torch.tensor(idx)]
    if masks[0] is not None:
        logits = logits + torch.stack(masks)
    return F.cross_entropy(logits, torch.tensor(ids))


def prepare_targets(targets, num_ids):
    for t in targets:
        t["tensor_boxes"] = torch.tensor(t["boxes"], dtype=torch.float32).reshape(-1, 4)
        t["tensor_classes"] = torch.tensor(t["classes"], dtype=torch.long)
        if t["id_classes"] is not None:
            m = torch.full((num_ids,), -1.0e9)
            m[torch.tensor(t["id_classes"])] = 0.0
            t["tensor_mask"] = m
    return targets


def compute_loss(model, out, targets, background_weight):
    num_boxes = max(1, sum(len(t["boxes"]) for t in targets))
    det = 0.0
    parts = {}
    for k, (logits, boxes) in enumerate(reversed(out["layers"])):
        ce, l1, gi, matches = detection_terms(logits, boxes, targets, num_boxes, background_weight)
        det = det + ce + 5.0 * l1 + 2.0 * gi
        if k == 0:
            last_matches = matches
            parts.update(ce=ce.item(), l1=l1.item(), giou=gi.item())
    if out["objectness"] is not None:
        h, w = out["grid"]
        obj = objectness_loss(out["objectness"], targets, h, w, num_boxes)
        det = det + obj
        parts["objectness"] = obj.item()
    idl = id_loss(out["id_logits"], targets, last_matches)
    s_det, s_id = model.s_det, model.s_id
    total = 0.5 * (torch.exp(-s_det) * det + torch.exp(-s_id) * idl + s_det + s_id)
    parts.update(total=total.item(), det=det.item(), id=idl.item())
    return total.sum(), parts


# ----------------------------------------------------------------------------- cases


def case(name, size=None):
    """(model, optimiser, rgb, xyz, targets, background_weight) for a case; `size` = (W, H)."""
    torch.manual_seed(0)
    if name == "paper-3d":
        w, h = size or (256, 256)
        batch = 2
        model = MotDetr(True, [3, 4, 6, 3], 64, 32, c=128, heads=8, ffn=2048, depth=6, queries=30,
                        num_ids=1000)
        lr, backbone_lr, bg = 1e-4, 1e-5, 1.0
        rgb = torch.rand(batch, 3, h, w)
        xyz = rgb
        targets = paper_targets(batch)
    elif name in ("tiny-3d", "tiny-2d"):
        w, h = size or (480, 270)
        batch = 4
        model = MotDetr(name == "tiny-3d", [1, 1, 1, 1], 20, 16, c=32, heads=4, ffn=128, depth=2,
                        queries=30, num_ids=TINY_IDS, aux_loss=True, query_selection=True,
                        token_queries=True, box_size_init=0.05)
        lr, backbone_lr, bg = 5e-4, 5e-4, 0.1
        rgb = torch.rand(batch, 3, h, w)
        xyz = torch.rand(batch, 3, h, w) if name == "tiny-3d" else None
        targets = synthetic_targets(batch, w, h)
    else:
        raise SystemExit(f"unknown case {name}")
    model.train()
    backbone = {id(p) for m in model.backbones() for p in m.parameters()}
    trainable = [p for p in model.parameters() if p.requires_grad]
    groups = [{"params": [p for p in trainable if id(p) in backbone], "lr": backbone_lr},
              {"params": [p for p in trainable if id(p) not in backbone], "lr": lr}]
    opt = torch.optim.AdamW(groups, lr=lr, betas=(0.9, 0.999), eps=1e-5, weight_decay=1e-4)
    return model, opt, rgb, xyz, prepare_targets(targets, model.id_classifier.out_features), bg, (w, h, batch)


def step(model, opt, rgb, xyz, targets, bg):
    out = model(rgb, xyz)
    loss, parts = compute_loss(model, out, targets, bg)
    if not math.isfinite(parts["total"]):
        raise SystemExit(f"non-finite loss {parts}")
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return parts


def param_counts(model):
    cnn = sum(p.numel() for m in model.backbones() for p in m.parameters())
    total = sum(p.numel() for p in model.parameters())
    return {"cnn": cnn, "transformer": total - cnn, "total": total}


def time_runs(fn, warm, runs):
    for _ in range(warm):
        fn()
    t = []
    for _ in range(max(1, runs)):
        s = time.perf_counter()
        fn()
        t.append((time.perf_counter() - s) * 1e3)
    return statistics.median(t), min(t)


CASES = ["paper-3d", "tiny-3d", "tiny-2d"]


def main():
    ap = argparse.ArgumentParser(
        description="PyTorch peer of the bench-model training steps (see the module docstring).")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--case", action="append", choices=CASES, help="repeat; default all")
    ap.add_argument("--json", action="store_true", help="one JSON object per case")
    ap.add_argument("--params", action="store_true", help="print parameter counts only")
    ap.add_argument("--steps", type=int, default=0, help="train N steps, print the losses")
    ap.add_argument("--size", help="WxH instead of the case's size (with --steps)")
    ap.add_argument("--print-targets", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    size = tuple(int(v) for v in args.size.split("x")) if args.size else None
    if args.print_targets:
        print(json.dumps({"tiny": synthetic_targets(4, *(size or (480, 270))),
                          "paper-3d": paper_targets(2)}))
        return
    for name in args.case or CASES:
        model, opt, rgb, xyz, targets, bg, (w, h, batch) = case(name, size)
        if args.params:
            print(json.dumps({"case": name, **param_counts(model)}))
            continue
        if args.steps:
            for k in range(args.steps):
                s = time.perf_counter()
                p = step(model, opt, rgb, xyz, targets, bg)
                p = {key: round(v, 4) for key, v in p.items()}
                p["ms"] = round((time.perf_counter() - s) * 1e3)
                print(json.dumps({"case": name, "step": k, **p}))
                sys.stdout.flush()
            continue
        med, fastest = time_runs(lambda: step(model, opt, rgb, xyz, targets, bg), args.warmup, args.runs)
        if args.json:
            print(json.dumps({"case": name, "batch": batch, "width": w, "height": h,
                              "threads": args.threads, "runs": args.runs, "warmup": args.warmup,
                              "median_ms": round(med, 1), "min_ms": round(fastest, 1)}))
        else:
            print(f"torch {name} train step batch {batch} {w}x{h}: {med:.1f} ms (min {fastest:.1f} ms)")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
