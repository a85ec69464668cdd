"""A stranger on a running pipeline's `frame/rgb`, written on the official iceoryx2 binding
(the registry's `iceoryx2` package) with the pipeline's names and layouts from the client's
bundled protocol: `ROUNDS` times it makes a publisher, loans and sends `PER_ROUND` frames of
`WIDTH` x `HEIGHT` RGB with ids near 10^9, waking the readers after each (event "a sample was
sent", as gcnloc's writers do), and deletes the publisher at once: the readers take the frames
while the publisher goes or after it is gone, so that its process may no longer be found. It
prints, as JSON, the ids it sent and how many readers took each sample.

usage: stranger.py NAMESPACE ROUNDS PER_ROUND WIDTH HEIGHT
"""

import ctypes
import json
import sys
import time

import iceoryx2 as iox2

from gcnloc_client.pipeline import Pipeline, _event_id
from gcnloc_client.protocol import ATTRIBUTES, RGB8, FrameHeader


def main():
    namespace = sys.argv[1]
    rounds, per_round, width, height = (int(a) for a in sys.argv[2:6])
    sent = []
    with Pipeline(namespace, "stranger") as p:
        data, events = p._frame_service("frame/rgb")
        notifier = events.notifier_builder().create()
        wake = _event_id(p._topic("frame/rgb"), "a sample was sent")
        size = width * height * 3
        for r in range(rounds):
            publisher = (data.publisher_builder()
                         .initial_max_slice_len(size)
                         .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
                         .create())
            for i in range(per_round):
                header = FrameHeader()
                header.frame_id = 1_000_000_000 + r * per_round + i
                header.stamp_ns = time.time_ns()
                header.width, header.height = width, height
                header.pixel_format, header.attribute = RGB8, ATTRIBUTES["rgb"]
                header.id_stride = 1
                header.class_id = 0
                sample = publisher.loan_slice_uninit(size)
                ctypes.memmove(sample.user_header_ptr, ctypes.byref(header),
                               ctypes.sizeof(header))
                ctypes.memset(sample.payload_ptr, 128, size)
                readers = sample.assume_init().send()
                notifier.notify_with_custom_event_id(wake)
                sent.append({"id": header.frame_id, "readers": readers})
            publisher.delete()
            time.sleep(0.5)
        notifier.delete()
    print(json.dumps(sent))


if __name__ == "__main__":
    main()
