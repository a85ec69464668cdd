"""Writes a large recording with the `mcap` package: FRAMES frame/rgb images of WIDTH×HEIGHT
(random pixels), in the schema and header layout of the first frame/rgb message of SMALL (a
recording `gcnloc record` made), each with its own frame id and stamp, uncompressed. A test
replays it to show that `gcnloc replay` holds a recording as a stream, not whole.

usage: grow_mcap.py SMALL BIG FRAMES WIDTH HEIGHT
"""

import os
import struct
import sys

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

small, big = sys.argv[1], sys.argv[2]
frames, width, height = (int(a) for a in sys.argv[3:6])

with open(small, "rb") as f:
    first = next((s, c, m) for s, c, m in make_reader(f).iter_messages(topics=["frame/rgb"]))
schema, channel, message = first
pool = descriptor_pool.DescriptorPool()
for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
    pool.Add(fd)
RawImage = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
image = RawImage.FromString(message.data)
pixels = os.urandom(width * height * 3)

with open(big, "wb") as f:
    w = Writer(f, compression=CompressionType.NONE)
    w.start()
    sid = w.register_schema(schema.name, schema.encoding, schema.data)
    cid = w.register_channel("frame/rgb", channel.message_encoding, sid)
    stamp = message.log_time
    for i in range(frames):
        stamp += 33_000_000
        header = bytearray(image.gcnloc_header)
        struct.pack_into("<QQ", header, 0, i + 1, stamp)
        struct.pack_into("<II", header, 52, width, height)
        image.gcnloc_header = bytes(header)
        image.width, image.height, image.step = width, height, width * 3
        image.timestamp.seconds, image.timestamp.nanos = divmod(stamp, 1_000_000_000)
        image.data = pixels
        w.add_message(cid, log_time=stamp, data=image.SerializeToString(), publish_time=stamp)
    w.finish()
