#!/usr/bin/env python3
"""Train graspd's small sim detector and export it as a YOLOv8-layout ONNX model.

The data set comes from the project's own renderer, already letterboxed to the network
input (same resampling as the detector's pre-processing):

    graspd render --config config/sim.toml --out DATA --count 2500 --format ppm \
        --letterbox 320 --seed 1 --jitter-m 0.05 --jitter-deg 4
    graspd render --config config/sim.toml --out VAL --count 200 --format ppm \
        --letterbox 320 --seed 2
    python3 tools/train_detector.py --train DATA --val VAL --out models/sim_detector.onnx

Labels: `CLASS CX CY W H IGNORE` per line, normalized by the image size.

Model: a ~0.25 M-parameter anchor-free detector (plain PyTorch, no third-party detection
code): a strided conv backbone, a light top-down fusion, heads at strides 8 and 16 that
predict per cell the distances (l, t, r, b) to the box edges (softplus, in strides) and
one logit per class. Positives: cells whose centre lies inside a labelled box and within
2.5 strides of its centre, at the level(s) matching the box size; focal loss on the
classes, GIoU loss on the boxes, normalized by the number of positives.

Export: output `[1, 4 + classes, anchors]` with (cx, cy, w, h) in input pixels and
sigmoid class scores — the YOLOv8 ONNX layout graspd's decoder reads.
"""

import argparse
import glob
import json
import os
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

CLASSES = ["orange", "bottle", "bowl"]
STRIDES = (8, 16)


def read_ppm(path):
    with open(path, "rb") as f:
        data = f.read()
    # Header: P6 <ws> W <ws> H <ws> 255 <single ws>
    parts = data.split(maxsplit=4)
    if parts[0] != b"P6":
        raise ValueError(f"{path}: not a P6 PPM")
    w, h, maxval = int(parts[1]), int(parts[2]), int(parts[3])
    if maxval != 255:
        raise ValueError(f"{path}: maxval {maxval}")
    pixels = parts[4][: w * h * 3]
    return np.frombuffer(pixels, dtype=np.uint8).reshape(h, w, 3)


