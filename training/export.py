# SPDX-License-Identifier: Apache-2.0
"""ONNX export that OpenCV 4.6's cv::dnn reads, and the check that it does.

Two torch 1.13 habits that cv::dnn 4.6 cannot follow: batch norm is exported
as BatchNormalization nodes, and initializers with equal values (the folded
biases of an untrained model, say) are deduplicated into one tensor read
through Identity nodes. The export folds every BatchNorm2d into the
convolution before it and then replaces each Identity of an initializer by a
copy of that tensor, so that the graph holds only Conv, Relu, MaxPool,
Resize, Concat, Flatten and Gemm (and LRN and Softmax for the gesture
classifier, whose LocalResponseNorm exports as one native LRN node:
models.LocalResponseNorm).

A model with an `export_module()` method (GestureNet) is exported and
referenced through it: the served graph may add a final activation to what
training optimises.
"""

import copy
import warnings

import cv2
import numpy as np
import onnx
import onnx.numpy_helper
import torch
from torch import nn


def _foldable_pairs(model: nn.Module):
    """Each Conv2d directly followed by a BatchNorm2d in an nn.Sequential of
    `model`: (the Sequential, the conv's name, the conv, the norm's name, the
    norm)."""
    for seq in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        items = list(seq.named_children())
        for (name, conv), (bn_name, bn) in zip(items, items[1:]):
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                yield seq, name, conv, bn_name, bn


def fold_batch_norm(model: nn.Module) -> nn.Module:
    """A copy of `model` (eval mode) with each Conv2d+BatchNorm2d pair in an
    nn.Sequential replaced by one biased Conv2d and an Identity."""
    model = copy.deepcopy(model).eval()
    for seq, name, conv, bn_name, bn in list(_foldable_pairs(model)):
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride,
                          conv.padding, conv.dilation, conv.groups, bias=True)
        with torch.no_grad():
            fused.weight.copy_(conv.weight * scale.reshape(-1, 1, 1, 1))
            bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
            fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
        setattr(seq, name, fused)
        setattr(seq, bn_name, nn.Identity())
    return model


def _conv_bn_pairs(model: nn.Module):
    """Each Conv2d of `model` with the BatchNorm2d that fold_batch_norm folds
    into it (or None), in definition order."""
    following = {conv: bn for _, _, conv, _, bn in _foldable_pairs(model)}
    return [(m, following.get(m)) for m in model.modules() if isinstance(m, nn.Conv2d)]


def init_from_onnx(model: nn.Module, path: str, blobs) -> None:
    """Starts `model` from `path`, an export of the same architecture
    (export_onnx), for fine-tuning a model whose weights.pt was not kept.

    A model without batch norm (GestureNet) is exported as it is, so each of
    its parameters is read back from the initializer of the same name
    (`blobs` is unused). Otherwise the export holds each Conv2d+BatchNorm2d
    pair folded into one biased convolution. The convolution gets the folded
    weights, and the batch norm the mean and variance of the convolution's
    output over `blobs` (NCHW batches of training inputs), with scale and
    shift chosen so that the pair computes the folded convolution: exactly
    in eval mode, and up to the batch's statistics in training."""
    graph = onnx.load(path).graph
    tensors = {t.name: onnx.numpy_helper.to_array(t).copy() for t in graph.initializer}
    if not any(isinstance(m, nn.BatchNorm2d) for m in model.modules()):
        _load_by_name(model, path, tensors)
        return
    if any(isinstance(m, nn.Linear) for m in model.modules()):
        raise SystemExit(f"{path}: a model with batch norm starts from an export only when "
                         "it is fully convolutional")
    folded = [[tensors[name] for name in node.input[1:]] for node in graph.node
              if node.op_type == "Conv"]
    pairs = _conv_bn_pairs(model)
    if len(folded) != len(pairs):
        raise SystemExit(f"{path}: {len(folded)} convolutions, the model has {len(pairs)}")
    shifts = {}
    with torch.no_grad():
        for i, ((conv, bn), weights) in enumerate(zip(pairs, folded)):
            if tuple(weights[0].shape) != tuple(conv.weight.shape):
                raise SystemExit(f"{path}: convolution {i} is {weights[0].shape}, "
                                 f"the model's {tuple(conv.weight.shape)}")
            bias = torch.from_numpy(weights[1]) if len(weights) > 1 else torch.zeros(conv.out_channels)
            conv.weight.copy_(torch.from_numpy(weights[0]))
            if bn is None:
                conv.bias.copy_(bias)
                continue
            # Identity batch norm for now: the model computes the export.
            bn.weight.fill_(1.0)
            bn.bias.copy_(bias)
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)
            shifts[bn] = bias
        sums = {bn: [0.0, 0.0, 0] for bn in shifts}

        def record(bn):
            def hook(_, inputs, __):
                x = inputs[0].double()
                acc = sums[bn]
                acc[0] = acc[0] + x.sum((0, 2, 3))
                acc[1] = acc[1] + (x * x).sum((0, 2, 3))
                acc[2] += x.numel() // x.shape[1]
            return hook
        hooks = [bn.register_forward_hook(record(bn)) for bn in shifts]
        training = model.training
        model.eval()
        for blob in blobs:
            model(blob)
        for h in hooks:
            h.remove()
        model.train(training)
        for bn, (total, squares, n) in sums.items():
            mean = total / n
            var = (squares / n - mean * mean).clamp(min=0)
            bn.running_mean.copy_(mean.float())
            bn.running_var.copy_(var.float())
            bn.weight.copy_(torch.sqrt(var + bn.eps).float())
            bn.bias.copy_(mean.float() + shifts[bn])


