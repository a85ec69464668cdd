"""A Foxglove WebSocket client (foxglove.websocket.v1, with the `websockets` package): connects
to `gcnloc view`, subscribes to every advertised channel, and prints as JSON what it got —
the server's name, the channels, and per topic how many messages arrived and whether each
decoded (JSON; images of the size they say).

usage: foxglove_client.py PORT WANT TIMEOUT_S [TOPICS]   (it stops once each of TOPICS,
       default frame/rgb,frame/canny, brought WANT messages, 3 s after the last message, or
       at the timeout)

Poses (`foxglove.PoseInFrame`) and their fixes (`foxglove.LocationFix`) are read into
Foxglove's published classes (`foxglove-schemas-protobuf`) with protobuf's JSON parser, which
refuses a field Foxglove's message does not have (gcnloc's `gcnloc_*` fields and the JSON
timestamp aside), and printed as Foxglove reads them.
"""

import base64
import collections
import json
import struct
import sys
import time

import math

from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf import json_format
from websockets.sync.client import connect

port, want, timeout = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
awaited = sys.argv[4].split(",") if len(sys.argv) > 4 else ["frame/rgb", "frame/canny"]


def as_foxglove(cls, body):
    fields = {k: v for k, v in body.items() if not k.startswith("gcnloc_") and k != "timestamp"}
    return json_format.ParseDict(fields, cls())


poses, fixes = [], []
deadline = time.monotonic() + timeout
ws = None
while ws is None:
    try:
        ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"])
    except OSError:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.1)
info = json.loads(ws.recv(timeout=10))
advertise = json.loads(ws.recv(timeout=10))
channels = {c["id"]: c for c in advertise["channels"]}
ws.send(json.dumps({"op": "subscribe",
                    "subscriptions": [{"id": 100 + c, "channelId": c} for c in channels]}))
time.sleep(0.5)  # the server reads the subscription between its sends
print("subscribed", file=sys.stderr, flush=True)
counts, bad, last = collections.Counter(), 0, None
while time.monotonic() < deadline and min(counts[t] for t in awaited) < want:
    if last is not None and time.monotonic() - last > 3:
        break
    try:
        data = ws.recv(timeout=0.5)
    except TimeoutError:
        continue
    last = time.monotonic()
    if isinstance(data, str):
        continue
    op, sub, stamp = struct.unpack_from("<BIQ", data)
    topic = channels[sub - 100]["topic"]
    body = json.loads(data[13:])
    schema = channels[sub - 100]["schemaName"]
    if schema == "foxglove.RawImage":
        bad += len(base64.b64decode(body["data"])) != body["step"] * body["height"]
    if schema == "foxglove.PoseInFrame":
        m = as_foxglove(PoseInFrame, body)
        q = m.pose.orientation
        poses.append({"frame": m.frame_id, "x": m.pose.position.x, "y": m.pose.position.y,
                      "heading": 2 * math.atan2(q.z, q.w),
                      "class": body["gcnloc_pose"]["class"]})
    if schema == "foxglove.LocationFix":
        m = as_foxglove(LocationFix, body)
        fixes.append({"latitude": m.latitude, "longitude": m.longitude,
                      "covariance": list(m.position_covariance)})
    counts[topic] += 1
ws.close()
print(json.dumps({"server": info["name"], "op": [info["op"], advertise["op"]],
                  "subprotocol": ws.subprotocol,
                  "topics": sorted(c["topic"] for c in channels.values()),
                  "schemas": {c["topic"]: c["schemaName"] for c in channels.values()},
                  "counts": counts, "bad": bad, "poses": poses, "fixes": fixes}))
