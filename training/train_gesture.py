#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Trains the paper's 32x32 hand-gesture CNN (models.GestureNet) and exports
it for perception/'s OnnxClassifier.

Run with Debian's interpreter (python3-torch, -onnx, -numpy, -opencv):

  /usr/bin/python3 training/train_gesture.py \\
      --train=sim:/data/gesture/train --val=sim:/data/gesture/val \\
      --epochs=40 --out=models/gesture-cnn

Data sources (repeatable): sim:DIR (`diverlink-synth dataset --kind=signer`
folders: each signer's hands, datasets.read_sim_hands),
served:RESULTS.jsonl (`diverlink-batch`'s results over such folders: the
boxes the gesture detector gives the CNN to read, named by the truth hands
they overlap, datasets.read_served_hands), yolo:IMAGES,LABELS,NAMES and coco:INSTANCES.json,IMAGES (a lab's own hand
boxes; class names are gestures.md's, e.g. "zero" ... "ok"; boxes of other
classes are ignored). The sim's test seeds are read only by --test, once,
after the model is chosen; nothing is chosen on them.

The crop rule is perception/onnx_classifier.h's CropSquare: the square of
side crop_scale x the box's longest side, centred on the box, the parts
outside the frame replicated from its border; then the description's
preprocessing (area resize to 32x32, RGB, value / 255).

The output folder gets model.onnx (output `probabilities`, [1, 10], after
the soft-max), model.textproto (layout OUTPUT_LAYOUT_CLASSIFIER),
reference.yml (an input and PyTorch's outputs, for the C++ equivalence
test), metrics.json (per-class accuracy and the confusion matrix on val,
and on test when given) and weights.pt.
"""

import argparse
import csv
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

# The class order of ../shared/spec/gestures.md and of the network's output.
GESTURES = ("zero", "one", "two", "three", "four", "five", "left", "right", "pic", "ok")
# A mirrored hand shows the other thumb direction; the other eight classes
# are mirror-invariant.
MIRRORED = {GESTURES.index("left"): GESTURES.index("right"),
            GESTURES.index("right"): GESTURES.index("left")}
# The crop's side over the box's longest side (model.textproto's crop_scale):
# a little context around the hand.
CROP_SCALE = 1.25
# Context kept around each training hand for the jittered crops (in units of
# the box's longest side): room for the largest scale and shift below.
CONTEXT_SCALE = 2.4
JITTER_SHIFT = 0.12          # Centre shift, share of the crop's side.
JITTER_SCALE = (0.8, 1.35)   # Crop side factor (the region selector's boxes
                             # are looser or tighter than the truth).


def crop_square(bgr, box, crop_scale):
    """perception/onnx_classifier.h's CropSquare: `box` = (x, y, w, h) in
    pixels. The side is round(crop_scale * max(w, h)) (at least 1), the
    corner floor(centre - side / 2 + 0.5); pixels outside the image repeat
    its border. Returns (patch, (x0, y0)); ValueError for an empty box or
    one whose square misses the image."""
    x, y, w, h = box
    if not (w > 0 and h > 0) or not crop_scale > 0:
        raise ValueError(f"empty box {box}")
    side = max(1, int(math.floor(crop_scale * max(w, h) + 0.5)))
    x0 = int(math.floor(x + w / 2 - side / 2 + 0.5))
    y0 = int(math.floor(y + h / 2 - side / 2 + 0.5))
    height, width = bgr.shape[:2]
    ix0, iy0 = max(x0, 0), max(y0, 0)
    ix1, iy1 = min(x0 + side, width), min(y0 + side, height)
    if ix0 >= ix1 or iy0 >= iy1:
        raise ValueError(f"box {box} is outside the {width}x{height} image")
    patch = cv2.copyMakeBorder(bgr[iy0:iy1, ix0:ix1], iy0 - y0, y0 + side - iy1,
                               ix0 - x0, x0 + side - ix1, cv2.BORDER_REPLICATE)
    return patch, (x0, y0)


def preprocess(patch_bgr, size=models.GestureNet.input_size):
    """The description's preprocessing up to the scale: area resize, RGB."""
    return cv2.cvtColor(cv2.resize(patch_bgr, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)


def to_blob(images):
    """uint8 (N, H, W, 3) RGB to the network's input: mean 0, scale 1/255."""
    return torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0)


def load_samples(specs):
    try:
        return datasets.read_sources(specs, datasets.read_sim_hands)
    except ValueError as e:
        raise SystemExit(str(e)) from e


def hands(samples):
    """(image path, (x, y, w, h), class index) of every gesture box."""
    out = []
    for s in samples:
        for b in s.boxes:
            if b.name in GESTURES and b.x_max > b.x_min and b.y_max > b.y_min:
                out.append((s.image, (b.x_min, b.y_min, b.x_max - b.x_min, b.y_max - b.y_min),
                            GESTURES.index(b.name)))
    return out


def _frames(items):
    """Reads each image once (items are grouped by image)."""
    path, bgr = None, None
    for item in items:
        if item[0] != path:
            path, bgr = item[0], cv2.imread(item[0], cv2.IMREAD_COLOR)
            if bgr is None:
                raise SystemExit(f"{path}: cannot read the image")
        yield bgr, item


def load_crops(items, crop_scale):
    """The exact served crops: uint8 (N, 32, 32, 3) RGB and labels."""
    images = np.empty((len(items), 32, 32, 3), np.uint8)
    for i, (bgr, (_, box, _)) in enumerate(_frames(items)):
        images[i] = preprocess(crop_square(bgr, box, crop_scale)[0])
    return images, np.array([c for _, _, c in items], np.int64)


def load_context(items):
    """Per hand a BGR patch around it (CONTEXT_SCALE, border replicated as
    in the frame) and the box in the patch's coordinates."""
    patches, boxes = [], []
    for bgr, (_, (x, y, w, h), _) in _frames(items):
        patch, (x0, y0) = crop_square(bgr, (x, y, w, h), CONTEXT_SCALE)
        patches.append(patch)
        boxes.append((x - x0, y - y0, w, h))
    return patches, boxes, np.array([c for _, _, c in items], np.int64)


def augment(patches, boxes, labels, rng, crop_scale):
    """Jittered crops of the training hands, photometric changes, blur and
    mirroring with the left/right swap."""
    n = len(patches)
    images = np.empty((n, 32, 32, 3), np.float32)
    labels = labels.copy()
    for i in range(n):
        x, y, w, h = boxes[i]
        side = max(w, h)
        scale = crop_scale * math.exp(rng.uniform(*np.log(JITTER_SCALE)))
        shift = JITTER_SHIFT * crop_scale * side
        box = (x + rng.uniform(-shift, shift), y + rng.uniform(-shift, shift), w, h)
        crop = preprocess(crop_square(patches[i], box, scale)[0])
        if rng.random() < 0.3:
            crop = cv2.GaussianBlur(crop, (0, 0), rng.uniform(0.4, 1.2))
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
            labels[i] = MIRRORED.get(int(labels[i]), int(labels[i]))
        images[i] = crop
    # Brightness, contrast around the crop's mean, a colour cast, noise.
    mean = images.mean(axis=(1, 2, 3), keepdims=True)
    contrast = rng.uniform(0.6, 1.3, (n, 1, 1, 1))
    gain = rng.uniform(0.6, 1.4, (n, 1, 1, 1)) * rng.uniform(0.8, 1.2, (n, 1, 1, 3))
    bias = rng.uniform(-25, 25, (n, 1, 1, 1))
    images = (mean + (images - mean) * contrast) * gain + bias
    images += rng.normal(0, rng.uniform(0, 4, (n, 1, 1, 1)), images.shape)
    return np.clip(images, 0, 255), labels


def predict(model, images, batch=512):
    model.eval()
    probs = []
    with torch.no_grad():
        for start in range(0, len(images), batch):
            probs.append(torch.softmax(model(to_blob(images[start:start + batch])), 1).numpy())
    model.train()
    return np.concatenate(probs) if probs else np.zeros((0, len(GESTURES)), np.float32)


def accuracy_report(probs, labels):
    """Overall and per-class accuracy, the confusion matrix (rows: truth,
    columns: prediction, in GESTURES order)."""
    pred = probs.argmax(1) if len(probs) else np.zeros(0, np.int64)
    confusion = np.zeros((len(GESTURES), len(GESTURES)), np.int64)
    for t, p in zip(labels, pred):
        confusion[t, p] += 1
    per_class = {g: (float(confusion[k, k] / confusion[k].sum()) if confusion[k].sum() else None)
                 for k, g in enumerate(GESTURES)}
    return {"hands": int(len(labels)), "accuracy": float((pred == labels).mean()) if len(labels) else 0.0,
            "per_class": per_class, "support": {g: int(confusion[k].sum()) for k, g in enumerate(GESTURES)},
            "confusion": confusion.tolist()}


def print_report(title, report):
    print(f"{title}: {report['hands']} hands, accuracy {100 * report['accuracy']:.2f} %")
    print("truth \\ predicted " + " ".join(f"{g[:5]:>5}" for g in GESTURES) + "   acc")
    for k, g in enumerate(GESTURES):
        acc = report["per_class"][g]
        print(f"{g:>17} " + " ".join(f"{v:5d}" for v in report["confusion"][k]) +
              (f" {100 * acc:5.1f}" if acc is not None else "     -"))
    sys.stdout.flush()


def _crop_folder(folder):
    """../shared/data/real/hands-style crops (labels.csv: file,class; rows of
    other classes skipped): each image is one hand as a detector cut it.
    Returns the images (BGR) and their class indices."""
    items = []
    with open(os.path.join(folder, "labels.csv")) as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    for row in rows[1:]:
        if len(row) == 2 and row[1] in GESTURES:
            items.append((os.path.join(folder, row[0]), GESTURES.index(row[1])))
    images = []
    for path, _ in items:
        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise SystemExit(f"{path}: cannot read the image")
        images.append(bgr)
    return images, np.array([c for _, c in items], np.int64)


def read_real_crops(folder):
    """A crop folder's hands as served crops: uint8 (N, 32, 32, 3) RGB and
    labels. The crop is already the hand with its margin: no extra context."""
    crops, labels = _crop_folder(folder)
    images = np.empty((len(crops), 32, 32, 3), np.uint8)
    for i, bgr in enumerate(crops):
        images[i] = preprocess(bgr)
    return images, labels


def load_real_context(folder, crop_scale):
    """A crop folder's hands as training hands: each image is taken as the
    served crop of a square box, so the box is its central 1 / crop_scale;
    augment() jitters around it and repeats the border where a crop reaches
    past the image."""
    patches, labels = _crop_folder(folder)
    if not patches:
        raise SystemExit(f"{folder}/labels.csv: no labelled crops")
    boxes = []
    for bgr in patches:
        height, width = bgr.shape[:2]
        side = min(width, height) / crop_scale
        boxes.append(((width - side) / 2, (height - side) / 2, side, side))
    return patches, boxes, labels


def write_description(path, crop_scale):
    w, h = models.GestureNet.input_size
    lines = [
        "# SPDX-License-Identifier: Apache-2.0",
        "# Written by training/train_gesture.py; schema: perception/detector_model.proto.",
        'name: "gesture-cnn"',
        'onnx_file: "model.onnx"',
        f"input_width: {w}",
        f"input_height: {h}",
        "channel_order: CHANNEL_ORDER_RGB",
        *["mean: 0" for _ in range(3)],
        *[f"scale: {1 / 255.0:.9g}" for _ in range(3)],
        *[f'class_names: "{c}"' for c in GESTURES],
        "layout: OUTPUT_LAYOUT_CLASSIFIER",
        'output_names: "probabilities"',
        f"crop_scale: {crop_scale}",
    ]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", action="append", required=True, help="data source (repeatable)")
    ap.add_argument("--val", action="append", required=True, help="data source (repeatable)")
    ap.add_argument("--test", action="append", default=[],
                    help="sim test split, evaluated once after training (reported, never chosen on)")
    ap.add_argument("--real", default="", help="a labels.csv crop folder, evaluated and reported only")
    ap.add_argument("--train_crops", default="",
                    help="a labels.csv crop folder (e.g. ../shared/data/real/hands) mixed into "
                         "every batch, augmented like the sim's hands")
    ap.add_argument("--crops_share", type=float, default=0.05,
                    help="the share of each batch drawn from --train_crops")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--weight_decay", type=float, default=1e-4)
    ap.add_argument("--max_steps", type=int, default=0, help="stop after this many steps (smoke runs)")
    ap.add_argument("--max_minutes", type=float, default=0,
                    help="a wall-clock budget: the learning rate follows it (warm-up, cosine "
                         "decay to 0) instead of the step count, and training stops when it is spent")
    ap.add_argument("--init", default="",
                    help="start from this state dict (weights.pt of an earlier run) to fine-tune, "
                         "or, when it ends in .onnx, from that export (e.g. the shipped "
                         "models/gesture-cnn/model.onnx; export.init_from_onnx)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    rng = np.random.default_rng(args.seed)
    model = models.GestureNet(len(GESTURES))
    if args.init:
        export.load_weights(model, args.init)

    if not 0 <= args.crops_share < 1:
        raise SystemExit("--crops_share must be in [0, 1)")
    crops = load_real_context(args.train_crops, CROP_SCALE) if args.train_crops else None
    crops_per_batch = int(round(args.crops_share * args.batch)) if crops else 0

    t_start = time.time()
    train_items, val_items = hands(load_samples(args.train)), hands(load_samples(args.val))
    if not train_items or not val_items:
        raise SystemExit("no training or validation hands")
    patches, boxes, train_labels = load_context(train_items)
    val_images, val_labels = load_crops(val_items, CROP_SCALE)
    counts = np.bincount(train_labels, minlength=len(GESTURES))
    print(f"{len(train_items)} train / {len(val_items)} val hands loaded in "
          f"{time.time() - t_start:.0f} s; train per class "
          + ", ".join(f"{g} {c}" for g, c in zip(GESTURES, counts)), flush=True)

    # Rare classes weigh more (inverse square root of their frequency; a
    # mirrored left counts as a right, so the two share their counts).
    mirrored = counts.copy()
    for a, b in MIRRORED.items():
        mirrored[a] = counts[a] + counts[b]
    mirrored[list(MIRRORED)] //= 2
    weights = torch.tensor(np.sqrt(mirrored.mean() / np.maximum(mirrored, 1)), dtype=torch.float32)

    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    steps_per_epoch = math.ceil(len(train_items) / args.batch)
    total_steps = args.max_steps or args.epochs * steps_per_epoch
    if args.max_minutes and not args.max_steps:
        total_steps = 1 << 62  # The clock decides.

    def progress():  # Share of the budget spent, in [0, 1].
        if args.max_minutes:
            return min(1.0, (time.time() - t_train) / (60 * args.max_minutes))
        return min(1.0, step / total_steps)

    def set_lr():  # Linear warm-up over 5 %, then cosine decay to 0.
        p = progress()
        lr = args.lr * (p / 0.05 if p < 0.05 else 0.5 * (1 + math.cos(math.pi * (p - 0.05) / 0.95)))
        for group in opt.param_groups:
            group["lr"] = max(lr, args.lr * 1e-3)
    os.makedirs(args.out, exist_ok=True)
    history, step, best = [], 0, None
    t_train = time.time()
    for epoch in range(args.epochs):
        order = rng.permutation(len(train_items))
        t0, losses = time.time(), []
        for start in range(0, len(order), args.batch):
            set_lr()
            idx = order[start:start + args.batch]
            batch_patches, batch_boxes = [patches[i] for i in idx], [boxes[i] for i in idx]
            batch_labels = train_labels[idx]
            if crops_per_batch:
                extra = rng.integers(0, len(crops[2]), crops_per_batch)
                batch_patches += [crops[0][i] for i in extra]
                batch_boxes += [crops[1][i] for i in extra]
                batch_labels = np.concatenate([batch_labels, crops[2][extra]])
            images, labels = augment(batch_patches, batch_boxes, batch_labels, rng, CROP_SCALE)
            logits = model(to_blob(images))
            loss = F.cross_entropy(logits, torch.from_numpy(labels), weight=weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
            step += 1
            if not math.isfinite(losses[-1]):
                raise SystemExit(f"epoch {epoch} step {step}: loss is {losses[-1]}")
            if step >= total_steps or progress() >= 1:
                break
        val = accuracy_report(predict(model, val_images), val_labels)
        history.append({"epoch": epoch, "loss": float(np.mean(losses)), "val_accuracy": val["accuracy"],
                        "seconds": time.time() - t0})
        print(json.dumps(history[-1]), flush=True)
        if best is None or val["accuracy"] >= best[0]:
            best = (val["accuracy"], epoch, {k: v.clone() for k, v in model.state_dict().items()})
        if step >= total_steps or progress() >= 1:
            break
    train_seconds = time.time() - t_train

    # The epoch with the best val accuracy is the model.
    model.load_state_dict(best[2])
    model.eval()
    val = accuracy_report(predict(model, val_images), val_labels)
    print_report(f"val (epoch {best[1]})", val)
    result = {"arch": "gesture", "command": " ".join(sys.argv), "seed": args.seed,
              "classes": list(GESTURES), "crop_scale": CROP_SCALE,
              "train_hands": len(train_items), "train_per_class": dict(zip(GESTURES, counts.tolist())),
              "train_crops": args.train_crops, "crops_per_batch": crops_per_batch,
              "val_hands": len(val_items), "steps": step, "chosen_epoch": best[1],
              "train_seconds": train_seconds, "val": val}
    if args.test:
        test_images, test_labels = load_crops(hands(load_samples(args.test)), CROP_SCALE)
        result["test"] = accuracy_report(predict(model, test_images), test_labels)
        print_report("test", result["test"])
    if args.real:
        real_images, real_labels = read_real_crops(args.real)
        result["real_crops"] = accuracy_report(predict(model, real_images), real_labels)
        print_report(f"real crops ({args.real})", result["real_crops"])

    torch.save(model.state_dict(), os.path.join(args.out, "weights.pt"))
    export.export_onnx(model, os.path.join(args.out, "model.onnx"), ("probabilities",))
    write_description(os.path.join(args.out, "model.textproto"), CROP_SCALE)
    export.write_reference(model, os.path.join(args.out, "reference.yml"), val_images[0], to_blob)
    macs, params = models.count_macs_and_params(model)
    result.update({"macs": macs, "params": params,
                   "onnx_bytes": os.path.getsize(os.path.join(args.out, "model.onnx")),
                   "history": history})
    with open(os.path.join(args.out, "metrics.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps({"val_accuracy": val["accuracy"], "macs": macs, "params": params,
                      "train_seconds": round(train_seconds)}))


if __name__ == "__main__":
    main()
