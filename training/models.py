# SPDX-License-Identifier: Apache-2.0
"""The diver detectors: the paper's CNN and the compact default.

Both take a batch of RGB images scaled to [0, 1] (N, 3, H, W) and return two
tensors; perception/detector_model.proto says how the C++ side reads them
(layouts CLASSIFY_REGRESS and CENTER_GRID).
"""

import torch
from torch import nn


def _conv(c_in, c_out, kernel, stride=1, dilation=1, batch_norm=True):
    padding = dilation * (kernel // 2)
    layers = [nn.Conv2d(c_in, c_out, kernel, stride, padding, dilation, bias=not batch_norm)]
    if batch_norm:
        layers.append(nn.BatchNorm2d(c_out))
    layers.append(nn.ReLU(inplace=True))
    return layers


class PaperNet(nn.Module):
    """Table tab:conv of the paper, layer for layer.

    224x224x3 input; conv1 11x11/4 (64), pool 3/2, conv2 5x5 (192), pool 3/2,
    conv3-conv5 3x3 (192, 192, 128). The classifier fc1-fc3 (1024, 128, n)
    reads conv5 after one more 3/2 pool (6x6x128 = 4608); the regressor
    rc1-rc3 (4096, 192, 4n) reads conv5 itself (13x13x128 = 21632). Outputs:
    class logits (N, n) and boxes (N, 4n), each class's (x_min, y_min, x_max,
    y_max) in [0, 1] of the input. The paper names no normalisation layers,
    dropout or output activation: there are none.
    """

    input_size = (224, 224)  # (width, height)

    def __init__(self, num_classes=3):
        super().__init__()
        self.num_classes = num_classes
        # conv1: 224 -> 56 needs padding 2 with an 11x11 kernel at stride 4
        # ((224 + 4 - 11) // 4 + 1 = 55 would be without; the table says 56,
        # TensorFlow's SAME padding: ceil(224 / 4) = 56).
        self.features = nn.Sequential(
            nn.Conv2d(3, 64, 11, 4, padding=5), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),  # 56 -> 27
            nn.Conv2d(64, 192, 5, 1, padding=2), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),  # 27 -> 13
            nn.Conv2d(192, 192, 3, 1, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(192, 192, 3, 1, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(192, 128, 3, 1, padding=1), nn.ReLU(inplace=True),
        )
        self.pool = nn.MaxPool2d(3, 2)  # 13 -> 6
        self.classifier = nn.Sequential(
            nn.Linear(4608, 1024), nn.ReLU(inplace=True),
            nn.Linear(1024, 128), nn.ReLU(inplace=True),
            nn.Linear(128, num_classes))
        self.regressor = nn.Sequential(
            nn.Linear(21632, 4096), nn.ReLU(inplace=True),
            nn.Linear(4096, 192), nn.ReLU(inplace=True),
            nn.Linear(192, 4 * num_classes))

    def forward(self, x):
        f = self.features(x)
        logits = self.classifier(torch.flatten(self.pool(f), 1))
        boxes = self.regressor(torch.flatten(f, 1))
        return logits, boxes


class CompactNet(nn.Module):
    """The compact default: a small fully convolutional centre-grid detector.

    160x128 input (the 4:3 frame squeezed slightly), a stride-16 backbone with
    a dilated tail for context (receptive field about 150 px, most of the
    input), and a stride-8 head fed with the stride-8 features and the
    upsampled stride-16 ones. Per cell of the 20x16 grid: a centre logit per
    class (diver, robot) and the box (dx, dy logits of the centre within the
    cell; log width, log height in input pixels). About 44 M multiply-adds,
    a twelfth of the paper's model, and 0.3 M weights. Batch norm is folded
    into the convolutions before export (export.py).
    """

    input_size = (160, 128)
    stride = 8

    def __init__(self, num_classes=2):
        super().__init__()
        self.num_classes = num_classes
        self.stem = nn.Sequential(
            *_conv(3, 16, 3, 2),    # 80x64
            *_conv(16, 32, 3, 2),   # 40x32
            *_conv(32, 48, 3, 2),   # 20x16
            *_conv(48, 48, 3))
        self.context = nn.Sequential(
            *_conv(48, 96, 3, 2),   # 10x8
            *_conv(96, 96, 3),
            *_conv(96, 96, 3, dilation=2))
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.head = nn.Sequential(
            *_conv(48 + 96, 48, 1),
            *_conv(48, 48, 3))
        self.centres = nn.Conv2d(48, num_classes, 1)
        self.boxes = nn.Conv2d(48, 4, 1)
        # Start with few confident cells (focal-loss practice: prior 0.01).
        nn.init.constant_(self.centres.bias, -4.6)

    def forward(self, x):
        f8 = self.stem(x)
        f16 = self.context(f8)
        h = self.head(torch.cat([f8, self.up(f16)], 1))
        return self.centres(h), self.boxes(h)


ARCHITECTURES = {"paper": PaperNet, "compact": CompactNet}


def count_macs_and_params(model: nn.Module):
    """Multiply-adds of one forward pass (convolutions and linear layers)."""
    macs = 0

    def hook(module, inputs, output):
        nonlocal macs
        if isinstance(module, nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1] * module.in_channels // module.groups
            macs += output.numel() * k
        elif isinstance(module, nn.Linear):
            macs += module.in_features * module.out_features

    handles = [m.register_forward_hook(hook) for m in model.modules()
               if isinstance(m, (nn.Conv2d, nn.Linear))]
    was_training = model.training
    model.eval()
    with torch.no_grad():
        w, h = model.input_size
        model(torch.zeros(1, 3, h, w))
    model.train(was_training)
    for handle in handles:
        handle.remove()
    params = sum(p.numel() for p in model.parameters())
    return macs, params
