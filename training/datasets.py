# SPDX-License-Identifier: Apache-2.0
"""Labelled images for detector training, from three annotation formats.

Every reader returns a list of Sample: an image path and its boxes in image
pixels (x_min, y_min, x_max, y_max, exclusive ends) with a class name. The
formats:

- the sim's data sets (`diverlink-synth dataset`): one folder per episode
  with NNNNNN.jpg and truth.jsonl (docs/sim.md); divers and robots
  (read_sim), or the signers' hands named by their gesture (read_sim_hands);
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
    shape drawn, and these hands are the only `four`s and most `one`s and
    `right`s of the data sets (no instruction of sim/dataset.cc holds them
    long). `transitions=False` skips them (the held tokens only)."""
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
    read_sim_hands for hands), yolo:IMAGES,LABELS,NAMES or
    coco:INSTANCES.json,IMAGES. ValueError for a malformed source."""
    samples = []
    for spec in specs:
        kind, _, arg = spec.partition(":")
        parts = arg.split(",")
        if kind == "sim" and len(parts) == 1:
            samples += read_sim_source(parts[0])
        elif kind == "yolo" and len(parts) == 3:
            samples += read_yolo(*parts)
        elif kind == "coco" and len(parts) == 2:
            samples += read_coco(*parts)
        else:
            raise ValueError(f"bad data source {spec!r}: want sim:DIR, "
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
