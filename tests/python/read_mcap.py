"""Reads an MCAP file with the `mcap` package (not written by gcnloc) and prints, as JSON, the
messages per topic, the schemas, whether every image decodes to its size, and the
localizations (last frame id, class, probability, unknown) and the frame/rgb headers (frame id,
dataset index, class, latitude) in frame order.

Poses (`foxglove.PoseInFrame`) and their fixes (`foxglove.LocationFix`) are read into
Foxglove's published classes (`foxglove-schemas-protobuf`) with protobuf's JSON parser, which
refuses a field Foxglove's message does not have (gcnloc's own `gcnloc_*` fields and the
JSON timestamp aside): the position and heading printed are what Foxglove reads.

Images in protobuf are decoded twice: with the recording's own schema (its FileDescriptorSet,
loaded into a fresh descriptor pool, as Foxglove and mcap-protobuf-support do) and with
Foxglove's published classes (the `foxglove-schemas-protobuf` package), which must read the
same width, height, encoding, step and pixels; and the recording's RawImage must declare each
of Foxglove's fields with its number and type (`schema_matches_foxglove`).

usage: read_mcap.py FILE
"""

import base64
import collections
import json
import math
import struct
import sys

from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix as FoxgloveLocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame as FoxglovePoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as FoxgloveRawImage
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
from mcap.reader import make_reader
from PIL import Image


def protobuf_class(schema):
    """The message class of a protobuf schema, built from the schema alone."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def matches_foxglove(cls):
    """Whether the class declares every field of Foxglove's RawImage with its number and type."""
    ours = {f.name: (f.number, f.type, f.message_type and f.message_type.full_name)
            for f in cls.DESCRIPTOR.fields}
    return all(ours.get(f.name) == (f.number, f.type, f.message_type and f.message_type.full_name)
               for f in FoxgloveRawImage.DESCRIPTOR.fields)


def raw_image(cls, data):
    """A protobuf RawImage as the JSON body of the JSON encoding, checked against Foxglove's class."""
    m, fox = cls.FromString(data), FoxgloveRawImage.FromString(data)
    same = all(getattr(m, k) == getattr(fox, k)
               for k in ("width", "height", "encoding", "step", "data", "frame_id"))
    h = m.gcnloc_header
    frame_id, dataset_index, latitude = struct.unpack_from("<QxxxxxxxxQd", h, 0)
    (class_id,) = struct.unpack_from("<I", h, 48)
    return same, {"data": m.data, "step": m.step, "height": m.height, "width": m.width,
                  "encoding": m.encoding,
                  "gcnloc_header": {"frame_id": frame_id, "dataset_index": dataset_index,
                                    "class_id": class_id,
                                    "latitude": None if math.isnan(latitude) else latitude}}


def as_foxglove(cls, body):
    """The body as Foxglove's class reads it: every field but gcnloc's own and the timestamp
    (JSON's {sec, nsec}, which protobuf's JSON form writes as a string) must be Foxglove's."""
    fields = {k: v for k, v in body.items() if not k.startswith("gcnloc_") and k != "timestamp"}
    return json_format.ParseDict(fields, cls())


def yaw(q):
    """The heading of a rotation about z (x, y = 0)."""
    return 2 * math.atan2(q.z, q.w)


def decodes(body):
    """Whether the pixels make an image of the size the message says."""
    mode = {"rgb8": "RGB", "mono8": "L"}.get(body["encoding"])
    if mode is None or len(body["data"]) != body["step"] * body["height"]:
        return False
    img = Image.frombytes(mode, (body["width"], body["height"]), body["data"])
    return img.size == (body["width"], body["height"])


counts = collections.Counter()
images_ok, images_bad, schemas, classes = 0, 0, {}, {}
schema_matches_foxglove = None
localizations, rgb_headers, poses, fixes = [], [], [], []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] += 1
        if schema.encoding == "protobuf":
            if schema.name not in classes:
                classes[schema.name] = protobuf_class(schema)
                schemas[schema.name] = {"encoding": schema.encoding, "title": schema.name,
                                        "message_encoding": channel.message_encoding}
                schema_matches_foxglove = matches_foxglove(classes[schema.name])
            same, body = raw_image(classes[schema.name], message.data)
        else:
            body, same = json.loads(message.data), True
            if schema.name not in schemas:
                schemas[schema.name] = {"encoding": schema.encoding,
                                        "title": json.loads(schema.data).get("title"),
                                        "message_encoding": channel.message_encoding}
            if schema.name == "foxglove.RawImage":
                body["data"] = base64.b64decode(body["data"])
        if schema.name == "gcnloc.Localization":
            localizations.append([body["last_frame_id"], body["class"], body["probability"],
                                  body["unknown"]])
        if schema.name == "foxglove.PoseInFrame":
            fox = as_foxglove(FoxglovePoseInFrame, body)
            g = body["gcnloc_pose"]
            poses.append({"last_frame_id": g["last_frame_id"], "class": g["class"],
                          "x": fox.pose.position.x, "y": fox.pose.position.y,
                          "heading": yaw(fox.pose.orientation), "frame": fox.frame_id,
                          "positioned": g["positioned"], "latitude": g["latitude"],
                          "longitude": g["longitude"], "route_m": g["route_m"],
                          "probability": g["probability"], "covariance": g["covariance"],
                          "stamp": [body["timestamp"]["sec"], body["timestamp"]["nsec"]]})
        if schema.name == "foxglove.LocationFix":
            fox = as_foxglove(FoxgloveLocationFix, body)
            fixes.append({"latitude": fox.latitude, "longitude": fox.longitude,
                          "covariance": list(fox.position_covariance),
                          "covariance_type": fox.position_covariance_type,
                          "stamp": [body["timestamp"]["sec"], body["timestamp"]["nsec"]]})
        if schema.name == "foxglove.RawImage":
            good = same and decodes(body) and body["gcnloc_header"]["frame_id"] >= 0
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
    "schema_matches_foxglove": schema_matches_foxglove,
    "images_ok": images_ok,
    "images_bad": images_bad,
    "localizations": sorted(localizations),
    "rgb_headers": sorted(rgb_headers),
    "poses": sorted(poses, key=lambda p: p["last_frame_id"]),
    "fixes": sorted(fixes, key=lambda f: f["stamp"]),
}))
