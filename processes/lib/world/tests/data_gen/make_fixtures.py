#!/usr/bin/env python3
"""Writes the point-cloud fixtures the loader tests read, with the tools other people use.

PLY files are written by PyPI's `plyfile` (ASCII and binary little-endian). PCD files are
written exactly as PCL's `pcl::PCDWriter` lays them out (format v0.7: the comment line, VERSION,
FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS, DATA), ASCII and binary, because
installing PCL or open3d is out of proportion for a fixture. The same terrain patch goes into
every file, so the tests can check all formats read the same points.

Usage: make_fixtures.py OUTPUT_DIR
"""
import math
import struct
import sys
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement


def terrain_points():
    """A 12 x 10 patch of a gentle hill sampled every 0.5 m, with a colour per point."""
    pts = []
    for j in range(10):
        for i in range(12):
            x = -3.0 + 0.5 * i
            y = -2.0 + 0.5 * j
            z = 0.8 * math.exp(-(x * x + y * y) / 4.0) + 0.05 * i
            pts.append((x, y, z, (20 * i) % 256, (25 * j) % 256, 128))
    return pts


def write_ply(out: Path, pts):
    # ASCII: float32 x y z with uchar colour between y and z, plus a face element with a list.
    ascii_vertices = np.array(
        [(x, y, r, z, g, b) for x, y, z, r, g, b in pts],
        dtype=[("x", "f4"), ("y", "f4"), ("red", "u1"), ("z", "f4"), ("green", "u1"), ("blue", "u1")],
    )
    faces = np.array([([0, 1, 12],), ([1, 13, 12],)], dtype=[("vertex_indices", "i4", (3,))])
    PlyData(
        [PlyElement.describe(ascii_vertices, "vertex"), PlyElement.describe(faces, "face")],
        text=True,
        comments=["cinepilot terrain fixture"],
    ).write(str(out / "terrain_ascii.ply"))
    # Binary little-endian: float64 coordinates and a float32 intensity.
    binary_vertices = np.array(
        [(x, y, z, 0.5, r) for x, y, z, r, g, b in pts],
        dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("intensity", "f4"), ("red", "u1")],
    )
    PlyData([PlyElement.describe(binary_vertices, "vertex")], text=False, byte_order="<").write(
        str(out / "terrain_binary.ply")
    )


def pcd_header(fields, sizes, types, counts, n, data):
    return (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\n"
        f"SIZE {' '.join(map(str, sizes))}\n"
        f"TYPE {' '.join(types)}\n"
        f"COUNT {' '.join(map(str, counts))}\n"
        f"WIDTH {n}\n"
        "HEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\n"
        f"DATA {data}\n"
    )


def pack_rgb(r, g, b):
    return (r << 16) | (g << 8) | b


def write_pcd(out: Path, pts):
    f32 = lambda v: float(np.float32(v))
    # PCL writes ASCII floats with up to 8 significant digits and rgb as a packed integer.
    lines = [
        f"{f32(x):.8g} {f32(y):.8g} {f32(z):.8g} {pack_rgb(r, g, b)}" for x, y, z, r, g, b in pts
    ]
    (out / "terrain_ascii.pcd").write_text(
        pcd_header(["x", "y", "z", "rgb"], [4, 4, 4, 4], ["F", "F", "F", "U"], [1, 1, 1, 1], len(pts), "ascii")
        + "\n".join(lines)
        + "\n"
    )
    body = b"".join(struct.pack("<fffI", x, y, z, pack_rgb(r, g, b)) for x, y, z, r, g, b in pts)
    (out / "terrain_binary.pcd").write_bytes(
        pcd_header(["x", "y", "z", "rgb"], [4, 4, 4, 4], ["F", "F", "F", "U"], [1, 1, 1, 1], len(pts), "binary").encode()
        + body
    )


def write_xyz(out: Path, pts):
    f32 = lambda v: float(np.float32(v))
    (out / "terrain.xyz").write_text(
        "# x y z intensity\n" + "".join(f"{f32(x):.9g} {f32(y):.9g} {f32(z):.9g} 0.5\n" for x, y, z, *_ in pts)
    )


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    pts = terrain_points()
    write_ply(out, pts)
    write_pcd(out, pts)
    write_xyz(out, pts)


if __name__ == "__main__":
    main()
