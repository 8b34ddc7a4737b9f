#!/usr/bin/env python3
"""Tiny ONNX models for graspd's tests (tests/data/): graphs whose output is a constant
YOLO tensor (plus 0 x the input, so the input is used), to test the whole ONNX Runtime
path with known outputs, and one with a wrong output shape. Two more have three outputs:
raw YOLOv5 Detect heads (logits, strides 8/16/32, default anchors) holding the same boxes,
one as [1, 3, G, G, 5+C], one as [1, 3*(5+C), G, G] with the outputs in another order.

    pip install onnx==1.23.2 && python3 tools/make_test_models.py
"""

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "data")
S = 64  # input size


def model(name, const):
    const = np.asarray(const, dtype=np.float32)
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["c", "z"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        name,
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, S, S])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(const.shape))],
        initializer=[numpy_helper.from_array(const, "c"), numpy_helper.from_array(np.zeros((), np.float32), "zero")],
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    m.ir_version = 9
    onnx.checker.check_model(m)
    onnx.save(m, os.path.join(OUT, name + ".onnx"))


def raw_model(name, consts):
    """A model whose outputs `head0`, `head1`, ... are the constant tensors `consts`."""
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
    ]
    outputs, inits = [], [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    for i, c in enumerate(consts):
        c = np.asarray(c, dtype=np.float32)
        nodes.append(helper.make_node("Add", [f"c{i}", "z"], [f"head{i}"]))
        inits.append(numpy_helper.from_array(c, f"c{i}"))
        outputs.append(helper.make_tensor_value_info(f"head{i}", TensorProto.FLOAT, list(c.shape)))
    graph = helper.make_graph(
        nodes,
        name,
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, S, S])],
        outputs,
        initializer=inits,
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    m.ir_version = 9
    onnx.checker.check_model(m)
    onnx.save(m, os.path.join(OUT, name + ".onnx"))


def logit(p):
    return float(np.log(p / (1.0 - p)))


# YOLOv5's default anchors (w, h in input px) per stride 8, 16, 32.
ANCHORS = [[(10, 13), (16, 30), (33, 23)], [(30, 61), (62, 45), (59, 119)], [(116, 90), (156, 198), (373, 326)]]


def raw_heads():
    """Permuted heads [1, 3, G, G, 8] for S = 64, the inverse of the Detect layer's decode:
    x = (2 sig(tx) - 0.5 + gx) s, w = (2 sig(tw))^2 a_w, score = sig(obj) sig(cls)."""
    f = 8
    heads = [np.full((1, 3, S >> (3 + i), S >> (3 + i), f), -10.0, np.float32) for i in range(3)]
    # (level, anchor, (cx, cy, w, h) input px, objectness, class probabilities)
    boxes = [
        (0, 0, (20, 28, 8, 8), 0.95, (0.95, 0.01, 0.01)),  # orange
        (0, 1, (20.5, 28, 8, 8), 0.9, (0.9, 0.01, 0.01)),  # duplicate, suppressed by NMS
        (1, 0, (40, 30, 10, 6), 0.9, (0.01, 0.1, 0.8)),  # bowl
        (0, 2, (20, 4, 8, 4), 0.9, (0.9, 0.01, 0.01)),  # in the letterbox padding: degenerate
    ]
    for level, a, (cx, cy, w, h), obj, probs in boxes:
        s = 8 << level
        gx, gy = int(cx // s), int(cy // s)
        aw, ah = ANCHORS[level][a]
        v = heads[level][0, a, gy, gx]
        v[0] = logit((cx / s - gx + 0.5) / 2)
        v[1] = logit((cy / s - gy + 0.5) / 2)
        v[2] = logit(np.sqrt(w / aw) / 2)
        v[3] = logit(np.sqrt(h / ah) / 2)
        v[4] = logit(obj)
        v[5:] = [logit(p) for p in probs]
    heads[2][0, 0, 0, 0, 4] = float("nan")  # NaN objectness: dropped and counted
    return heads


def main():
    os.makedirs(OUT, exist_ok=True)
    a = 16  # anchors
    nan = float("nan")
    # Boxes in input px (cx, cy, w, h); 3 classes (orange, bottle, bowl).
    boxes = [
        ((20, 28, 8, 8), (0.9, 0.0, 0.0)),  # orange
        ((20.5, 28, 8, 8), (0.8, 0.0, 0.0)),  # duplicate, suppressed by NMS
        ((40, 30, 10, 6), (0.0, 0.1, 0.7)),  # bowl
        ((nan, 30, 10, 6), (0.9, 0.0, 0.0)),  # NaN: dropped and counted
        ((30, 30, 0, 6), (0.0, 0.9, 0.0)),  # zero width: dropped and counted
    ]
    v8 = np.zeros((1, 7, a), np.float32)
    v5 = np.zeros((1, a, 8), np.float32)
    for k, (b, s) in enumerate(boxes):
        v8[0, :4, k] = b
        v8[0, 4:, k] = s
        v5[0, k, :4] = b
        v5[0, k, 4] = 1.0
        v5[0, k, 5:] = s
    model("yolo_v8_const", v8)
    model("yolo_v5_const", v5)
    model("yolo_bad_shape", np.zeros((1, 3, 8, 8), np.float32))
    heads = raw_heads()
    raw_model("yolo_v5_raw_permuted", heads)
    # [1, 3, G, G, F] -> [1, 3, F, G, G] -> [1, 3F, G, G]; outputs ordered stride 32, 8, 16.
    chans = [h.transpose(0, 1, 4, 2, 3).reshape(1, -1, h.shape[2], h.shape[3]) for h in heads]
    raw_model("yolo_v5_raw_channels", [chans[2], chans[0], chans[1]])


if __name__ == "__main__":
    main()
