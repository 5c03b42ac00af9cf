#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Exports two tiny detectors in the layouts a lab's own model may have, SSD
and YOLO (perception/detector_model.proto), for the tests of the generic
ONNX adapter (tests/onnx_detector_test.cc) and as templates:

  /usr/bin/python3 training/export_layout_examples.py --out=build/training-smoke

writes OUT/ssd and OUT/yolo, each with model.onnx, model.textproto and
reference.yml (an input and PyTorch's outputs for it).

The weights are set by hand, not trained, so a test can work out what the
models must find. Both split the input into an 8 x 6 grid of cells (80 px
cells on a 640 x 480 frame) and score each cell from its mean colour, in
r, g, b in [0, 1]:

  diver: bright in blue (b), e.g. a white rectangle;
  robot: much warmer than blue (r - b), e.g. a yellow or red rectangle;
  (YOLO) objectness: bright on average ((r + g + b) / 3);

each cue passes through a logistic with a steep slope, centred at 0.5
(objectness: 0.4), so a cell mostly covered by a white rectangle on a dark
background scores above 0.9 and an uncovered one below 0.05. Each box is
its cell: the box regression heads are there, as in a trained model, with
zero weights.

The two descriptions normalise differently from each other and from the
shipped diver models (SSD: BGR, mean 127.5, scale 1 / 127.5; YOLO: RGB with
ImageNet's per-channel mean and scale); the first layer of each network
undoes its normalisation, so reading the frame in the wrong channel order or
with the wrong mean or scale changes what the model finds.
"""

import argparse
import os
import sys

import numpy as np
import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export  # noqa: E402

GRID = (8, 6)  # Cells across and down.
# The cues' logistic slopes: steep enough that an uncovered dark cell scores
# below 0.05, gentle enough to stay far from float32 saturation.
CLASS_SLOPE = 10.0
OBJECT_SLOPE = 20.0
CLASS_CENTRE = 0.5
OBJECT_CENTRE = 0.4


class _Cells(nn.Module):
    """The input's mean per grid cell, back in RGB in [0, 1]: (N, 3, 6, 8)
    from the normalised input (N, 3, H, W) in the description's channel
    order, mean and scale."""

    def __init__(self, input_size, channel_order, mean, scale):
        super().__init__()
        cell_w, cell_h = input_size[0] // GRID[0], input_size[1] // GRID[1]
        self.pool = nn.AvgPool2d((cell_h, cell_w))
        # Pixel value v = x / scale + mean in network channel c; RGB channel
        # j reads network channel c = j (RGB) or 2 - j (BGR).
        self.unnormalise = nn.Conv2d(3, 3, 1)
        with torch.no_grad():
            self.unnormalise.weight.zero_()
            for j in range(3):
                c = j if channel_order == "RGB" else 2 - j
                self.unnormalise.weight[j, c] = 1 / (255.0 * scale[c])
                self.unnormalise.bias[j] = mean[c] / 255.0

    def forward(self, x):
        return self.unnormalise(self.pool(x))


def _cue_head(rows):
    """A 1x1 convolution over the cells' (r, g, b): each row of `rows`,
    (slope, (w_r, w_g, w_b), centre), gives slope x (w . rgb - centre)."""
    conv = nn.Conv2d(3, len(rows), 1)
    with torch.no_grad():
        for i, (slope, w, centre) in enumerate(rows):
            conv.weight[i, :, 0, 0] = slope * torch.tensor(w)
            conv.bias[i] = -slope * centre
    return conv


DIVER_CUE = (CLASS_SLOPE, (0.0, 0.0, 1.0), CLASS_CENTRE)
ROBOT_CUE = (CLASS_SLOPE, (1.0, 0.0, -1.0), CLASS_CENTRE)
OBJECT_CUE = (OBJECT_SLOPE, (1 / 3, 1 / 3, 1 / 3), OBJECT_CENTRE)


def _zero_regression(channels):
    """A box regression head with zero weights: the boxes stay the cells.
    It also keeps the boxes computed from the input, as cv::dnn can only
    name a layer as an output, not a constant the export folds them into."""
    conv = nn.Conv2d(3, channels, 1)
    nn.init.zeros_(conv.weight)
    nn.init.zeros_(conv.bias)
    return conv


def _cell_grid(input_size):
    """Each cell's (x_min, y_min, x_max, y_max) in input pixels, (1, 4, 6, 8)."""
    cell_w, cell_h = input_size[0] / GRID[0], input_size[1] / GRID[1]
    rows, cols = np.mgrid[0:GRID[1], 0:GRID[0]].astype(np.float32)
    grid = np.stack([cols * cell_w, rows * cell_h, (cols + 1) * cell_w, (rows + 1) * cell_h])
    return torch.from_numpy(grid[None])


def _rows(x):
    """(N, C, 6, 8) to one row per cell, row-major: (N, 48, C)."""
    return x.reshape(x.shape[0], x.shape[1], -1).transpose(1, 2)


class SsdExample(nn.Module):
    """OUTPUT_LAYOUT_SSD: boxes (1, 48, 4) in [0, 1] of the input and class
    probabilities (1, 48, 3) for background, diver, robot: a soft-max over
    logits (0, diver cue, robot cue)."""

    name = "ssd-example"
    input_size = (160, 120)  # (width, height): 20 px cells.
    channel_order = "BGR"
    mean = (127.5, 127.5, 127.5)
    scale = (1 / 127.5, 1 / 127.5, 1 / 127.5)
    class_names = ("background", "diver", "robot")
    output_names = ("boxes", "scores")

    def __init__(self):
        super().__init__()
        self.cells = _Cells(self.input_size, self.channel_order, self.mean, self.scale)
        self.classes = _cue_head([DIVER_CUE, ROBOT_CUE])
        self.regression = _zero_regression(4)
        size = torch.tensor(self.input_size * 2, dtype=torch.float32).reshape(1, 4, 1, 1)
        self.register_buffer("anchors", _cell_grid(self.input_size) / size)

    def forward(self, x):
        cells = self.cells(x)
        logits = self.classes(cells)
        background = torch.zeros_like(logits[:, :1])
        scores = torch.softmax(_rows(torch.cat([background, logits], 1)), 2)
        boxes = _rows(self.anchors + self.regression(cells))
        return boxes, scores


class YoloExample(nn.Module):
    """OUTPUT_LAYOUT_YOLO: rows (1, 48, 7) of the cell's centre x, centre y,
    width, height in input pixels, objectness (the object cue's logistic)
    and the probabilities of diver and robot (each cue's logistic)."""

    name = "yolo-example"
    input_size = (320, 240)  # 40 px cells.
    channel_order = "RGB"
    mean = (123.675, 116.28, 103.53)
    scale = (1 / 58.395, 1 / 57.12, 1 / 57.375)
    class_names = ("diver", "robot")
    output_names = ("detections",)

    def __init__(self):
        super().__init__()
        self.cells = _Cells(self.input_size, self.channel_order, self.mean, self.scale)
        self.scores = _cue_head([OBJECT_CUE, DIVER_CUE, ROBOT_CUE])
        self.regression = _zero_regression(4)
        grid = _cell_grid(self.input_size)
        centre_size = torch.cat([(grid[:, :2] + grid[:, 2:]) / 2, grid[:, 2:] - grid[:, :2]], 1)
        self.register_buffer("cell_boxes", centre_size)

    def forward(self, x):
        cells = self.cells(x)
        boxes = self.cell_boxes + self.regression(cells)
        return _rows(torch.cat([boxes, torch.sigmoid(self.scores(cells))], 1))


EXAMPLES = {"ssd": SsdExample, "yolo": YoloExample}


def write_description(model, layout, path):
    w, h = model.input_size
    lines = [
        "# SPDX-License-Identifier: Apache-2.0",
        "# Written by training/export_layout_examples.py; schema: perception/detector_model.proto.",
        f'name: "{model.name}"',
        'onnx_file: "model.onnx"',
        f"input_width: {w}",
        f"input_height: {h}",
        f"channel_order: CHANNEL_ORDER_{model.channel_order}",
        *[f"mean: {m:.9g}" for m in model.mean],
        *[f"scale: {s:.9g}" for s in model.scale],
        *[f'class_names: "{c}"' for c in model.class_names],
        f"layout: OUTPUT_LAYOUT_{layout.upper()}",
        *[f'output_names: "{o}"' for o in model.output_names],
        "score_threshold: 0.5",
        "nms_iou: 0.45",
    ]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def to_blob(model, images_rgb):
    """The C++ detector's preprocessing of uint8 (N, H, W, 3) RGB images at
    the input size, as the description tells it: channel order, then
    (value - mean) x scale in float32."""
    images = images_rgb if model.channel_order == "RGB" else images_rgb[..., ::-1]
    x = (images.astype(np.float32) - np.float32(model.mean)) * np.float32(model.scale)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def reference_image(size, seed=1):
    """Dark noisy water with a white and a yellow rectangle off the cell
    grid, so that every cue and channel is exercised."""
    w, h = size
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 60, (h, w, 3), dtype=np.uint8)
    image[h // 5:h // 2, w // 8:w // 3] = (250, 250, 240)
    image[h // 2:h * 9 // 10, w // 2:w * 4 // 5] = (240, 220, 20)
    return image


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="gets one folder per layout")
    args = ap.parse_args()
    for layout, cls in EXAMPLES.items():
        model = cls().eval()
        out = os.path.join(args.out, layout)
        os.makedirs(out, exist_ok=True)
        export.export_onnx(model, os.path.join(out, "model.onnx"), model.output_names)
        write_description(model, layout, os.path.join(out, "model.textproto"))
        export.write_reference(model, os.path.join(out, "reference.yml"),
                               reference_image(model.input_size), lambda images: to_blob(model, images))


if __name__ == "__main__":
    main()
