#!/usr/bin/env python3
"""Reference boxes from ultralytics for graspd's YOLO parity test (tests/yolo_parity.rs).

What is compared is the post-processing (score threshold, class choice, NMS, max_det,
letterbox mapping back to image pixels, clipping): the part where graspd differed from
ultralytics. So the model is an ONNX graph of the v8 output layout, [1, 84, 8400] (every
YOLOv8 / YOLO11 / YOLOv5u export at 640 with 80 classes), whose output is a fixed tensor
(+ 0 x the input): the same raw boxes reach both post-processors whatever their resizing
does, and ultralytics' own ONNX predict (AutoBackend, LetterBox, non_max_suppression,
scale_boxes) gives the reference. (A randomly initialised ultralytics export was tried
first: its features vanish, every anchor of a stride gives the same score, and the ties
make the NMS order arbitrary; a trained export cannot be fetched here.)

The raw boxes: 8400 anchors at random centres over the 640 canvas, also past its border and
inside the letterbox padding, sizes 4..400 px, an objectness ~U^30 per anchor (about 12 % of
anchors above 0.02) times class values ~U^2: at conf 0.02 / IoU 0.45 NMS keeps more than
max_det 300 (so the cut is tested), at conf 0.4 / IoU 0.7 fewer. Stored as float16 (then Cast) to keep
the file small.

Images are drawn here in three shapes: 640x480 (padding top and bottom), 480x640 (left
and right), 1280x720 (downscaled by 2).

Writes tests/data/yolo_parity/{v8_layout_640.onnx, reference.json, *.png}. Never a
dependency of the build or of CI: run by hand when the post-processing changes.

    python3 -m venv /tmp/ulv && /tmp/ulv/bin/pip install ultralytics onnx onnxruntime==1.31.1
    YOLO_OFFLINE=1 /tmp/ulv/bin/python tools/yolo_parity_reference.py
"""

import json
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from PIL import Image, ImageDraw

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "data", "yolo_parity")
IMGSZ, CLASSES, ANCHORS = 640, 80, 8400
# (conf, iou, max_det): the setting, where max_det binds, and one where it does not.
RUNS = [(0.02, 0.45, 300), (0.4, 0.7, 300)]
MODEL = "v8_layout_640.onnx"


def raw_output(rng):
    cx = rng.uniform(-40.0, IMGSZ + 40.0, ANCHORS)
    cy = rng.uniform(-40.0, IMGSZ + 40.0, ANCHORS)
    w = np.exp(rng.uniform(np.log(4.0), np.log(400.0), ANCHORS))
    h = w * np.exp(rng.uniform(-0.7, 0.7, ANCHORS))
    obj = rng.uniform(0.0, 1.0, ANCHORS) ** 30
    cls = rng.uniform(0.0, 1.0, (CLASSES, ANCHORS)) ** 2
    out = np.concatenate([np.stack([cx, cy, w, h]), obj[None, :] * cls]).astype(np.float16)
    return out[None, :, :]


def write_model(path, const):
    nodes = [
        helper.make_node("Cast", ["c16"], ["c"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["c", "z"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        "v8_layout_640",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, IMGSZ, IMGSZ])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(const.shape))],
        initializer=[
            numpy_helper.from_array(const, "c16"),
            numpy_helper.from_array(np.zeros((), np.float32), "zero"),
        ],
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    m.ir_version = 9
    # What ultralytics' exporter writes and its AutoBackend reads back.
    meta = {
        "task": "detect",
        "stride": "32",
        "batch": "1",
        "imgsz": f"[{IMGSZ}, {IMGSZ}]",
        "names": str({i: f"class{i}" for i in range(CLASSES)}),
    }
    for k, v in meta.items():
        m.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(m)
    onnx.save(m, path)


def draw_images(rng):
    names = []
    for name, (w, h) in [("wide", (640, 480)), ("tall", (480, 640)), ("hd", (1280, 720))]:
        x = np.linspace(0.0, 1.0, w)[None, :]
        y = np.linspace(0.0, 1.0, h)[:, None]
        rgb = np.stack([90 + 100 * x + 0 * y, 60 + 120 * y + 0 * x, 160 - 80 * x * y], axis=-1)
        img = Image.fromarray(rgb.astype(np.uint8))
        d = ImageDraw.Draw(img)
        for _ in range(12):
            cx, cy, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(10, h / 4)
            d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=tuple(int(v) for v in rng.integers(0, 256, 3)))
        img.save(os.path.join(OUT, f"{name}.png"), optimize=True)
        names.append(f"{name}.png")
    return names


def main():
    from ultralytics import YOLO  # imported late: the rest runs without torch

    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(20261218)
    write_model(os.path.join(OUT, MODEL), raw_output(rng))
    det = YOLO(os.path.join(OUT, MODEL), task="detect")
    names = draw_images(rng)
    runs = []
    for conf, iou, max_det in RUNS:
        images = {}
        for name in names:
            r = det.predict(os.path.join(OUT, name), imgsz=IMGSZ, conf=conf, iou=iou, max_det=max_det, verbose=False)[0]
            images[name] = [
                {"class": int(c), "score": float(s), "xyxy": [float(v) for v in xyxy]}
                for xyxy, c, s in zip(r.boxes.xyxy.tolist(), r.boxes.cls.tolist(), r.boxes.conf.tolist())
            ]
            print(f"conf {conf} iou {iou} max_det {max_det}: {name}: {len(images[name])} boxes")
        runs.append({"conf": conf, "iou": iou, "max_det": max_det, "images": images})
    import ultralytics

    with open(os.path.join(OUT, "reference.json"), "w") as f:
        json.dump(
            {
                "generator": f"ultralytics {ultralytics.__version__} ONNX predict",
                "model": MODEL,
                "imgsz": IMGSZ,
                "classes": CLASSES,
                "runs": runs,
            },
            f,
            indent=0,
        )


if __name__ == "__main__":
    main()
