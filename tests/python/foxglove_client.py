"""A Foxglove WebSocket client (foxglove.websocket.v1, with the `websockets` package): connects
to `gcnloc view`, subscribes to every advertised channel, and prints as JSON what it got —
the server's name, the channels, and per topic how many messages arrived and whether each
decoded (JSON; images of the size they say).

usage: foxglove_client.py PORT WANT TIMEOUT_S   (it stops once frame/rgb and frame/canny
       each brought WANT messages, 3 s after the last message, or at the timeout)
"""

import base64
import collections
import json
import struct
import sys
import time

from websockets.sync.client import connect

port, want, timeout = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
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
while time.monotonic() < deadline and min(counts["frame/rgb"], counts["frame/canny"]) < want:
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
    if channels[sub - 100]["schemaName"] == "foxglove.RawImage":
        bad += len(base64.b64decode(body["data"])) != body["step"] * body["height"]
    counts[topic] += 1
ws.close()
print(json.dumps({"server": info["name"], "op": [info["op"], advertise["op"]],
                  "subprotocol": ws.subprotocol,
                  "topics": sorted(c["topic"] for c in channels.values()),
                  "counts": counts, "bad": bad}))
