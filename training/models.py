# SPDX-License-Identifier: Apache-2.0
"""The diver detectors (the paper's CNN and the compact default) and the
paper's 32x32 hand-gesture classifier.

All take a batch of RGB images scaled to [0, 1] (N, 3, H, W);
perception/detector_model.proto says how the C++ side reads their outputs
(layouts CLASSIFY_REGRESS and CENTER_GRID for the detectors, CLASSIFIER for
GestureNet).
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

    def __init__(self, num_classes=2, input_size=None):
        """`input_size` (width, height), multiples of 16: another input than
        160x128 (the gesture detector's 320x256 resolves 15-60 px hands)."""
        super().__init__()
        self.num_classes = num_classes
        if input_size is not None:
            self.input_size = tuple(input_size)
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


class _NativeLrn(torch.autograd.Function):
    """Local response normalisation that exports as ONNX's own LRN node.

    torch 1.13 exports nn.LocalResponseNorm as a Pow/Pad/AvgPool/Div
    decomposition (with a 3-D pooling over channels) that cv::dnn 4.6
    cannot import; LRN itself it reads (its LRN layer, alpha / size)."""

    @staticmethod
    def forward(ctx, x, size, alpha, beta, k):
        return torch.nn.functional.local_response_norm(x, size, alpha, beta, k)

    @staticmethod
    def symbolic(g, x, size, alpha, beta, k):
        return g.op("LRN", x, size_i=size, alpha_f=alpha, beta_f=beta, bias_f=k)


class LocalResponseNorm(nn.LocalResponseNorm):
    """nn.LocalResponseNorm (same parameters and formula: x / (k + alpha /
    size * sum of x^2 over `size` neighbouring channels)^beta) that exports
    as one ONNX LRN node."""

    def forward(self, x):
        if torch.onnx.is_in_onnx_export():
            return _NativeLrn.apply(x, self.size, self.alpha, self.beta, self.k)
        return super().forward(x)


class GestureNet(nn.Module):
    """The paper's hand-gesture CNN ("CNN Model for Gesture Recognition"):
    two convolution layers, max pooling, local response normalisation,
    fully connected layers and a soft-max over the ten gestures of
    ../shared/spec/gestures.md, on a 32x32 crop of one hand.

    conv 5x5x32 - ReLU - maxpool 2 - LRN - conv 5x5x64 - ReLU - LRN -
    maxpool 2 - fc 256 - ReLU - fc 128 - ReLU - fc 10 - soft-max (in the
    exported graph: `probabilities`, [N, 10]). The paper names the layer
    kinds only; the sizes follow the TensorFlow CIFAR-10 model it resembles
    (32x32 input, LRN size 9, alpha 0.001, beta 0.75, k 1), with the fully
    connected layers at 256 and 128 instead of 384 and 192 so that the
    ONNX file stays under 5 MB. 16.6 M multiply-adds, 1.14 M parameters.
    `forward` returns logits for training; `probabilities` is the exported
    output (export_onnx wraps it via `export_module`).
    """

    input_size = (32, 32)

    def __init__(self, num_classes=10):
        super().__init__()
        self.num_classes = num_classes
        self.features = nn.Sequential(
            nn.Conv2d(3, 32, 5, padding=2), nn.ReLU(inplace=True),   # 32x32x32
            nn.MaxPool2d(2),                                          # 16x16
            LocalResponseNorm(9, alpha=0.001, beta=0.75, k=1.0),
            nn.Conv2d(32, 64, 5, padding=2), nn.ReLU(inplace=True),  # 16x16x64
            LocalResponseNorm(9, alpha=0.001, beta=0.75, k=1.0),
            nn.MaxPool2d(2))                                          # 8x8x64
        self.classifier = nn.Sequential(
            nn.Linear(8 * 8 * 64, 256), nn.ReLU(inplace=True),
            nn.Linear(256, 128), nn.ReLU(inplace=True),
            nn.Linear(128, num_classes))

    def forward(self, x):
        return self.classifier(torch.flatten(self.features(x), 1))

    def export_module(self):
        """The network with the soft-max, as exported and served."""
        return nn.Sequential(self, nn.Softmax(dim=1))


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