def load_set(folder):
    images, labels = [], []
    for path in sorted(glob.glob(os.path.join(folder, "images", "*.ppm"))):
        stem = os.path.splitext(os.path.basename(path))[0]
        img = read_ppm(path)
        h, w = img.shape[:2]
        rows = []
        with open(os.path.join(folder, "labels", stem + ".txt")) as f:
            for line in f:
                v = line.split()
                if len(v) < 5:
                    continue
                c, cx, cy, bw, bh = int(v[0]), *map(float, v[1:5])
                ignore = int(v[5]) if len(v) > 5 else 0
                rows.append([c, (cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h, ignore])
        images.append(img)
        labels.append(np.array(rows, dtype=np.float32).reshape(-1, 6))
    return np.stack(images), labels


def conv(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.SiLU())


class Block(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a = conv(c, c)
        self.b = conv(c, c)

    def forward(self, x):
        return x + self.b(self.a(x))


class Detector(nn.Module):
    def __init__(self, nc=len(CLASSES)):
        super().__init__()
        self.nc = nc
        self.stem = nn.Sequential(conv(3, 16, 2), conv(16, 24, 2))  # /4
        self.s8 = nn.Sequential(conv(24, 40, 2), Block(40))  # /8
        self.s16 = nn.Sequential(conv(40, 64, 2), Block(64))  # /16
        self.s32 = nn.Sequential(conv(64, 96, 2), Block(96))  # /32
        self.lat16 = nn.Conv2d(96, 64, 1)
        self.lat8 = nn.Conv2d(64, 40, 1)
        self.head8 = conv(40, 40)
        self.head16 = conv(64, 48)
        self.box8 = nn.Conv2d(40, 4, 1)
        self.cls8 = nn.Conv2d(40, nc, 1)
        self.box16 = nn.Conv2d(48, 4, 1)
        self.cls16 = nn.Conv2d(48, nc, 1)
        for m in (self.cls8, self.cls16):
            nn.init.constant_(m.bias, -4.6)  # prior 0.01

    def raw(self, x):
        x = self.stem(x)
        f8 = self.s8(x)
        f16 = self.s16(f8)
        f32 = self.s32(f16)
        f16 = f16 + F.interpolate(self.lat16(f32), size=f16.shape[-2:], mode="nearest")
        f8 = f8 + F.interpolate(self.lat8(f16), size=f8.shape[-2:], mode="nearest")
        h8, h16 = self.head8(f8), self.head16(f16)
        return [(self.box8(h8), self.cls8(h8)), (self.box16(h16), self.cls16(h16))]


def grids(size, device):
    out = []
    for s in STRIDES:
        n = size // s
        ys, xs = torch.meshgrid(torch.arange(n, device=device), torch.arange(n, device=device), indexing="ij")
        centres = torch.stack([(xs.flatten() + 0.5) * s, (ys.flatten() + 0.5) * s], 1).float()
        out.append((centres, torch.full((n * n,), float(s), device=device)))
    return out


def flatten(raw):
    """[(box [B,4,h,w], cls [B,C,h,w])] -> ltrb [B,A,4] (strides), logits [B,A,C]."""
    boxes = torch.cat([b.flatten(2).transpose(1, 2) for b, _ in raw], 1)
    logits = torch.cat([c.flatten(2).transpose(1, 2) for _, c in raw], 1)
    return boxes, logits


def decode_boxes(ltrb, centres, strides):
    d = F.softplus(ltrb) * strides[None, :, None]
    x0 = centres[None, :, 0] - d[..., 0]
    y0 = centres[None, :, 1] - d[..., 1]
    x1 = centres[None, :, 0] + d[..., 2]
    y1 = centres[None, :, 1] + d[..., 3]
    return torch.stack([x0, y0, x1, y1], -1)


class Export(nn.Module):
    """The ONNX graph: [1, 4 + C, A] with (cx, cy, w, h) px and sigmoid scores."""

    def __init__(self, model, size):
        super().__init__()
        self.model = model
        g = grids(size, "cpu")
        self.register_buffer("centres", torch.cat([c for c, _ in g]))
        self.register_buffer("strides", torch.cat([s for _, s in g]))

    def forward(self, x):
        ltrb, logits = flatten(self.model.raw(x))
        b = decode_boxes(ltrb, self.centres, self.strides)
        cxcywh = torch.stack(
            [(b[..., 0] + b[..., 2]) / 2, (b[..., 1] + b[..., 3]) / 2, b[..., 2] - b[..., 0], b[..., 3] - b[..., 1]], -1
        )
        return torch.cat([cxcywh, torch.sigmoid(logits)], -1).transpose(1, 2)


def assign(labels, centres, strides):
    """Per anchor: target class (-1 none), box (4), ignore mask."""
    a = centres.shape[0]
    cls = torch.full((a,), -1, dtype=torch.long)
    box = torch.zeros((a, 4))
    ignore = torch.zeros((a,), dtype=torch.bool)
    best_area = torch.full((a,), float("inf"))
    for row in labels:
        c, x0, y0, x1, y1, ign = row.tolist()
        inside = (centres[:, 0] > x0) & (centres[:, 0] < x1) & (centres[:, 1] > y0) & (centres[:, 1] < y1)
        if ign:
            ignore |= inside
            continue
        size = max(x1 - x0, y1 - y0)
        lo = torch.where(strides == 8, 0.0, 28.0)
        hi = torch.where(strides == 8, 72.0, 1e9)
        level_ok = (size >= lo) & (size <= hi)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        near = ((centres[:, 0] - cx).abs() < 2.5 * strides) & ((centres[:, 1] - cy).abs() < 2.5 * strides)
        pos = inside & near & level_ok
        if not pos.any():
            # Tiny box: take the nearest cell of the finest level.
            d = (centres[:, 0] - cx) ** 2 + (centres[:, 1] - cy) ** 2 + (strides != 8) * 1e9
            pos = torch.zeros_like(pos)
            pos[d.argmin()] = True
        area = (x1 - x0) * (y1 - y0)
        take = pos & (area < best_area)
        cls[take] = int(c)
        box[take] = torch.tensor([x0, y0, x1, y1])
        best_area[take] = area
    return cls, box, ignore & (cls < 0)


def giou_loss(p, t):
    ix0, iy0 = torch.max(p[:, 0], t[:, 0]), torch.max(p[:, 1], t[:, 1])
    ix1, iy1 = torch.min(p[:, 2], t[:, 2]), torch.min(p[:, 3], t[:, 3])
    inter = (ix1 - ix0).clamp(min=0) * (iy1 - iy0).clamp(min=0)
    ap = (p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1])
    at = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1])
    union = ap + at - inter + 1e-7
    iou = inter / union
    ex0, ey0 = torch.min(p[:, 0], t[:, 0]), torch.min(p[:, 1], t[:, 1])
    ex1, ey1 = torch.max(p[:, 2], t[:, 2]), torch.max(p[:, 3], t[:, 3])
    enclose = (ex1 - ex0) * (ey1 - ey0) + 1e-7
    return (1 - iou + (enclose - union) / enclose).sum()


def focal(logits, target, valid, alpha=0.25, gamma=2.0):
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    pt = p * target + (1 - p) * (1 - target)
    w = (alpha * target + (1 - alpha) * (1 - target)) * (1 - pt) ** gamma
    return (ce * w * valid[..., None]).sum()


