"""Writes a ROS 2 bag of a folder's frames with the `rosbags` package (an implementation of
rosbag2 independent of gcnloc): the frames as sensor_msgs/msg/Image (rgb8) or, with --jpeg,
sensor_msgs/msg/CompressedImage, and a sensor_msgs/msg/NavSatFix at each frame's position
(the folder's poses.csv: name,latitude,longitude), frame i stamped start + i × period.

    write_rosbag.py BAG FOLDER [--jpeg [--keep-jpeg DIR]] [--storage mcap|sqlite3]
                    [--second-image-topic]

With --keep-jpeg, the JPEG files put in the bag are also written to DIR (NAME.jpg, and a
poses.csv of them): a folder dataset of exactly the bag's images.
"""

import argparse
import csv
import pathlib

import numpy as np
from PIL import Image as Pil
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bag")
    ap.add_argument("folder")
    ap.add_argument("--jpeg", action="store_true")
    ap.add_argument("--keep-jpeg")
    ap.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    ap.add_argument("--second-image-topic", action="store_true",
                    help="the frames on /camera/left/image_raw too")
    ap.add_argument("--start-ns", type=int, default=1_780_308_000_000_000_000)
    ap.add_argument("--period-ns", type=int, default=500_000_000)
    a = ap.parse_args()

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Fix, Status = T["sensor_msgs/msg/NavSatFix"], T["sensor_msgs/msg/NavSatStatus"]
    folder = pathlib.Path(a.folder)
    with open(folder / "poses.csv", newline="") as f:
        rows = list(csv.DictReader(f))

    kept = pathlib.Path(a.keep_jpeg) if a.keep_jpeg else None
    if kept:
        kept.mkdir(parents=True)
        with open(kept / "poses.csv", "w") as f:
            f.write("name,latitude,longitude\n")
            for row in rows:
                f.write(f"{pathlib.Path(row['name']).stem}.jpg,{row['latitude']},{row['longitude']}\n")
    storage = StoragePlugin.MCAP if a.storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(a.bag, version=9, storage_plugin=storage) as w:
        image_type = ("sensor_msgs/msg/CompressedImage" if a.jpeg
                      else "sensor_msgs/msg/Image")
        cameras = [w.add_connection("/camera/image_raw", image_type, typestore=ts)]
        if a.second_image_topic:
            cameras.append(w.add_connection("/camera/left/image_raw", image_type,
                                            typestore=ts))
        gps = w.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        for i, row in enumerate(rows):
            t = a.start_ns + i * a.period_ns
            header = Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="camera")
            fix = Fix(header=header, status=Status(status=0, service=1),
                      latitude=float(row["latitude"]), longitude=float(row["longitude"]),
                      altitude=0.0, position_covariance=np.zeros(9),
                      position_covariance_type=0)
            w.write(gps, t, ts.serialize_cdr(fix, "sensor_msgs/msg/NavSatFix"))
            img = Pil.open(folder / row["name"]).convert("RGB")
            if a.jpeg:
                import io
                buf = io.BytesIO()
                img.save(buf, format="JPEG", quality=95)
                if kept:
                    (kept / f"{pathlib.Path(row['name']).stem}.jpg").write_bytes(buf.getvalue())
                msg = T["sensor_msgs/msg/CompressedImage"](
                    header=header, format="jpeg",
                    data=np.frombuffer(buf.getvalue(), dtype=np.uint8))
            else:
                px = np.asarray(img, dtype=np.uint8)
                msg = T["sensor_msgs/msg/Image"](
                    header=header, height=px.shape[0], width=px.shape[1], encoding="rgb8",
                    is_bigendian=0, step=px.shape[1] * 3, data=px.reshape(-1))
            data = ts.serialize_cdr(msg, image_type)
            for camera in cameras:
                w.write(camera, t, data)


if __name__ == "__main__":
    main()
