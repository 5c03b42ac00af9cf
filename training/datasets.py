# SPDX-License-Identifier: Apache-2.0
"""Labelled images for detector training, from four annotation formats.

Every reader returns a list of Sample: an image path and its boxes in image
pixels (x_min, y_min, x_max, y_max, exclusive ends) with a class name. The
formats:

- the sim's data sets (`diverlink-synth dataset`): one folder per episode
  with NNNNNN.jpg and truth.jsonl (docs/sim.md); divers and robots
  (read_sim), or the signers' hands named by their gesture (read_sim_hands);
- the hands a served pipeline found in the sim's episodes
  (`diverlink-batch`'s results), named by the truth hands they overlap
  (read_served_hands);
- YOLO txt (e.g. the public VDD-C diver set): images/NAME.jpg with
  labels/NAME.txt, one "class cx cy w h" line per box in [0, 1] of the
  image, and a names file (one class name per line, index = class);
- COCO JSON: one instances file with "images", "annotations" (bbox =
  [x, y, width, height] in pixels) and "categories".

Errors name the file and line so that a lab can fix its labels.
"""

import dataclasses
import json
import os
from typing import List, Sequence, Tuple

import cv2

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png")


@dataclasses.dataclass
class Box:
    name: str
    x_min: float
    y_min: float
    x_max: float
    y_max: float


@dataclasses.dataclass
class Sample:
    image: str  # Path of the image file.
    width: int
    height: int
    boxes: List[Box]


class LabelError(ValueError):
    """A label file that cannot be read, with where and why."""


def _read_sim_frames(root: str, boxes_of) -> List[Sample]:
    """Every frame under `root` (episode folders, searched recursively), its
    boxes from `boxes_of(truth)`; errors name truth.jsonl's line."""
    samples = []
    for dirpath, _, files in sorted(os.walk(root)):
        if "truth.jsonl" not in files:
            continue
        path = os.path.join(dirpath, "truth.jsonl")
        with open(path) as f:
            for line_no, line in enumerate(f, 1):
                try:
                    truth = json.loads(line)
                    image = os.path.join(dirpath, truth["image"])
                    boxes = boxes_of(truth)
                except (KeyError, TypeError, ValueError) as e:
                    raise LabelError(f"{path}:{line_no}: {e!r}") from e
                samples.append(Sample(image, 0, 0, boxes))
    _fill_sizes(samples)
    return samples


def read_sim(root: str, classes: Sequence[str] = ("diver", "robot")) -> List[Sample]:
    """Every frame under `root` with its divers and robots."""
    def boxes_of(truth):
        boxes = []
        for key, name in (("divers", "diver"), ("robots", "robot")):
            if name not in classes:
                continue
            for obj in truth.get(key, []):
                if obj.get("box") is not None:
                    boxes.append(Box(name, *map(float, obj["box"])))
        return boxes
    return _read_sim_frames(root, boxes_of)


# A hand drawn with fewer pixels than this (far away, mostly occluded or cut
# by the frame) is not labelled for the gesture classifier: about 10x10.
MIN_HAND_PIXELS = 100


def read_sim_hands(root: str, min_visible_pixels: int = MIN_HAND_PIXELS,
                   transitions: bool = True) -> List[Sample]:
    """Every frame under `root` with its signers' hands, each box named by
    the hand's gesture (gestures.md's names). Hands with fewer than
    `min_visible_pixels` visible pixels are skipped.

    Between two held tokens (`transition` true) the sim draws, in half of
    the frames, a random one of the ten shapes per hand (three times the
    in-plane roll) and labels the hand with it; in the other half the arms
    drop and no hand is listed. So a listed hand's label is always the
    shape drawn. `transitions=False` skips them (the held tokens only)."""
    def boxes_of(truth):
        in_transition = {d["id"] for d in truth.get("divers", []) if d.get("transition")}
        boxes = []
        for hand in truth.get("hands", []):
            if hand["visible_pixels"] < min_visible_pixels:
                continue
            if not transitions and hand["diver"] in in_transition:
                continue
            if hand.get("box") is not None:
                boxes.append(Box(str(hand["gesture"]), *map(float, hand["box"])))
        return boxes
    return _read_sim_frames(root, boxes_of)


# A served hand box takes the label of the truth hand it overlaps by at least
# this IoU; any other box (a duplicate, a fin, a hand cut to its fingers) is
# not a training crop.
SERVED_MIN_IOU = 0.5


def read_served_hands(results_jsonl: str, min_iou: float = SERVED_MIN_IOU,
                      min_visible_pixels: int = MIN_HAND_PIXELS) -> List[Sample]:
    """The hands a served pipeline found in sim episodes: `diverlink-batch`'s
    results file over episode folders (`dir:EPISODE` recordings, frame N =
    the episode's Nth image). Each found box is named by the gesture of the
    truth hand (truth.jsonl, at least `min_visible_pixels`) it overlaps by
    the largest IoU, when that is at least `min_iou`; other boxes are
    skipped. So a reader trained on them learns the boxes it will be given,
    cut and shifted as the detector cuts them, with the truth's labels.
    Errors name the results file's line."""
    truths = {}  # Episode folder -> its truth.jsonl lines.
    samples = []
    with open(results_jsonl) as f:
        for line_no, line in enumerate(f, 1):
            try:
                row = json.loads(line)
                kind, _, episode = row["recording"].partition(":")
                if kind != "dir":
                    raise ValueError(f"recording {row['recording']!r} is not a dir: episode")
                if episode not in truths:
                    with open(os.path.join(episode, "truth.jsonl")) as t:
                        truths[episode] = [json.loads(l) for l in t]
                truth = truths[episode][int(row["frame"])]
                labels = [(h["gesture"], h["box"]) for h in truth.get("hands", [])
                          if h["visible_pixels"] >= min_visible_pixels and h.get("box")]
                boxes = []
                for hand in row["result"].get("hands", []):
                    b = hand["box"]  # Proto JSON leaves out a zero edge.
                    found = tuple(float(b.get(k, 0)) for k in ("x_min", "y_min", "x_max", "y_max"))
                    best = max(((iou(found, box), gesture) for gesture, box in labels),
                               key=lambda overlap: overlap[0], default=None)
                    if best is not None and best[0] >= min_iou:
                        boxes.append(Box(str(best[1]), *found))
            except (KeyError, IndexError, TypeError, ValueError, OSError) as e:
                raise LabelError(f"{results_jsonl}:{line_no}: {e!r}") from e
            samples.append(Sample(os.path.join(episode, truth["image"]), 0, 0, boxes))
    _fill_sizes(samples)
    return samples


