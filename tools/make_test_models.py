#!/usr/bin/env python3
"""Tiny ONNX models for graspd's tests (tests/data/): graphs whose output is a constant
YOLO tensor (plus 0 x the input, so the input is used), to test the whole ONNX Runtime
path with known outputs, and one with a wrong output shape.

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


if __name__ == "__main__":
    main()
