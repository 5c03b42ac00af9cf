#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Trains a detector and exports it for perception/'s ONNX detector adapter:
divers and robots (OnnxDetector) or, with --classes=gestures, the signers'
hands named by gesture (pipeline B, DetectorGestureRecognizer).

Run with Debian's interpreter, which has python3-torch, python3-onnx,
python3-numpy and python3-opencv:

  /usr/bin/python3 training/train_diver.py --arch=compact \\
      --train=sim:/data/sim/train --val=sim:/data/sim/val \\
      --epochs=12 --out=models/diver-compact
  /usr/bin/python3 training/train_diver.py --classes=gestures --input=320x256 \\
      --train=sim:/data/gesture/train --val=sim:/data/gesture/val \\
      --max_minutes=35 --out=models/gesture-detector

With --classes=gestures a sim frame's labels are its hands with at least
datasets.MIN_HAND_PIXELS visible pixels, transition frames included (their
hands show the random shape they are labelled with: datasets.read_sim_hands);
horizontal flips swap "left" and "right"; the val figure is per hand (the
right gesture on a box of IoU >= 0.5).

Data sources (repeatable): sim:DIR (diverlink-synth dataset folders),
yolo:IMAGES,LABELS,NAMES (YOLO txt, e.g. VDD-C) and coco:INSTANCES.json,IMAGES.
The sim's test seeds are never read here: pass train and val folders only.