def iou(a, b) -> float:
    """IoU of two (x_min, y_min, x_max, y_max) boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def read_yolo(images_dir: str, labels_dir: str, names_file: str) -> List[Sample]:
    """YOLO txt labels: an image without a .txt has no boxes."""
    with open(names_file) as f:
        names = [n.strip() for n in f if n.strip()]
    if not names:
        raise LabelError(f"{names_file}: no class names")
    samples = []
    for image_name in sorted(os.listdir(images_dir)):
        stem, ext = os.path.splitext(image_name)
        if ext.lower() not in IMAGE_EXTENSIONS:
            continue
        image = os.path.join(images_dir, image_name)
        width, height = _image_size(image)
        boxes = []
        label_path = os.path.join(labels_dir, stem + ".txt")
        if os.path.exists(label_path):
            with open(label_path) as f:
                for line_no, line in enumerate(f, 1):
                    fields = line.split()
                    if not fields:
                        continue
                    where = f"{label_path}:{line_no}"
                    if len(fields) != 5:
                        raise LabelError(f"{where}: want 'class cx cy w h', got {line.strip()!r}")
                    try:
                        cls = int(fields[0])
                        cx, cy, w, h = map(float, fields[1:])
                    except ValueError as e:
                        raise LabelError(f"{where}: {e}") from e
                    if not 0 <= cls < len(names):
                        raise LabelError(f"{where}: class {cls} outside 0-{len(names) - 1} of {names_file}")
                    if w < 0 or h < 0:
                        raise LabelError(f"{where}: negative size")
                    boxes.append(Box(names[cls], (cx - w / 2) * width, (cy - h / 2) * height,
                                     (cx + w / 2) * width, (cy + h / 2) * height))
        samples.append(Sample(image, width, height, boxes))
    return samples


def read_coco(instances_json: str, images_dir: str) -> List[Sample]:
    """COCO detection annotations (crowd boxes are skipped)."""
    with open(instances_json) as f:
        try:
            coco = json.load(f)
        except json.JSONDecodeError as e:
            raise LabelError(f"{instances_json}: {e}") from e
    try:
        names = {c["id"]: c["name"] for c in coco["categories"]}
        by_image = {}
        for img in coco["images"]:
            by_image[img["id"]] = Sample(os.path.join(images_dir, img["file_name"]),
                                         int(img["width"]), int(img["height"]), [])
        for i, ann in enumerate(coco["annotations"]):
            if ann.get("iscrowd", 0):
                continue
            if ann["image_id"] not in by_image:
                raise LabelError(f"{instances_json}: annotation {i} names unknown image {ann['image_id']}")
            if ann["category_id"] not in names:
                raise LabelError(f"{instances_json}: annotation {i} names unknown category {ann['category_id']}")
            x, y, w, h = map(float, ann["bbox"])
            by_image[ann["image_id"]].boxes.append(Box(names[ann["category_id"]], x, y, x + w, y + h))
    except (KeyError, TypeError, ValueError) as e:
        raise LabelError(f"{instances_json}: {e!r}") from e
    return [by_image[k] for k in sorted(by_image)]


def read_sources(specs: Sequence[str], read_sim_source=read_sim) -> List[Sample]:
    """The samples of every data source named on a training command line:
    sim:DIR (read with `read_sim_source`: read_sim for divers and robots,
    read_sim_hands for hands), served:RESULTS.jsonl (read_served_hands:
    hands, for the gesture CNN), yolo:IMAGES,LABELS,NAMES or
    coco:INSTANCES.json,IMAGES. ValueError for a malformed source."""
    samples = []
    for spec in specs:
        kind, _, arg = spec.partition(":")
        parts = arg.split(",")
        if kind == "sim" and len(parts) == 1:
            samples += read_sim_source(parts[0])
        elif kind == "served" and len(parts) == 1:
            samples += read_served_hands(parts[0])
        elif kind == "yolo" and len(parts) == 3:
            samples += read_yolo(*parts)
        elif kind == "coco" and len(parts) == 2:
            samples += read_coco(*parts)
        else:
            raise ValueError(f"bad data source {spec!r}: want sim:DIR, served:RESULTS.jsonl, "
                             "yolo:IMAGES,LABELS,NAMES or coco:INSTANCES,IMAGES")
    return samples


def _image_size(path: str) -> Tuple[int, int]:
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise LabelError(f"{path}: cannot read the image")
    return image.shape[1], image.shape[0]


def _fill_sizes(samples: List[Sample]) -> None:
    # Frames of one episode share a size: read one image per folder.
    sizes = {}
    for s in samples:
        folder = os.path.dirname(s.image)
        if folder not in sizes:
            sizes[folder] = _image_size(s.image)
        s.width, s.height = sizes[folder]
