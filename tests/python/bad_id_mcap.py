"""Copies a recording (`gcnloc record`) message for message with the `mcap` package, and after
the frame/rgb message of frame id AT inserts one more frame/rgb message: the same image and
header but for the frame id, NEW (a far-future id, as a bug or a damaged recording would
have). Every other message, schema and channel is copied as it is.

usage: bad_id_mcap.py SMALL BAD AT NEW
"""

import struct
import sys

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

small, bad = sys.argv[1], sys.argv[2]
at, new = int(sys.argv[3]), int(sys.argv[4])

with open(small, "rb") as f, open(bad, "wb") as out:
    w = Writer(out, compression=CompressionType.NONE)
    w.start()
    schemas, channels, raw_image, inserted = {}, {}, None, False
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
        if schema is not None and schema.id not in schemas:
            schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channels:
            channels[channel.id] = w.register_channel(
                channel.topic, channel.message_encoding,
                schemas.get(channel.schema_id, 0), channel.metadata)
        cid = channels[channel.id]
        w.add_message(cid, log_time=message.log_time, data=message.data,
                      publish_time=message.publish_time)
        if channel.topic != "frame/rgb" or inserted:
            continue
        if raw_image is None:
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            raw_image = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        image = raw_image.FromString(message.data)
        if struct.unpack_from("<Q", image.gcnloc_header, 0)[0] != at:
            continue
        header = bytearray(image.gcnloc_header)
        struct.pack_into("<Q", header, 0, new)
        image.gcnloc_header = bytes(header)
        w.add_message(cid, log_time=message.log_time, data=image.SerializeToString(),
                      publish_time=message.publish_time)
        inserted = True
    w.finish()
if not inserted:
    sys.exit(f"bad_id_mcap.py: {small} has no frame/rgb message of frame id {at}")
