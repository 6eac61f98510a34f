"""A real photo as a barrel lens would have imaged it, for the lens tests.

OpenCV does the warp (``cv2.undistortPoints`` of every raw pixel, then
``cv2.remap`` of the original, taken as the ideal pinhole image), and the
lens's coefficients are written into the photo's DJI XMP as ``DewarpData``
(``fx, fy, cx, cy`` from the photo centre, ``k1 k2 p1 p2 k3``), with the
original EXIF kept. Used by ``test_lens.py`` and, through the command line,
by the browser test (``scripts/test.sh``). Output goes where the caller says
(a temporary folder): never into the repository.

    python tests/oracle/lens_photo.py SOURCE.JPG OUT.jpg
"""
import re
import struct
import sys

import cv2
import numpy as np

# Brighton's FC300S nominal K with a strong, monotonic barrel lens (raw corner at
# 0.98 focal lengths, about 430 px of distortion there).
BRIGHTON_K = np.array([[2340.4, 0, 1999.5], [0, 2340.4, 1124.5], [0, 0, 1]])
BARREL_D = [-0.25, 0.10, 0.0005, -0.0003, 0.0]


def cv_undistort(K, D, raw_px):
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    out = cv2.undistortPoints(np.asarray(raw_px, float).reshape(-1, 1, 2), K, np.array(D), None, None, K, crit)
    return out.reshape(-1, 2)


def with_dewarp_xmp(jpeg_bytes, source_bytes, K, D):
    """`jpeg_bytes` with the APP1 segments (EXIF, XMP) of `source_bytes`, the
    XMP given a DJI DewarpData attribute for K and D."""
    h, w = cv2.imdecode(np.frombuffer(jpeg_bytes, np.uint8), cv2.IMREAD_GRAYSCALE).shape
    dx, dy = K[0, 2] - (w - 1) / 2, K[1, 2] - (h - 1) / 2
    values = [K[0, 0], K[1, 1], dx, dy] + list(D[:5])
    attr = ('drone-dji:DewarpData="2026-12-17;' + ",".join(f"{v:.12g}" for v in values) + '" drone-dji:DewarpFlag="0" ').encode()
    segments, i = [], 2
    while source_bytes[i] == 0xFF and source_bytes[i + 1] != 0xDA:
        marker = source_bytes[i + 1]
        (length,) = struct.unpack(">H", source_bytes[i + 2 : i + 4])
        body = source_bytes[i + 4 : i + 2 + length]
        if marker == 0xE1:
            if body.startswith(b"http://ns.adobe.com/xap/1.0/\x00"):
                body, n = re.subn(rb"(<rdf:Description\s)", rb"\1" + attr, body, count=1)
                assert n == 1, "no rdf:Description in the XMP"
            segments.append(b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body)
        i += 2 + length
    return jpeg_bytes[:2] + b"".join(segments) + jpeg_bytes[2:]


def barrel_photo(source, out, K=BRIGHTON_K, D=BARREL_D):
    """Writes `source` as seen through the lens (K, D) to `out`, tagged."""
    src_bytes = open(source, "rb").read()
    img = cv2.imdecode(np.frombuffer(src_bytes, np.uint8), cv2.IMREAD_COLOR)
    h, w = img.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = cv_undistort(K, D, np.stack([u.ravel(), v.ravel()], 1)).reshape(h, w, 2)
    raw = cv2.remap(img, ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    ok, enc = cv2.imencode(".jpg", raw, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok, "JPEG encoding failed"
    with open(out, "wb") as f:
        f.write(with_dewarp_xmp(enc.tobytes(), src_bytes, K, D))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    barrel_photo(sys.argv[1], sys.argv[2])