The output folder gets model.onnx, model.textproto (the description the C++
detector reads), reference.yml (an input and PyTorch's outputs, for the
C++ equivalence test), metrics.json (val figures per epoch and the chosen
score threshold) and weights.pt (PyTorch's state dict, to fine-tune from).
"""

import argparse
import json
import math
import os
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import datasets  # noqa: E402
import export  # noqa: E402
import models  # noqa: E402
from train_gesture import GESTURES, MIRRORED  # noqa: E402

# Class order of the networks' outputs.
PAPER_CLASSES = ("diver", "robot", "background")
GRID_CLASSES = ("diver", "robot")
# --classes: the centre grid's classes, the sim reader of their boxes and
# what a horizontal flip makes of each class index.
CLASS_SETS = {
    "divers": (GRID_CLASSES, datasets.read_sim, {}),
    "gestures": (GESTURES, datasets.read_sim_hands, {**MIRRORED, **{b: a for a, b in MIRRORED.items()}}),
}


def load_samples(specs, read_sim=datasets.read_sim):
    try:
        return datasets.read_sources(specs, read_sim)
    except ValueError as e:
        raise SystemExit(str(e)) from e


def preprocess(bgr, size):
    """The C++ detector's preprocessing (OnnxDetector): area resize, RGB."""
    return cv2.cvtColor(cv2.resize(bgr, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)


def load_images(samples, size, classes=GRID_CLASSES):
    """uint8 (N, H, W, 3) RGB at the network's input size, and the boxes of
    each sample scaled to it (index in `classes`, x0, y0, x1, y1)."""
    images = np.empty((len(samples), size[1], size[0], 3), np.uint8)
    boxes = []
    for i, s in enumerate(samples):
        bgr = cv2.imread(s.image, cv2.IMREAD_COLOR)
        if bgr is None:
            raise SystemExit(f"{s.image}: cannot read the image")
        images[i] = preprocess(bgr, size)
        sx, sy = size[0] / bgr.shape[1], size[1] / bgr.shape[0]
        boxes.append([(classes.index(b.name), b.x_min * sx, b.y_min * sy, b.x_max * sx, b.y_max * sy)
                      for b in s.boxes if b.name in classes])
    return images, boxes


# --haze: the share of its contrast a veiled image keeps, drawn uniformly.
HAZE_KEEP = (0.35, 1.0)


def augment(images, boxes, rng, size, mirrored=None, haze=0.0):
    """Random horizontal flips (class c becomes mirrored.get(c, c)),
    brightness/contrast jitter and, with probability `haze`, a veil: the
    image blended towards its own mean colour, keeping HAZE_KEEP of its
    contrast, as a diver farther away or in more turbid water loses its
    light to the water's."""
    mirrored = mirrored or {}
    images = images.astype(np.float32)
    out_boxes = []
    for i in range(len(images)):
        b = boxes[i]
        if rng.random() < 0.5:
            images[i] = images[i, :, ::-1]
            b = [(mirrored.get(c, c), size[0] - x1, y0, size[0] - x0, y1) for c, x0, y0, x1, y1 in b]
        if haze and rng.random() < haze:
            keep = rng.uniform(*HAZE_KEEP)
            images[i] = images[i] * keep + images[i].mean(axis=(0, 1)) * (1 - keep)
        gain, bias = rng.uniform(0.8, 1.2), rng.uniform(-20, 20)
        images[i] = np.clip(images[i] * gain + bias, 0, 255)
        out_boxes.append(b)
    return images, out_boxes


def to_blob(images):
    return torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0)


# --- The compact model: centre-grid targets, loss and decoding. -------------

def grid_targets(boxes, grid, stride, num_classes=len(GRID_CLASSES)):
    """Heat maps (N, C, H, W) with a Gaussian at each box centre, box targets
    (N, 4, H, W) and their mask (N, H, W) at the centre cells."""
    n, (gw, gh) = len(boxes), grid
    heat = np.zeros((n, num_classes, gh, gw), np.float32)
    target = np.zeros((n, 4, gh, gw), np.float32)
    mask = np.zeros((n, gh, gw), np.float32)
    ys, xs = np.mgrid[0:gh, 0:gw].astype(np.float32)
    for i, image_boxes in enumerate(boxes):
        for c, x0, y0, x1, y1 in image_boxes:
            w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
            cx, cy = (x0 + x1) / 2 / stride, (y0 + y1) / 2 / stride
            col, row = min(int(cx), gw - 1), min(int(cy), gh - 1)
            sx, sy = max(w / stride / 6, 0.5), max(h / stride / 6, 0.5)
            g = np.exp(-((xs - col) ** 2 / (2 * sx * sx) + (ys - row) ** 2 / (2 * sy * sy)))
            heat[i, c] = np.maximum(heat[i, c], g)
            heat[i, c, row, col] = 1.0
            target[i, :, row, col] = (cx - col, cy - row, math.log(w), math.log(h))
            mask[i, row, col] = 1.0
    return torch.from_numpy(heat), torch.from_numpy(target), torch.from_numpy(mask)


def grid_loss(outputs, boxes, model):
    centres, box_out = outputs
    grid = (centres.shape[3], centres.shape[2])
    heat, target, mask = grid_targets(boxes, grid, model.stride, model.num_classes)
    p = torch.sigmoid(centres).clamp(1e-4, 1 - 1e-4)
    pos = heat.eq(1).float()
    # CenterNet's penalty-reduced focal loss.
    focal = -(pos * (1 - p) ** 2 * torch.log(p) +
              (1 - pos) * (1 - heat) ** 4 * p ** 2 * torch.log(1 - p)).sum()
    num = max(pos.sum().item(), 1.0)
    m = mask.unsqueeze(1)
    offset = (torch.abs(torch.sigmoid(box_out[:, :2]) - target[:, :2]) * m).sum()
    size = (torch.abs(box_out[:, 2:] - target[:, 2:]) * m).sum()
    return (focal + offset + size) / num


def decode_grid(centres, box_out, stride, threshold):
    """The best box of each class per image (the C++ decoder's rule with
    nms_iou = 0): [(class, score, x0, y0, x1, y1) ...] per image."""
    p = torch.sigmoid(centres)
    n, c, gh, gw = p.shape
    results = []
    for i in range(n):
        found = []
        for k in range(c):
            score, idx = p[i, k].flatten().max(0)
            if score.item() < threshold:
                continue
            row, col = divmod(idx.item(), gw)
            dx, dy = torch.sigmoid(box_out[i, :2, row, col]).tolist()
            w, h = torch.exp(box_out[i, 2:, row, col]).tolist()
            cx, cy = (col + dx) * stride, (row + dy) * stride
            found.append((k, score.item(), cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
        results.append(found)
    return results


def decode_peaks(centres, box_out, stride, threshold, nms_iou=0.3):
    """Every 3x3 peak of each class's centre map at or above `threshold`,
    suppressed per class (the C++ CENTER_GRID decoder's rule):
    [(class, score, x0, y0, x1, y1) ...] per image."""
    p = torch.sigmoid(centres)
    peaks = (p == F.max_pool2d(p, 3, 1, 1)) & (p >= threshold)
    results = []
    for i in range(len(p)):
        found = []
        for k, row, col in peaks[i].nonzero().tolist():
            dx, dy = torch.sigmoid(box_out[i, :2, row, col]).tolist()
            w, h = torch.exp(box_out[i, 2:, row, col].clamp(max=20)).tolist()
            cx, cy = (col + dx) * stride, (row + dy) * stride
            found.append((k, p[i, k, row, col].item(), cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))
        found.sort(key=lambda f: -f[1])
        kept = []
        for f in found:
            if all(k[0] != f[0] or datasets.iou(k[2:], f[2:]) <= nms_iou for k in kept):
                kept.append(f)
        results.append(kept)
    return results


def hand_metrics(predictions, boxes):
    """Per labelled hand: correct when a detection of its class has IoU >=
    0.5 with it; spurious: detections that match no hand of their class,
    per frame."""
    hands = correct = spurious = 0
    for found, image_boxes in zip(predictions, boxes):
        used = set()
        for c, *box in image_boxes:
            hands += 1
            match = next((j for j, f in enumerate(found)
                          if j not in used and f[0] == c and datasets.iou(f[2:], box) >= 0.5), None)
            if match is not None:
                used.add(match)
                correct += 1
        spurious += len(found) - len(used)
    return {"hands": hands, "hand_accuracy": correct / max(hands, 1),
            "spurious_per_frame": spurious / max(len(boxes), 1), "frames": len(boxes)}


# --- The paper's model: one object per image. --------------------------------

def paper_targets(boxes, size):
    labels, target = [], np.zeros((len(boxes), 4), np.float32)
    for i, image_boxes in enumerate(boxes):
        divers = [b for b in image_boxes if b[0] == 0]
        pick = divers or image_boxes
        if not pick:
            labels.append(PAPER_CLASSES.index("background"))
            continue
        c, x0, y0, x1, y1 = max(pick, key=lambda b: (b[3] - b[1]) * (b[4] - b[2]))
        labels.append(c)
        target[i] = (x0 / size[0], y0 / size[1], x1 / size[0], y1 / size[1])
    return torch.tensor(labels), torch.from_numpy(target)


def paper_loss(outputs, boxes, model):
    logits, box_out = outputs
    labels, target = paper_targets(boxes, model.input_size)
    loss = F.cross_entropy(logits, labels)
    obj = labels != PAPER_CLASSES.index("background")
    if obj.any():
        chosen = box_out.view(-1, model.num_classes, 4)[torch.arange(len(labels)), labels]
        loss = loss + F.mse_loss(chosen[obj], target[obj], reduction="sum") / len(labels)
    return loss


def decode_paper(logits, box_out, size, threshold):
    prob = torch.softmax(logits, 1)
    results = []
    for i in range(len(prob)):
        k = int(prob[i].argmax())
        if PAPER_CLASSES[k] == "background" or prob[i, k] < threshold:
            results.append([])
            continue
        x0, y0, x1, y1 = box_out[i].view(-1, 4)[k].tolist()
        results.append([(k, prob[i, k].item(), x0 * size[0], y0 * size[1], x1 * size[0], y1 * size[1])])
    return results


# --- Evaluation (../shared/spec/metrics.md: IoU >= 0.5). ---------------------

def diver_metrics(predictions, boxes):
    """Positive / missed / wrong over frames with a diver, mean IoU over the
    positives, false alarms over frames without one. Predictions and boxes
    are in the same (input) pixels; the best-scoring diver box counts."""
    pos = missed = wrong = alarms = negatives = 0
    ious = []
    for found, image_boxes in zip(predictions, boxes):
        divers = [b[1:] for b in image_boxes if b[0] == 0]
        best = max((f for f in found if f[0] == 0), key=lambda f: f[1], default=None)
        if not divers:
            negatives += 1
            alarms += best is not None
            continue
        if best is None:
            missed += 1
            continue
        overlap = max(datasets.iou(best[2:], d) for d in divers)
        if overlap >= 0.5:
            pos += 1
            ious.append(overlap)
        else:
            wrong += 1
    frames = max(pos + missed + wrong, 1)
    return {"positive": pos / frames, "missed": missed / frames, "wrong": wrong / frames,
            "mean_iou_positive": float(np.mean(ious)) if ious else 0.0,
            "false_alarms": alarms / max(negatives, 1), "frames": pos + missed + wrong,
            "negative_frames": negatives}


def predict(model, images, threshold, batch=64, peaks=False):
    """Decoded boxes per image: the best per class, or with `peaks` every
    peak (the gesture detector's two hands may be of one class)."""
    model.eval()
    results = []
    with torch.no_grad():
        for start in range(0, len(images), batch):
            out = model(to_blob(images[start:start + batch]))
            if peaks:
                results += decode_peaks(*out, model.stride, threshold)
            elif isinstance(model, models.CompactNet):
                results += decode_grid(*out, model.stride, threshold)
            else:
                results += decode_paper(*out, model.input_size, threshold)
    model.train()
    return results


def choose_hand_threshold(model, images, boxes):
    """The gesture detector's threshold: the most correct hands minus a
    tenth of the spurious boxes per frame on val."""
    found = predict(model, images, 0.2, peaks=True)
    best = None
    for t in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7):
        m = hand_metrics([[f for f in image if f[1] >= t] for image in found], boxes)
        value = m["hand_accuracy"] - 0.1 * m["spurious_per_frame"]
        if best is None or value > best[0]:
            best = (value, t, m)
    return best[1], best[2]


def choose_threshold(model, images, boxes):
    """The score threshold with the most positive minus ten times the wrong
    and false-alarm rates on val (wrong boxes steer the robot away). The
    grid reaches 0.9: it stopped at 0.7 before, which both earlier models
    chose, and a choice at the grid's edge says nothing of what lies
    beyond it."""
    found = predict(model, images, 0.0)  # Every best box, filtered below.
    best = None
    for t in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9):
        m = diver_metrics([[f for f in image if f[1] >= t] for image in found], boxes)
        value = m["positive"] - 10 * (m["wrong"] + m["false_alarms"]) / 2
        if best is None or value > best[0]:
            best = (value, t, m)
    return best[1], best[2]


# --- Export. -----------------------------------------------------------------

def write_description(model, path, threshold, classes=GRID_CLASSES, name=None):
    w, h = model.input_size
    grid = isinstance(model, models.CompactNet)
    classes = classes if grid else PAPER_CLASSES
    outputs = ("centres", "boxes") if grid else ("logits", "boxes")
    lines = [
        "# SPDX-License-Identifier: Apache-2.0",
        "# Written by training/train_diver.py; schema: perception/detector_model.proto.",
        f'name: "{name or ("diver-compact" if grid else "diver-paper")}"',
        'onnx_file: "model.onnx"',
        f"input_width: {w}",
        f"input_height: {h}",
        "channel_order: CHANNEL_ORDER_RGB",
        *["mean: 0" for _ in range(3)],
        *[f"scale: {1 / 255.0:.9g}" for _ in range(3)],
        *[f'class_names: "{c}"' for c in classes],
        f"layout: {'OUTPUT_LAYOUT_CENTER_GRID' if grid else 'OUTPUT_LAYOUT_CLASSIFY_REGRESS'}",
        *[f'output_names: "{o}"' for o in outputs],
        f"score_threshold: {threshold}",
        ("nms_iou: 0.3" if classes == GESTURES else "nms_iou: 0.4") if grid else "nms_iou: 0",
    ]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", choices=sorted(models.ARCHITECTURES), default="compact")
    ap.add_argument("--classes", choices=sorted(CLASS_SETS), default="divers",
                    help="divers (diver, robot) or gestures (the ten, on the signers' hands; compact only)")
    ap.add_argument("--input", default="", help="compact: input WxH (multiples of 16), e.g. 320x256")
    ap.add_argument("--frame_step", type=int, default=1, help="use every Nth frame of each set")
    ap.add_argument("--max_minutes", type=float, default=0,
                    help="stop training after this long; the learning rate then follows the clock "
                    "(10 %% warm-up, cosine decay) instead of the step count")
    ap.add_argument("--train", action="append", required=True, help="data source (repeatable)")
    ap.add_argument("--val", action="append", required=True, help="data source (repeatable)")
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=None,
                    help="default: 1e-3 RMSProp for paper (the paper's), 2e-3 Adam for compact")
    ap.add_argument("--max_steps", type=int, default=0, help="stop after this many steps (smoke runs)")
    ap.add_argument("--max_samples", type=int, default=0, help="use only the first N samples of each set")
    ap.add_argument("--init", default="",
                    help="start from this state dict (weights.pt of an earlier run, same architecture) "
                    "or, when it ends in .onnx, from that export of the same architecture "
                    "(export.init_from_onnx: batch norm recalibrated on 512 random train images)")
    ap.add_argument("--haze", type=float, default=0.0,
                    help="the share of training images veiled towards their mean colour (augment())")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no_weights", action="store_true",
                    help="skip weights.pt (the paper model's is 380 MB)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    if not 0 <= args.haze <= 1:
        raise SystemExit(f"--haze={args.haze}: want a share in [0, 1]")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    rng = np.random.default_rng(args.seed)
    classes, read_sim, mirrored = CLASS_SETS[args.classes]
    gestures = args.classes == "gestures"
    if args.arch == "paper":
        if gestures or args.input:
            raise SystemExit("--classes=gestures and --input are for --arch=compact")
        model = models.PaperNet()
    else:
        input_size = tuple(int(v) for v in args.input.split("x")) if args.input else None
        if input_size and (len(input_size) != 2 or any(v <= 0 or v % 16 for v in input_size)):
            raise SystemExit(f"--input={args.input}: want WxH, multiples of 16")
        model = models.CompactNet(len(classes), input_size)
    if args.init and not args.init.endswith(".onnx"):
        model.load_state_dict(torch.load(args.init, map_location="cpu"))
    size = model.input_size

    train, val = load_samples(args.train, read_sim), load_samples(args.val, read_sim)
    train, val = train[::args.frame_step], val[::args.frame_step]
    if args.max_samples:
        train, val = train[:args.max_samples], val[:args.max_samples]
    if not train or not val:
        raise SystemExit("no training or validation samples")
    t0 = time.time()
    train_images, train_boxes = load_images(train, size, classes)
    val_images, val_boxes = load_images(val, size, classes)
    print(f"{len(train)} train / {len(val)} val images at {size[0]}x{size[1]} "
          f"loaded in {time.time() - t0:.0f} s", flush=True)
    if args.init.endswith(".onnx"):
        calibration = train_images[rng.permutation(len(train))[:512]]
        export.init_from_onnx(model, args.init, (to_blob(calibration[i:i + 64])
                                                 for i in range(0, len(calibration), 64)))

    if args.arch == "paper":
        opt = torch.optim.RMSprop(model.parameters(), lr=args.lr or 1e-3)
        loss_fn = paper_loss
    else:
        opt = torch.optim.Adam(model.parameters(), lr=args.lr or 2e-3)
        loss_fn = grid_loss
    steps_per_epoch = math.ceil(len(train) / args.batch)
    total_steps = args.max_steps or args.epochs * steps_per_epoch
    max_lr = opt.param_groups[0]["lr"]
    if args.max_minutes:
        budget, started = args.max_minutes * 60, time.time()

        class ClockSchedule:
            def step(self):
                f = min((time.time() - started) / budget, 1.0)
                lr = max_lr * (f / 0.1 if f < 0.1 else 0.5 * (1 + math.cos(math.pi * (f - 0.1) / 0.9)))
                for g in opt.param_groups:
                    g["lr"] = max(lr, max_lr * 1e-3)
        sched = ClockSchedule()
        sched.step()
    else:
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=max_lr, total_steps=total_steps, pct_start=0.1)
    out_of_time = False
    os.makedirs(args.out, exist_ok=True)
    history, step = [], 0
    for epoch in range(args.epochs):
        order = rng.permutation(len(train))
        t0, losses = time.time(), []
        for start in range(0, len(order), args.batch):
            idx = order[start:start + args.batch]
            images, boxes = augment(train_images[idx], [train_boxes[i] for i in idx], rng, size, mirrored,
                                    args.haze)
            loss = loss_fn(model(torch.from_numpy(images.transpose(0, 3, 1, 2).copy() / 255.0)), boxes, model)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
            step += 1
            if not math.isfinite(losses[-1]):
                raise SystemExit(f"epoch {epoch} step {step}: loss is {losses[-1]}")
            out_of_time = bool(args.max_minutes) and time.time() - started >= budget
            if step >= total_steps or out_of_time:
                break
        m = (hand_metrics(predict(model, val_images, 0.5, peaks=True), val_boxes) if gestures
             else diver_metrics(predict(model, val_images, 0.5), val_boxes))
        history.append({"epoch": epoch, "loss": float(np.mean(losses)), "val_at_0.5": m,
                        "seconds": time.time() - t0})
        print(json.dumps(history[-1]), flush=True)
        if step >= total_steps or out_of_time:
            break

    threshold, val_metrics = (choose_hand_threshold if gestures else choose_threshold)(
        model, val_images, val_boxes)
    if not args.no_weights:
        torch.save(model.state_dict(), os.path.join(args.out, "weights.pt"))
    names = ("centres", "boxes") if args.arch == "compact" else ("logits", "boxes")
    export.export_onnx(model, os.path.join(args.out, "model.onnx"), names)
    write_description(model, os.path.join(args.out, "model.textproto"), threshold, classes,
                      "gesture-detector" if gestures else None)
    export.write_reference(model, os.path.join(args.out, "reference.yml"), val_images[0], to_blob)
    macs, params = models.count_macs_and_params(model)
    with open(os.path.join(args.out, "metrics.json"), "w") as f:
        json.dump({"arch": args.arch, "classes": args.classes, "input": list(size),
                   "command": " ".join(sys.argv), "seed": args.seed,
                   "train_images": len(train), "val_images": len(val), "steps": step,
                   "macs": macs, "params": params, "score_threshold": threshold,
                   "val": val_metrics, "history": history}, f, indent=1)
    print(json.dumps({"threshold": threshold, "val": val_metrics, "macs": macs, "params": params}))


if __name__ == "__main__":
    main()
