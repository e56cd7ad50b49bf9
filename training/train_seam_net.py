"""Train the seam network on the rendered scenes and write it as ONNX for cv2.dnn.

Runs in the training venv (training/requirements.txt: PyTorch and ONNX, never needed to run
or test the stack; `make seam-net` makes it and runs both steps):

  .venv-train/bin/python training/train_seam_net.py --data out/seam_net/data.npz
      --out ros2_ws/src/weld_perception/config/seam_net.onnx [--epochs 18] [--seed 7]

The network (``SeamNet``): a small U-Net, three halvings, 3x3 convolutions with batch norm,
the decoder back up to half resolution, one logit per pixel (enlarged x2 in the graph).
Trained on random 128 x 128 crops (flipped and turned by multiples of 90 deg) of the data
file's inputs against its targets, weighted binary cross-entropy (a pixel on the seam weighs
1 + POS_WEIGHT x its target); every tenth scene is held out and its loss printed each epoch.
Seeded, 2 threads, deterministic algorithms: the same data, arguments and PyTorch version
give the same weights. Writes the .onnx and a .json beside it
(what it was trained on, with what, the held-out loss) that weld_perception.seam_net checks.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import pathlib
import sys
import time

import numpy as np
import torch
from torch import nn

NET_SIDE = 320              # must be weld_perception.seam_net.NET_SIDE (the .json says it)
PAD_MULTIPLE = 8
CHANNELS = (8, 16, 32, 48)
CROP = 128                  # [input px] side of a training crop
POS_WEIGHT = 9.0            # extra weight of a pixel on the seam (about 1 % of the pixels)
BATCH = 16
HOLD_OUT_EVERY = 10         # every 10th scene (index 9, 19, ...) is held out, not trained on


def block(c_in: int, c_out: int, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class SeamNet(nn.Module):
    """U-Net: encoder CHANNELS at 1, 1/2, 1/4, 1/8 (the last dilated), decoder back up to 1/2;
    the logit there, enlarged x2 (bilinear) to the input's size. A decoder level at full
    resolution (24 -> 8 channels at 320 x 256) was a third of the forward pass
    (training/README.md)."""

    def __init__(self, c=CHANNELS):
        super().__init__()
        self.e0, self.e1, self.e2 = block(1, c[0]), block(c[0], c[1]), block(c[1], c[2])
        self.e3 = block(c[2], c[3], dilation=2)
        self.pool = nn.MaxPool2d(2)
        self.up = nn.Upsample(scale_factor=2, mode='nearest')
        self.d2, self.d1 = block(c[3] + c[2], c[2]), block(c[2] + c[1], c[1])
        self.head = nn.Conv2d(c[1], 1, 1)
        self.enlarge = nn.Upsample(scale_factor=2, mode='bilinear', align_corners=False)

    def forward(self, x):
        x0 = self.e0(x)
        x1 = self.e1(self.pool(x0))
        x2 = self.e2(self.pool(x1))
        x3 = self.e3(self.pool(x2))
        y = self.d2(torch.cat([self.up(x3), x2], 1))
        y = self.d1(torch.cat([self.up(y), x1], 1))
        return self.enlarge(self.head(y))


def load(path: pathlib.Path) -> tuple[list[np.ndarray], list[np.ndarray], list[str]]:
    data = np.load(path)
    keys = sorted(k[1:] for k in data.files if k.startswith('x'))
    xs = [data['x' + k].astype(np.float32) for k in keys]
    ts = [data['t' + k].astype(np.float32) / 255.0 for k in keys]
    return xs, ts, [str(k) for k in data['kinds']]


def crops(xs, ts, order, rng) -> tuple[torch.Tensor, torch.Tensor]:
    """A batch of random crops (CROP px; smaller images reflected up to it), flipped/turned."""
    bx, bt = [], []
    for i in order:
        x, t = xs[i], ts[i]
        h, w = x.shape
        if h < CROP or w < CROP:
            ph, pw = max(0, CROP - h), max(0, CROP - w)
            x = np.pad(x, ((0, ph), (0, pw)), mode='reflect')
            t = np.pad(t, ((0, ph), (0, pw)), mode='reflect')
            h, w = x.shape
        v, u = rng.integers(0, h - CROP + 1), rng.integers(0, w - CROP + 1)
        cx, ct = x[v:v + CROP, u:u + CROP], t[v:v + CROP, u:u + CROP]
        k = int(rng.integers(4))
        cx, ct = np.rot90(cx, k), np.rot90(ct, k)
        if rng.random() < 0.5:
            cx, ct = cx[:, ::-1], ct[:, ::-1]
        bx.append(np.ascontiguousarray(cx))
        bt.append(np.ascontiguousarray(ct))
    return (torch.from_numpy(np.stack(bx))[:, None], torch.from_numpy(np.stack(bt))[:, None])


def weighted_bce(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    w = 1.0 + POS_WEIGHT * target
    return nn.functional.binary_cross_entropy_with_logits(logit, target, weight=w)


def held_out_loss(model, xs, ts, idx) -> float:
    """Mean weighted BCE over whole held-out images (padded to PAD_MULTIPLE)."""
    model.eval()
    total = 0.0
    with torch.no_grad():
        for i in idx:
            x, t = xs[i], ts[i]
            h, w = x.shape
            ph, pw = (-h) % PAD_MULTIPLE, (-w) % PAD_MULTIPLE
            xp = np.pad(x, ((0, ph), (0, pw)), mode='reflect')
            logit = model(torch.from_numpy(xp)[None, None])[:, :, :h, :w]
            total += weighted_bce(logit, torch.from_numpy(t)[None, None]).item()
    model.train()
    return total / max(len(idx), 1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--data', required=True, help='the .npz of training/seam_net_data.py')
    parser.add_argument('--out', required=True, help='the .onnx to write (.json beside it)')
    parser.add_argument('--epochs', type=int, default=18, help='passes over the scenes')
    parser.add_argument('--crops', type=int, default=3, help='random crops per scene a pass')
    parser.add_argument('--lr', type=float, default=3e-3, help='Adam learning rate (cosine)')
    parser.add_argument('--seed', type=int, default=7, help='seed of weights and crops')
    args = parser.parse_args(argv)
    if args.epochs < 1 or args.crops < 1 or not (0 < args.lr < 1):
        parser.error(f'--epochs {args.epochs} and --crops {args.crops} must be >= 1, --lr '
                     f'{args.lr} in (0, 1)')
    data = pathlib.Path(args.data)
    if not data.is_file():
        parser.error(f'--data {data} does not exist (make it with training/seam_net_data.py)')
    torch.manual_seed(args.seed)
    torch.set_num_threads(2)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)
    xs, ts, kinds = load(data)
    n = len(xs)
    val = np.arange(n) % HOLD_OUT_EVERY == HOLD_OUT_EVERY - 1
    train_idx, val_idx = np.nonzero(~val)[0], np.nonzero(val)[0]
    n_val = len(val_idx)
    model = SeamNet()
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps = args.epochs * math.ceil(len(train_idx) * args.crops / BATCH)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps,
                                                pct_start=0.1)
    print(f'{n} scenes ({len(train_idx)} trained on, {n_val} held out), {params} weights, '
          f'{steps} steps', flush=True)
    history = []
    t0 = time.time()
    for epoch in range(args.epochs):
        order = rng.permutation(np.repeat(train_idx, args.crops))
        losses = []
        for b in range(0, len(order), BATCH):
            bx, bt = crops(xs, ts, order[b:b + BATCH], rng)
            loss = weighted_bce(model(bx), bt)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
        val = held_out_loss(model, xs, ts, val_idx)
        history.append({'epoch': epoch + 1, 'train_loss': round(float(np.mean(losses)), 5),
                        'held_out_loss': round(val, 5)})
        print(f'epoch {epoch + 1}/{args.epochs}: train {np.mean(losses):.4f}, held out '
              f'{val:.4f} ({time.time() - t0:.0f} s)', flush=True)
    model.eval()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, 1, 240, NET_SIDE)
    torch.onnx.export(model, (dummy,), str(out), input_names=['x'], output_names=['logit'],
                      dynamic_axes={'x': {2: 'h', 3: 'w'}, 'logit': {2: 'h', 3: 'w'}},
                      opset_version=13, dynamo=False)
    info = {
        'what': 'weld seam probability per pixel (logit); weld_perception.seam_net',
        'net_side': NET_SIDE, 'pad_multiple': PAD_MULTIPLE, 'channels': list(CHANNELS),
        'decoder': 'to 1/2 resolution, logit enlarged x2 (bilinear)',
        'weights': params, 'crop': CROP, 'pos_weight': POS_WEIGHT, 'batch': BATCH,
        'epochs': args.epochs, 'crops_per_scene': args.crops, 'lr': args.lr,
        'seed': args.seed, 'torch': torch.__version__,
        'data': {'file': data.name, 'sha256': hashlib.sha256(data.read_bytes()).hexdigest(),
                 'scenes': n, 'scene_seed': int(np.load(data)['seed']),
                 'kinds': {k: kinds.count(k) for k in sorted(set(kinds))},
                 'held_out': n_val},
        'history': history, 'train_seconds': round(time.time() - t0, 1),
    }
    out.with_suffix('.json').write_text(json.dumps(info, indent=1) + '\n')
    print(f'wrote {out} ({out.stat().st_size / 1e3:.0f} kB) and {out.with_suffix(".json")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
