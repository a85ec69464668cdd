"""Reads an MCAP file with the `mcap` package (not written by gcnloc) and prints, as JSON, the
messages per topic, the schemas, whether every image decodes to its size, and the
localizations (last frame id, class, probability, unknown) and the frame/rgb headers (frame id,
dataset index, class, latitude) in frame order.

usage: read_mcap.py FILE
"""

import base64
import collections
import json
import sys

from mcap.reader import make_reader

counts = collections.Counter()
images_ok, images_bad, schemas = 0, 0, {}
localizations, rgb_headers = [], []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] += 1
        body = json.loads(message.data)
        if schema.name not in schemas:
            schemas[schema.name] = {"encoding": schema.encoding,
                                    "title": json.loads(schema.data).get("title")}
        if schema.name == "gcnloc.Localization":
            localizations.append([body["last_frame_id"], body["class"], body["probability"],
                                  body["unknown"]])
        if schema.name == "foxglove.RawImage":
            pixels = base64.b64decode(body["data"])
            good = len(pixels) == body["step"] * body["height"] and \
                body["gcnloc_header"]["frame_id"] >= 0
            if channel.topic == "frame/rgb":
                h = body["gcnloc_header"]
                rgb_headers.append([h["frame_id"], h["dataset_index"], h["class_id"],
                                    h["latitude"]])
            images_ok += good
            images_bad += not good
print(json.dumps({
    "counts": counts,
    "summary_counts": {summary.channels[c].topic: n
                       for c, n in summary.statistics.channel_message_counts.items()},
    "schemas": schemas,
    "images_ok": images_ok,
    "images_bad": images_bad,
    "localizations": sorted(localizations),
    "rgb_headers": sorted(rgb_headers),
}))
