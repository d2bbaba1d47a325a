"""Which part of an exported detector stays in float when the rest is quantized to INT8.

SiLU: ``x * sigmoid(x)`` exported as a Sigmoid and a Mul. An NPU fuses it into the convolution before it and
rounds once, at the SiLU's output; ONNX Runtime's QDQ quantizer, left alone, rounds the convolution's output (the
pre-activation, whose range is several times wider than the SiLU's), the sigmoid and the product: three roundings,
the first of them coarse. ``silu_nodes`` finds the pairs so that they can run in float between a dequantized
convolution output and the quantized input of the next layer, as the NPU computes them.

The tail of the head: for every graph output, the nodes between it and the nearest Conv above it, that Conv
included. For the rknn head that is the last 1x1 convolution of each box and class branch and the Sigmoid /
ReduceSum / Clip after it. Those convolutions write the DFL logits and score logits straight into the outputs, where
one INT8 step of a logit is a visible shift of a box edge (the DFL softmax sharpens it) or a score; they are 6 of the
model's ~90 convolutions and a few percent of its MACs. Found by walking the graph, not by node names, so it holds
for any model whose outputs end in convolutions and for graphs that an optimizer renamed.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HeadTail:
    nodes: list[str]                   # node names to keep in float (ORT nodes_to_exclude)
    ranges: list[tuple[str, str]]      # (input tensor of the Conv, graph output): RKNN hybrid custom ranges
    convs: list[str]                   # the Conv nodes among them


def head_tail(model) -> HeadTail:
    """The head tail of an ``onnx.ModelProto`` (see the module docstring)."""
    producer = {o: n for n in model.graph.node for o in n.output}
    nodes: list[str] = []
    ranges: list[tuple[str, str]] = []
    convs: list[str] = []
    for out in model.graph.output:
        stack, seen = [out.name], set()
        while stack:
            node = producer.get(stack.pop())
            if node is None or id(node) in seen:
                continue  # a graph input or an initializer
            seen.add(id(node))
            if node.op_type == "Constant":
                continue  # Clip's bounds: nothing to quantize
            if node.name not in nodes:
                nodes.append(node.name)
            if node.op_type == "Conv":
                if node.name not in convs:
                    convs.append(node.name)
                ranges.append((node.input[0], out.name))
            else:
                stack.extend(node.input)
    return HeadTail(nodes, ranges, convs)


def conv_share(model, names) -> dict:
    """The share of the model's convolution weights and multiply-accumulates that the Conv nodes ``names`` hold:
    what keeping them in float costs in size (4 or 2 bytes a weight instead of 1) and compute."""
    import numpy as np
    import onnx

    inferred = onnx.shape_inference.infer_shapes(model)
    shapes = {v.name: [d.dim_value for d in v.type.tensor_type.shape.dim]
              for v in (*inferred.graph.value_info, *inferred.graph.output)}
    weights = {i.name: list(i.dims) for i in model.graph.initializer}
    names = set(names)
    total = kept = np.zeros(2)
    for node in model.graph.node:
        if node.op_type != "Conv" or node.input[1] not in weights:
            continue
        w = float(np.prod(weights[node.input[1]]))
        out = shapes.get(node.output[0]) or [0, 0, 0, 0]
        cost = np.array([w, w * float(np.prod(out[2:]))])
        total = total + cost
        if node.name in names:
            kept = kept + cost
    return {"convs": len(names), "weights_share": round(float(kept[0] / max(total[0], 1)), 4),
            "macs_share": round(float(kept[1] / max(total[1], 1)), 4)}


def silu_nodes(model) -> list[str]:
    """Names of the Sigmoid and Mul nodes that compute ``x * sigmoid(x)`` (each SiLU's pair)."""
    producer = {o: n for n in model.graph.node for o in n.output}
    names: list[str] = []
    for node in model.graph.node:
        if node.op_type != "Mul" or len(node.input) != 2:
            continue
        for x, s in (node.input, node.input[::-1]):
            sig = producer.get(s)
            if sig is not None and sig.op_type == "Sigmoid" and sig.input[0] == x:
                names += [sig.name, node.name]
                break
    return names