def iou(a, b):
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def nms(dets, thr=0.45):
    dets = sorted(dets, key=lambda d: -d[1])
    kept = []
    for d in dets:
        if all(k[0] != d[0] or iou(k[2], d[2]) <= thr for k in kept):
            kept.append(d)
    return kept


def evaluate(export, images, labels, conf, iou_thr=0.5):
    """Recall and precision at IoU 0.5 over a held-out set (ignored labels excepted)."""
    export.eval()
    tp = fp = fn = 0
    with torch.no_grad():
        for i in range(0, len(images), 32):
            x = torch.from_numpy(images[i : i + 32]).permute(0, 3, 1, 2).float() / 255.0
            out = export(x).transpose(1, 2).numpy()
            for k, o in enumerate(out):
                scores = o[:, 4:]
                c = scores.argmax(1)
                s = scores.max(1)
                m = s >= conf
                dets = []
                for (cx, cy, w, h), ci, si in zip(o[m, :4], c[m], s[m]):
                    dets.append((int(ci), float(si), (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)))
                dets = nms(dets)
                gt = labels[i + k]
                used = [False] * len(gt)
                for ci, si, b in dets:
                    best, bj = 0.0, -1
                    for j, g in enumerate(gt):
                        if used[j] or int(g[0]) != ci:
                            continue
                        v = iou(b, g[1:5])
                        if v >= iou_thr and v > best:
                            best, bj = v, j
                    if bj < 0:
                        fp += 1
                    else:
                        used[bj] = True
                        if not gt[bj][5]:
                            tp += 1
                fn += sum(1 for j, g in enumerate(gt) if not g[5] and not used[j])
    recall = tp / max(1, tp + fn)
    precision = tp / max(1, tp + fp)
    return recall, precision, tp, fp, fn


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--minutes", type=float, default=8.0, help="training time budget")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--conf", type=float, default=0.4, help="score threshold for the report")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lr", type=float, default=3e-3, help="peak learning rate")
    ap.add_argument("--init", help="start from these weights (a .pt written by an earlier run)")
    ap.add_argument("--crop", type=int, default=192, help="train on object-centred crops of this size (multiple of 32; 0 = whole images)")
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(args.threads)

    images, labels = load_set(args.train)
    val_images, val_labels = load_set(args.val)
    size = images.shape[1]
    print(f"train {len(images)} images, val {len(val_images)}, input {size}", flush=True)

    model = Detector()
    if args.init:
        model.load_state_dict(torch.load(args.init))
    n_params = sum(p.numel() for p in model.parameters())
    print(f"parameters: {n_params}", flush=True)
    g = grids(size, "cpu")
    centres = torch.cat([c for c, _ in g])
    strides = torch.cat([s for _, s in g])
    targets = [assign(torch.from_numpy(l), centres, strides) for l in labels]

    # Horizontal flip: anchor k of a level maps to the mirrored cell of that level.
    flip_idx = []
    base = 0
    for s_ in STRIDES:
        n = size // s_
        idx = torch.arange(n * n).reshape(n, n).flip(1).flatten()
        flip_idx.append(idx + base)
        base += n * n
    flip_idx = torch.cat(flip_idx)

    # Crops aligned to the coarsest stride (32) so the crop's anchors are a subset of the
    # image's: its targets are the image's, indexed, with boxes shifted by the offset.
    crop = args.crop if 0 < args.crop < size else size
    crop_g = grids(crop, "cpu")
    crop_centres = torch.cat([c for c, _ in crop_g])
    crop_strides = torch.cat([s_ for _, s_ in crop_g])
    offsets = list(range(0, size - crop + 1, 32))
    crop_index = {}
    for oy in offsets:
        for ox in offsets:
            parts, base = [], 0
            for s_ in STRIDES:
                n, m = size // s_, crop // s_
                rows = torch.arange(oy // s_, oy // s_ + m)
                cols = torch.arange(ox // s_, ox // s_ + m)
                parts.append((rows[:, None] * n + cols[None, :]).flatten() + base)
                base += n * n
            crop_index[(ox, oy)] = torch.cat(parts)

    def pick_offset(lab):
        """An offset whose crop holds the centre of a random labelled object."""
        live = [r for r in lab if not r[5]]
        if not live:
            return offsets[np.random.randint(len(offsets))], offsets[np.random.randint(len(offsets))]
        r = live[np.random.randint(len(live))]
        cx, cy = (r[1] + r[3]) / 2, (r[2] + r[4]) / 2
        ok = lambda c: [o for o in offsets if o + 8 <= c <= o + crop - 8] or offsets
        xs, ys = ok(cx), ok(cy)
        return xs[np.random.randint(len(xs))], ys[np.random.randint(len(ys))]

    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=5e-4)
    budget = args.minutes * 60
    start = time.time()
    step = 0
    epoch = 0
    while time.time() - start < budget:
        perm = np.random.permutation(len(images))
        epoch += 1
        for i in range(0, len(perm) - args.batch + 1, args.batch):
            elapsed = time.time() - start
            if elapsed >= budget:
                break
            # Cosine learning rate over the time budget.
            lr = args.lr * 0.5 * (1 + np.cos(np.pi * min(1.0, elapsed / budget)))
            for pg in opt.param_groups:
                pg["lr"] = lr
            idx = perm[i : i + args.batch]
            x = torch.from_numpy(images[idx]).permute(0, 3, 1, 2).float() / 255.0
            # Brightness / contrast jitter.
            x = (x * torch.empty(len(idx), 1, 1, 1).uniform_(0.85, 1.15) + torch.empty(len(idx), 1, 1, 1).uniform_(-0.05, 0.05)).clamp(0, 1)
            cls_t = torch.stack([targets[j][0] for j in idx])
            box_t = torch.stack([targets[j][1] for j in idx])
            ign = torch.stack([targets[j][2] for j in idx])
            flip = torch.rand(len(idx)) < 0.5
            if flip.any():
                x[flip] = x[flip].flip(-1)
                cls_t[flip] = cls_t[flip][:, flip_idx]
                ign[flip] = ign[flip][:, flip_idx]
                b = box_t[flip][:, flip_idx]
                box_t[flip] = torch.stack([size - b[..., 2], b[..., 1], size - b[..., 0], b[..., 3]], -1)
            if crop < size:
                xs, cl, ig, bx = [], [], [], []
                for k, j in enumerate(idx):
                    lab = labels[j].copy()
                    if flip[k]:
                        lab[:, [1, 3]] = size - lab[:, [3, 1]]
                    ox, oy = pick_offset(lab)
                    ci = crop_index[(ox, oy)]
                    xs.append(x[k, :, oy : oy + crop, ox : ox + crop])
                    cl.append(cls_t[k, ci])
                    ig.append(ign[k, ci])
                    bx.append(box_t[k, ci] - torch.tensor([ox, oy, ox, oy], dtype=torch.float32))
                x, cls_t, ign, box_t = torch.stack(xs), torch.stack(cl), torch.stack(ig), torch.stack(bx)
                cen, strd = crop_centres, crop_strides
            else:
                cen, strd = centres, strides
            model.train()
            ltrb, logits = flatten(model.raw(x))
            pos = cls_t >= 0
            npos = max(1, int(pos.sum()))
            onehot = torch.zeros_like(logits)
            onehot[pos] = F.one_hot(cls_t[pos], len(CLASSES)).float()
            valid = (~ign).float()
            l_cls = focal(logits, onehot, valid) / npos
            boxes = decode_boxes(ltrb, cen, strd)
            l_box = giou_loss(boxes[pos], box_t[pos]) / npos
            loss = l_cls + 2.0 * l_box
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            if step % 50 == 0:
                print(f"epoch {epoch} step {step} {elapsed:.0f}s loss {loss.item():.3f} (cls {l_cls.item():.3f} box {l_box.item():.3f}) lr {lr:.2e}", flush=True)

    torch.save(model.state_dict(), os.path.splitext(args.out)[0] + ".pt")
    export = Export(model, size).eval()
    report = {}
    for conf in (0.25, 0.3, 0.4, 0.5):
        r, p, tp, fp, fn = evaluate(export, val_images, val_labels, conf)
        report[str(conf)] = {"recall": r, "precision": p, "tp": tp, "fp": fp, "fn": fn}
        print(f"held-out @conf {conf}: recall {r:.4f} precision {p:.4f} (tp {tp} fp {fp} fn {fn})", flush=True)

    dummy = torch.zeros(1, 3, size, size)
    torch.onnx.export(
        export,
        (dummy,),
        args.out,
        input_names=["images"],
        output_names=["output0"],
        opset_version=18,
        dynamo=True,
        external_data=False,
    )
    info = {
        "classes": CLASSES,
        "input_size": size,
        "parameters": n_params,
        "train_images": len(images),
        "val_images": len(val_images),
        "steps": step,
        "epochs": epoch,
        "minutes": (time.time() - start) / 60,
        "threads": args.threads,
        "initialized_from": args.init,
        "peak_lr": args.lr,
        "crop": crop,
        "held_out_iou50": report,
    }
    with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
        json.dump(info, f, indent=2)
    print(json.dumps(info, indent=2))


if __name__ == "__main__":
    main()
