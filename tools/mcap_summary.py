#!/usr/bin/env python3
"""Reads an MCAP recording with the format's own reader (PyPI `mcap`, 1.6.0) and prints
one JSON object: per topic its schema, encoding, message count, first and last log time
(ns), and what a few messages hold (frames in /tf, image formats and JPEG magic, box
counts, scene entities). tests/record.rs runs it on a `graspd run --record` file.

Exit status 3 (with a message on stderr) when the `mcap` package is not installed.

    python3 tools/mcap_summary.py FILE.mcap
"""

import base64
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError as e:  # the test skips its Python part on this
    print(f"mcap_summary: the PyPI package `mcap` is not installed ({e}); "
          "python3 -m pip install mcap==1.6.0", file=sys.stderr)
    sys.exit(3)


def main(path):
    topics = {}
    tf_children = set()
    image_formats = set()
    jpeg_magic_ok = 0
    boxes = {}
    entity_ids = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            t = topics.setdefault(channel.topic, {
                "schema": schema.name if schema else "",
                "schema_encoding": schema.encoding if schema else "",
                "encoding": channel.message_encoding,
                "count": 0, "first_ns": message.log_time, "last_ns": message.log_time,
            })
            t["count"] += 1
            t["first_ns"] = min(t["first_ns"], message.log_time)
            t["last_ns"] = max(t["last_ns"], message.log_time)
            body = json.loads(message.data)
            if channel.topic == "/tf":
                for tr in body["transforms"]:
                    tf_children.add(tr["child_frame_id"])
            elif channel.topic.endswith("/image"):
                image_formats.add(body["format"])
                if base64.b64decode(body["data"])[:2] == b"\xff\xd8":
                    jpeg_magic_ok += 1
            elif channel.topic.endswith("/annotations"):
                boxes[channel.topic] = boxes.get(channel.topic, 0) + len(body["points"])
            elif body.__class__ is dict and "entities" in body:
                ids = entity_ids.setdefault(channel.topic, set())
                ids.update(e["id"] for e in body["entities"])
    print(json.dumps({
        "indexed": summary is not None and len(summary.chunk_indexes) > 0,
        "statistics_messages": summary.statistics.message_count if summary and summary.statistics else None,
        "topics": topics,
        "tf_children": sorted(tf_children),
        "image_formats": sorted(image_formats),
        "jpeg_images": jpeg_magic_ok,
        "boxes": boxes,
        "entities": {k: sorted(v) for k, v in entity_ids.items()},
    }))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    main(sys.argv[1])
