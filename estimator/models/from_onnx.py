"""Torch weights back from an exported ONNX network, so a shipped model (which exists only as ONNX) can be
fine-tuned.

The export folds every BatchNorm into the convolution before it and renames what it folds (``onnx::Conv_N``)
and the transposed weights of Linear layers applied to 3-D inputs (``onnx::MatMul_N``); everything else keeps
its torch name. :func:`load_onnx_weights` loads the named tensors by name and the renamed ones in execution
order (the exporter writes nodes in the order the forward pass runs them), with each folded BatchNorm set to
the identity plus the folded bias, then checks that the torch model reproduces the ONNX model's outputs.

A folded BatchNorm has no running statistics, so in training mode it would normalise by batch statistics
the folded weights never saw. :func:`calibrate_batchnorm` measures each BatchNorm's input statistics on real
batches and re-expresses the same function with them (weight = sqrt(var + eps), bias = mean + folded bias),
which leaves evaluation mode exact and makes training mode start where the shipped network is.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import torch
from torch import nn

from estimator.core.errors import ModelError


def _conv_bn_pairs(model: nn.Module) -> dict[nn.Conv2d, nn.BatchNorm2d]:
    """Each Conv2d directly followed by a BatchNorm2d inside an nn.Sequential."""
    pairs = {}
    for mod in model.modules():
        if isinstance(mod, nn.Sequential):
            kids = list(mod.children())
            for a, b in itertools.pairwise(kids):
                if isinstance(a, nn.Conv2d) and isinstance(b, nn.BatchNorm2d):
                    pairs[a] = b
    return pairs


def _execution_order(model: nn.Module, inputs: tuple) -> list[nn.Module]:
    """Conv2d and Linear modules in the order a forward pass calls them (each once)."""
    order, hooks = [], []
    for mod in model.modules():
        if isinstance(mod, (nn.Conv2d, nn.Linear)):
            hooks.append(mod.register_forward_hook(lambda m, i, o: order.append(m) if m not in order else None))
    try:
        with torch.no_grad():
            model(*inputs)
    finally:
        for h in hooks:
            h.remove()
    return order


def load_onnx_weights(model: nn.Module, onnx_path: str | Path, inputs: tuple, atol: float = 1e-4) -> dict:
    """Load ``onnx_path``'s weights into ``model`` (built with the same config) in place and check it on
    ``inputs`` (example tensors for one forward pass). Returns {"tensors", "max_abs_diff"}; a network that does
    not match is a one-line ModelError."""
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    path = Path(onnx_path)
    try:
        graph = onnx.load(str(path)).graph
    except Exception as exc:
        raise ModelError(f"{path}: not a readable ONNX model ({exc})") from exc
    inits = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    model.eval()
    state = model.state_dict()
    named = {k for k in inits if k in state}
    for k in named:
        if tuple(state[k].shape) != inits[k].shape:
            raise ModelError(f"{path}: {k} has shape {inits[k].shape}, the model expects {tuple(state[k].shape)}")
        state[k].copy_(torch.from_numpy(inits[k].copy()))
    # renamed tensors: Conv (folded weight, bias) and MatMul (transposed Linear weight), in node order
    convs, matmuls = [], []
    for node in graph.node:
        ins = [i for i in node.input if i in inits and i not in named]
        if node.op_type == "Conv" and ins:
            convs.append([inits[i] for i in node.input[1:] if i in inits])
        elif node.op_type == "MatMul" and ins:
            matmuls.append(inits[ins[0]])
    param_of = {p: n for n, p in model.named_parameters()}
    pairs = _conv_bn_pairs(model)
    order = _execution_order(model, inputs)
    todo_conv = [m for m in order if isinstance(m, nn.Conv2d) and param_of[m.weight] not in named]
    todo_lin = [m for m in order if isinstance(m, nn.Linear) and param_of[m.weight] not in named]
    if len(todo_conv) != len(convs) or len(todo_lin) != len(matmuls):
        raise ModelError(f"{path}: {len(convs)} folded convolutions and {len(matmuls)} matrix products, the model "
                         f"has {len(todo_conv)} and {len(todo_lin)} to fill (a different config?)")
    with torch.no_grad():
        for conv, arrays in zip(todo_conv, convs):
            w = arrays[0]
            b = arrays[1] if len(arrays) > 1 else np.zeros(w.shape[0], np.float32)
            if tuple(conv.weight.shape) != w.shape:
                raise ModelError(f"{path}: a folded convolution has shape {w.shape}, the model expects "
                                 f"{tuple(conv.weight.shape)}")
            conv.weight.copy_(torch.from_numpy(w.copy()))
            bn = pairs.get(conv)
            if bn is not None:
                bn.weight.fill_(1.0)
                bn.bias.copy_(torch.from_numpy(b.copy()))
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            elif conv.bias is not None:
                conv.bias.copy_(torch.from_numpy(b.copy()))
        for lin, w in zip(todo_lin, matmuls):
            if tuple(lin.weight.shape) != w.T.shape:
                raise ModelError(f"{path}: a matrix product has shape {w.shape}, the model expects "
                                 f"{tuple(lin.weight.shape[::-1])}")
            lin.weight.copy_(torch.from_numpy(w.T.copy()))
        ref = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        feed = {i.name: x.numpy() for i, x in zip(ref.get_inputs(), inputs)}
        want = ref.run(None, feed)[0]
        got = model(*inputs).numpy()
    diff = float(np.max(np.abs(got - want)))
    if not diff <= atol:
        raise ModelError(f"{path}: the rebuilt torch model differs from the ONNX model by {diff:.2e} (> {atol:.0e})")
    return {"tensors": len(inits), "max_abs_diff": diff}


def calibrate_batchnorm(model: nn.Module, batches) -> int:
    """Give every BatchNorm the running statistics of its input on ``batches`` (tuples of forward inputs)
    without changing the function the model computes in evaluation mode; returns how many were calibrated."""
    bns = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    sums = {bn: [0.0, 0.0, 0] for bn in bns}

    def hook(bn, inp, out):
        x = inp[0].detach().double()
        acc = sums[bn]
        acc[0] = acc[0] + x.sum(dim=(0, 2, 3))
        acc[1] = acc[1] + (x * x).sum(dim=(0, 2, 3))
        acc[2] += x.numel() // x.shape[1]

    was_training = model.training
    model.eval()
    hooks = [bn.register_forward_hook(hook) for bn in bns]
    try:
        with torch.no_grad():
            for batch in batches:
                model(*batch)
    finally:
        for h in hooks:
            h.remove()
    with torch.no_grad():
        for bn, (s, ss, n) in sums.items():
            if not n:
                continue
            mean = s / n
            var = torch.clamp(ss / n - mean * mean, min=1e-8)
            # y = w (x - m) / sqrt(v + eps) + b  ==  w' (x - mean) / sqrt(var + eps) + b'
            scale = bn.weight.double() / torch.sqrt(bn.running_var.double() + bn.eps)
            shift = bn.bias.double() - scale * bn.running_mean.double()  # y = scale x + shift
            std = torch.sqrt(var + bn.eps)
            bn.running_mean.copy_(mean)
            bn.running_var.copy_(var)
            bn.weight.copy_(scale * std)
            bn.bias.copy_(shift + scale * mean)
    model.train(was_training)
    return sum(1 for v in sums.values() if v[2])
