#!/usr/bin/env python3
"""Derives tests/fixtures/cityscapes/ from the team kit's reference files (../shared).

The reference input tensors are exact functions of 8-bit images (the kit's resize produced
uint8 pixels, then the model's normalisation in float32). This script recovers those 8-bit
images, checks that rebuilding the tensors from them in float32 gives the reference tensors
bit for bit, and stores them as PNGs (0.6 MB instead of 9.7 MB of raw floats). The reference
outputs and the source image are copied as they are. Needs numpy and pillow.
"""
import shutil
import sys
from pathlib import Path

import numpy as np
from PIL import Image

repo = Path(__file__).resolve().parent.parent
kit = repo.parent / "shared" / "data" / "cityscapes"
out = repo / "tests" / "fixtures" / "cityscapes"
stem = "frankfurt_000000_000294"
out.mkdir(parents=True, exist_ok=True)

# ESPNet: [1, 3, 512, 1024], BGR planes, ((v - mean) / std) / 255 (models/PROVENANCE.md).
mean = np.array([72.3923111, 82.90893555, 73.15840149], dtype=np.float32)[:, None, None]
std = np.array([45.3192215, 46.15289307, 44.91483307], dtype=np.float32)[:, None, None]
t = np.fromfile(kit / f"{stem}_espnet_input_1x3x512x1024.f32", dtype="<f4").reshape(3, 512, 1024)
v = np.round(t * np.float32(255) * std + mean).astype(np.float32)
assert v.min() >= 0 and v.max() <= 255
rebuilt = ((v - mean) / std) / np.float32(255)
if not np.array_equal(rebuilt.view(np.uint32), t.view(np.uint32)):
    sys.exit("the ESPNet tensor is not an exact function of 8-bit pixels")
bgr = v.astype(np.uint8).transpose(1, 2, 0)
Image.fromarray(bgr[:, :, ::-1].copy(), "RGB").save(out / f"{stem}_espnet_input_512x1024.png", optimize=True)

# PyDNet: [1, 448, 640, 3], RGB, v / 255.
p = np.fromfile(kit / f"{stem}_pydnet_input_1x448x640x3.f32", dtype="<f4").reshape(448, 640, 3)
v = np.round(p * 255).astype(np.float32)
if not np.array_equal((v / np.float32(255)).view(np.uint32), p.view(np.uint32)):
    sys.exit("the PyDNet tensor is not an exact function of 8-bit pixels")
Image.fromarray(v.astype(np.uint8), "RGB").save(out / f"{stem}_pydnet_input_448x640.png", optimize=True)

for name in [f"{stem}_espnet_ids_512x1024.png", f"{stem}_pydnet_448x640.f32", f"{stem}_leftImg8bit.png"]:
    shutil.copyfile(kit / name, out / name)
print("tensors rebuilt bit for bit; fixtures written to", out)
