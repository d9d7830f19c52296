"""Timing of gi_bench.points on a synthetic multi-room scene (no generator needed).

Builds a grid of rooms (walls, floor and ceiling slabs, tables, chairs, cabinets against
walls, beds, cylinders, balls: about 300 solids), tessellated to the requested detail, then
times 20,000 scene points and 2,097,152 query points (the default preset's counts).

    .venv/bin/python perf/bench_points_synthetic.py [--density 6] [--rooms 4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gi_bench.generators.geometry import TriSoup, add_box, add_cylinder, add_sphere
from gi_bench.points import sample_query_points, sample_scene_points
from gi_bench.scene import Light, Material, Scene


def build_scene(rooms: int, density: float, seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    w, d, h, t = 5.0, 4.0, 2.8, 0.2
    width, depth = rooms * w, rooms * d
    scene = Scene()
    scene.materials["white"] = Material("white", (0.7, 0.7, 0.7))
    scene.materials["wood"] = Material("wood", (0.5, 0.35, 0.2))
    scene.materials["lamp"] = Material("lamp", (0.8, 0.8, 0.8), emission=(4.0, 4.0, 3.5))

    def part(name: str, material: str, build) -> None:
        soup = TriSoup()
        solid = build(soup)
        scene.solids.append(solid)
        scene.meshes.append(soup.to_mesh(name, material, name.split("_")[0]))

    part("floor", "wood", lambda s: add_box(s, (width / 2, depth / 2, -t / 2), (width + 2 * t, depth + 2 * t, t),
                                            density=density, exposed={k: k == "+z" for k in
                                                                      ("-x", "+x", "-y", "+y", "-z", "+z")}))
    part("ceiling", "white", lambda s: add_box(s, (width / 2, depth / 2, h + t / 2),
                                               (width + 2 * t, depth + 2 * t, t), density=density,
                                               exposed={k: k == "-z" for k in
                                                        ("-x", "+x", "-y", "+y", "-z", "+z")}))
    for j in range(rooms + 1):  # walls along x at y = j * d
        y = j * d
        part(f"wall_x{j}", "white", lambda s, y=y: add_box(s, (width / 2, y, h / 2), (width + 2 * t, t, h),
                                                          density=density))
    for i in range(rooms + 1):  # walls along y at x = i * w
        x = i * w
        part(f"wall_y{i}", "white", lambda s, x=x: add_box(s, (x, depth / 2, h / 2), (t, depth, h),
                                                          density=density))
    for ri in range(rooms):
        for rj in range(rooms):
            x0, y0 = ri * w + t / 2, rj * d + t / 2
            cx, cy = x0 + 2.0 + rng.uniform(-0.3, 0.3), y0 + 1.8 + rng.uniform(-0.3, 0.3)
            yaw = float(rng.uniform(0, np.pi))
            # table: top + 4 legs
            part(f"table_{ri}{rj}", "wood", lambda s, cx=cx, cy=cy, yaw=yaw:
                 add_box(s, (cx, cy, 0.74), (1.2, 0.8, 0.04), yaw=yaw, density=density))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    c, sn = np.cos(yaw), np.sin(yaw)
                    lx, ly = sx * 0.55, sy * 0.35
                    px, py = cx + c * lx - sn * ly, cy + sn * lx + c * ly
                    part(f"leg_{ri}{rj}{sx}{sy}", "wood", lambda s, px=px, py=py, yaw=yaw:
                         add_box(s, (px, py, 0.36), (0.05, 0.05, 0.72), yaw=yaw, density=density))
            # two chairs: seat, back, 4 legs
            for k in (-1, 1):
                qx, qy = cx + k * 1.0, cy
                part(f"seat_{ri}{rj}{k}", "wood", lambda s, qx=qx, qy=qy:
                     add_box(s, (qx, qy, 0.45), (0.45, 0.45, 0.04), density=density))
                part(f"back_{ri}{rj}{k}", "wood", lambda s, qx=qx, qy=qy, k=k:
                     add_box(s, (qx + k * 0.2, qy, 0.7), (0.04, 0.45, 0.5), density=density))
                for sx in (-1, 1):
                    for sy in (-1, 1):
                        part(f"cleg_{ri}{rj}{k}{sx}{sy}", "wood", lambda s, qx=qx, qy=qy, sx=sx, sy=sy:
                             add_box(s, (qx + sx * 0.2, qy + sy * 0.2, 0.215), (0.04, 0.04, 0.43),
                                     density=density))
            # cabinet against the -y wall, bed, cylinder, lamp ball
            part(f"cabinet_{ri}{rj}", "wood", lambda s, x0=x0, y0=y0:
                 add_box(s, (x0 + 1.0, y0 + 0.3, 0.9), (1.2, 0.6, 1.8), density=density,
                         exposed={"-y": False, "-z": False}))
            part(f"bed_{ri}{rj}", "white", lambda s, x0=x0, y0=y0:
                 add_box(s, (x0 + 3.9, y0 + 2.4, 0.25), (1.4, 2.0, 0.5), density=density))
            part(f"stool_{ri}{rj}", "wood", lambda s, x0=x0, y0=y0:
                 add_cylinder(s, (x0 + 0.6, y0 + 3.2, 0.25), 0.2, 0.5, density=density))
            part(f"lamp_{ri}{rj}", "lamp", lambda s, x0=x0, y0=y0:
                 add_sphere(s, (x0 + 0.6, y0 + 3.2, 0.65), 0.15, density=density))
            tr = np.eye(4)
            tr[:3, 3] = (ri * w + w / 2, rj * d + d / 2, h - 0.01)
            scene.lights.append(Light(f"light_{ri}{rj}", "rect", tr, intensity=20.0, width=1.0, height=0.6))
    return scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", type=int, default=4, help="rooms per side (rooms² rooms)")
    ap.add_argument("--density", type=float, default=6.0, help="tessellation cells per metre")
    ap.add_argument("--scene-points", type=int, default=20_000)
    ap.add_argument("--query-points", type=int, default=2_097_152)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    scene = build_scene(args.rooms, args.density)
    print(f"scene: {len(scene.meshes)} meshes, {len(scene.solids)} solids, {scene.num_triangles:,} triangles, "
          f"built in {time.perf_counter() - t0:.2f} s")
    for r in range(args.repeat):
        t0 = time.perf_counter()
        sp = sample_scene_points(scene, args.scene_points, np.random.default_rng(r))
        t1 = time.perf_counter()
        qp = sample_query_points(scene, args.query_points, np.random.default_rng(100 + r))
        t2 = time.perf_counter()
        print(f"run {r}: scene points {t1 - t0:.2f} s (rejected {sp.rejected / sp.drawn:.2%}), "
              f"query points {t2 - t1:.2f} s (rejected {qp.rejected / qp.drawn:.2%}), total {t2 - t0:.2f} s")


if __name__ == "__main__":
    main()