def load_weights(model: nn.Module, path: str) -> None:
    """Loads `model`'s parameters from `path`: a state dict (weights.pt of a
    run) or, when it ends in .onnx, an export of a model without batch norm
    (init_from_onnx)."""
    if path.endswith(".onnx"):
        init_from_onnx(model, path, [])
    else:
        model.load_state_dict(torch.load(path, map_location="cpu"))


def _load_by_name(model: nn.Module, path: str, tensors) -> None:
    """Copies each of `model`'s parameters from the export's initializer of
    its name; export_module's wrapper prefixes the names with "0."."""
    prefix = "0." if hasattr(model, "export_module") else ""
    with torch.no_grad():
        for name, value in model.state_dict().items():
            exported = tensors.get(prefix + name)
            if exported is None:
                raise SystemExit(f"{path}: no initializer {prefix + name}: not an export of "
                                 f"this architecture ({type(model).__name__})")
            if tuple(exported.shape) != tuple(value.shape):
                raise SystemExit(f"{path}: {prefix + name} is {tuple(exported.shape)}, "
                                 f"the model's {tuple(value.shape)}")
            value.copy_(torch.from_numpy(exported))


def served(model: nn.Module) -> nn.Module:
    """What is exported for `model` (eval mode, batch norm folded)."""
    folded = fold_batch_norm(model)
    return folded.export_module().eval() if hasattr(folded, "export_module") else folded


def export_onnx(model: nn.Module, path: str, output_names=("centres", "boxes")) -> None:
    w, h = model.input_size
    with warnings.catch_warnings():
        # torch 1.13 calls its own g.op (custom LRN symbolic) deprecated.
        warnings.filterwarnings("ignore", message=".*_graph_op.*", category=FutureWarning)
        torch.onnx.export(served(model), torch.zeros(1, 3, h, w), path, opset_version=11,
                          input_names=["image"], output_names=list(output_names),
                          do_constant_folding=True)
    graph = onnx.load(path)
    _inline_initializer_identities(graph)
    onnx.checker.check_model(graph)
    onnx.save(graph, path)
    ops = {node.op_type for node in graph.graph.node}
    unsupported = ops & {"BatchNormalization", "Identity"}
    if unsupported:
        raise RuntimeError(f"{path}: export left {sorted(unsupported)} that cv::dnn 4.6 cannot read")
    try:  # The same OpenCV as the C++ side (e.g. a decomposed LRN fails here).
        cv2.dnn.readNetFromONNX(path)
    except cv2.error as e:
        raise RuntimeError(f"{path}: cv::dnn cannot read the export: {e}") from e


def _inline_initializer_identities(graph: onnx.ModelProto) -> None:
    initializers = {t.name: t for t in graph.graph.initializer}
    kept = []
    for node in graph.graph.node:
        if node.op_type == "Identity" and node.input[0] in initializers:
            copy_ = onnx.TensorProto()
            copy_.CopyFrom(initializers[node.input[0]])
            copy_.name = node.output[0]
            graph.graph.initializer.append(copy_)
        else:
            kept.append(node)
    del graph.graph.node[:]
    graph.graph.node.extend(kept)


def torch_outputs(model: nn.Module, blob: np.ndarray):
    """The served model's outputs (eval mode, batch norm folded, `served`) on
    an NCHW blob, as a list also when the model returns one tensor (YOLO's
    layout, the classifier)."""
    with torch.no_grad():
        outs = served(model)(torch.from_numpy(blob))
    if isinstance(outs, torch.Tensor):
        outs = (outs,)
    return [t.numpy() for t in outs]


def write_reference(model, path, image_rgb, to_blob):
    """An input image (uint8 RGB at the model's input size) and PyTorch's
    outputs for it, in OpenCV FileStorage YAML (outputs flattened; their
    shapes beside them). `to_blob` is the description's preprocessing: a
    uint8 (N, H, W, 3) RGB batch to the network's NCHW tensor."""
    outs = torch_outputs(model, to_blob(image_rgb[None]).numpy())
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    fs.write("image_rgb", image_rgb)
    fs.write("num_outputs", len(outs))
    for i, o in enumerate(outs):
        fs.write(f"output{i}", o.reshape(1, -1).astype(np.float32))
        fs.write(f"shape{i}", np.array(o.shape, np.int32).reshape(1, -1))
    fs.release()
