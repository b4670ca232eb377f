"""The PyBullet bodies of obstacles: collision meshes for the laser's rays and visual shapes (boxes,
cylinders, prisms, compounds) for the camera."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.bullet import p
from sim.obstacles import ObstacleSpec, local_footprint, regular_polygon

CIRCLE_SIDES = 32  # collision polygon of round footprints, circumscribed: the laser never sees less


def collision_mesh(client: int, polygons: list[np.ndarray], height: float) -> int:
    """A static triangle mesh of the footprint polygons extruded from the floor to `height`.

    Triangle meshes cost the ray test ~0.02 ms per body against ~0.5 ms for a cylinder (GJK), and
    only the laser uses collision shapes: contacts are decided on the exact footprints.
    """
    verts: list[list[float]] = []
    idx: list[int] = []
    for q in polygons:
        n, base = len(q), len(verts)
        verts += [[float(x), float(y), 0.0] for x, y in q] + [[float(x), float(y), height] for x, y in q]
        for k in range(n):
            a, b = base + k, base + (k + 1) % n
            idx += [a, b, b + n, a, b + n, a + n]
        idx += [i for k in range(1, n - 1) for i in (base + n, base + n + k, base + n + k + 1)]
    return p.createCollisionShape(p.GEOM_MESH, vertices=verts, indices=idx,
                                  flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=client)


def create_body(client: int, spec: ObstacleSpec) -> int:
    """The PyBullet body of one obstacle; static (mass 0), standing on the floor."""
    h, kw = spec.height, {"physicsClientId": client}
    polygons, circles = local_footprint(spec)
    ring = regular_polygon(1.0 / math.cos(math.pi / CIRCLE_SIDES), CIRCLE_SIDES)
    col = collision_mesh(client, polygons + [ring * r + (cx, cy) for cx, cy, r in circles], h)
    if spec.shape in ("box", "wall", "brick_wall"):
        ext = [spec.size[0] / 2, spec.size[1] / 2, h / 2]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=ext, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape == "cylinder":
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=spec.size[0], length=h, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape == "prism":
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=spec.rgba,
                                  **_prism_mesh(spec.size[0], int(spec.size[1]), h), **kw)
    else:
        vis = _compound_visual(client, spec)
    yaw = p.getQuaternionFromEuler((0.0, 0.0, spec.yaw))
    body = p.createMultiBody(0.0, col, vis, basePosition=(spec.x, spec.y, 0.0), baseOrientation=yaw, **kw)
    if spec.texture is not None:
        texture = p.loadTexture(spec.texture, **kw)
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=(1, 1, 1, 1), **kw)
    return body


def _compound_visual(client: int, spec: ObstacleSpec) -> int:
    """Visual shape arrays: plus and ell (two bars), tiered (three stacked, narrowing cylinders)."""
    h, kw = spec.height, {"physicsClientId": client}
    if spec.shape == "tiered":
        r = spec.size[0]
        radii, heights = [r, 0.75 * r, 0.5 * r], [h * 0.4, h * 0.35, h * 0.25]
        z = np.cumsum([0.0, *heights[:-1]]) + np.array(heights) / 2
        shades = [(*(min(1.0, c * f) for c in spec.rgba[:3]), 1.0) for f in (1.0, 0.8, 1.2)]
        return p.createVisualShapeArray([p.GEOM_CYLINDER] * 3, radii=radii, lengths=heights,
                                        rgbaColors=shades,
                                        visualFramePositions=[[0.0, 0.0, float(zi)] for zi in z], **kw)
    polygons, _ = local_footprint(spec)
    ext, positions = [], []
    for q in polygons:
        lo, hi = q.min(0), q.max(0)
        ext.append([*((hi - lo) / 2), h / 2])
        positions.append([*((hi + lo) / 2), h / 2])
    second = (*(0.6 * c for c in spec.rgba[:3]), 1.0)  # the second bar darker: same hue band
    return p.createVisualShapeArray([p.GEOM_BOX] * len(polygons), halfExtents=ext,
                                    rgbaColors=[spec.rgba, second], visualFramePositions=positions, **kw)


def _prism_mesh(radius: float, sides: int, height: float) -> dict[str, Any]:
    """Flat-shaded n-gon prism (sides + top) with per-face normals and UVs, base at z = 0."""
    ring = regular_polygon(radius, sides)
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    uvs: list[list[float]] = []
    idx: list[int] = []
    for k in range(sides):
        (x0, y0), (x1, y1) = ring[k], ring[(k + 1) % sides]
        n = [(y1 - y0), -(x1 - x0), 0.0]
        norm = math.hypot(n[0], n[1])
        base = len(verts)
        verts += [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, height], [x0, y0, height]]
        normals += [[n[0] / norm, n[1] / norm, 0.0]] * 4
        uvs += [[0, 0], [1, 0], [1, 1], [0, 1]]
        idx += [base, base + 2, base + 1, base, base + 3, base + 2]
    top = len(verts)
    verts += [[x, y, height] for x, y in ring]
    normals += [[0.0, 0.0, 1.0]] * sides
    uvs += [[0.5 + x / (2 * radius), 0.5 + y / (2 * radius)] for x, y in ring]
    for k in range(1, sides - 1):
        idx += [top, top + k, top + k + 1]
    return {"vertices": verts, "indices": idx, "normals": normals, "uvs": uvs}
