"""The PyBullet bodies of obstacles: collision meshes for the laser's rays and visual shapes (boxes,
cylinders, prisms, cones, compounds) for the camera.

The collision mesh is the footprint extruded to the shape's height, every shape being widest at the
floor (`sim.obstacles`): what the laser sees at its height is the footprint. A gate's rail runs the
frame's length from the floor to `GATE_RAIL`, above either robot's laser (0.1 m, 0.19 m), so the camera
sees a solid base where the laser sees one, and an opening above it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.bullet import p
from sim.obstacles import ObstacleSpec, Rgba, compound_parts, local_footprint, regular_polygon

CIRCLE_SIDES = 32  # collision polygon of round footprints, circumscribed: the laser never sees less
CONE_SIDES = 24  # facets of a cone's visual mesh, smooth-shaded
GATE_RAIL = 0.3  # m, height of a gate's bottom rail
GATE_LINTEL = 0.08  # m, height of its top bar
GATE_LEG = (0.05, 0.1)  # m, a gate leg's width along the frame: 12% of its length, within these
STACK = ((1.0, 0.45), (0.7, 0.33), (0.45, 0.22))  # stacked boxes: (share of the base's sides, of the height)


def collision_mesh(client: int, polygons: list[np.ndarray], height: float | list[float]) -> int:
    """A static triangle mesh of the footprint polygons extruded from the floor to `height` (one for all,
    or one per polygon).

    Triangle meshes cost the ray test ~0.02 ms per body against ~0.5 ms for a cylinder (GJK), and
    only the laser uses collision shapes: contacts are decided on the exact footprints.
    """
    heights = height if isinstance(height, list) else [height] * len(polygons)
    verts: list[list[float]] = []
    idx: list[int] = []
    for q, h in zip(polygons, heights, strict=True):
        n, base = len(q), len(verts)
        verts += [[float(x), float(y), 0.0] for x, y in q] + [[float(x), float(y), h] for x, y in q]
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
    parts = compound_parts(spec.size) if spec.shape == "compound" else []
    col = collision_mesh(client, polygons + [ring * r + (cx, cy) for cx, cy, r in circles],
                         [part.height for part in parts] if parts else h)
    if spec.shape in ("box", "wall", "brick_wall"):
        ext = [spec.size[0] / 2, spec.size[1] / 2, h / 2]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=ext, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape == "cylinder":
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=spec.size[0], length=h, rgbaColor=spec.rgba,
                                  visualFramePosition=(0.0, 0.0, h / 2), **kw)
    elif spec.shape in ("prism", "polygon"):
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=spec.rgba, **_extrusion_mesh(polygons[0], h), **kw)
    elif spec.shape == "compound":
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=spec.rgba, **_merged(
            [_extrusion_mesh(part.base, part.height, part.top) for part in parts]), **kw)
    elif spec.shape == "cone":
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=spec.rgba,
                                  **_frustum_mesh(spec.size[0], spec.size[1], h), **kw)
    else:
        vis = _compound_visual(client, spec)
    yaw = p.getQuaternionFromEuler((0.0, 0.0, spec.yaw))
    body = p.createMultiBody(0.0, col, vis, basePosition=(spec.x, spec.y, 0.0), baseOrientation=yaw, **kw)
    if spec.texture is not None:
        texture = p.loadTexture(spec.texture, **kw)
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=(1, 1, 1, 1), **kw)
    return body


def _shade(rgba: Rgba, factor: float) -> Rgba:
    """The colour lightened or darkened by `factor`, same hue: the parts of one compound."""
    r, g, b = (min(1.0, c * factor) for c in rgba[:3])
    return (r, g, b, 1.0)


def _compound_visual(client: int, spec: ObstacleSpec) -> int:
    """Visual shape arrays: plus and ell (two bars), tiered (three stacked, narrowing cylinders), dome
    (a cylinder capped by a sphere of its radius), gate (legs, rail and lintel), stack (shrinking boxes),
    cluster (cylinders side by side, each its own shade)."""
    h, kw = spec.height, {"physicsClientId": client}
    if spec.shape == "cluster":
        _, circles = local_footprint(spec)
        shades = [_shade(spec.rgba, f) for f in (1.0, 0.75, 1.25)]
        return p.createVisualShapeArray([p.GEOM_CYLINDER] * len(circles), radii=[r for _, _, r in circles],
                                        lengths=[h] * len(circles), rgbaColors=shades[:len(circles)],
                                        visualFramePositions=[[x, y, h / 2] for x, y, _ in circles], **kw)
    if spec.shape == "dome":
        r = spec.size[0]
        # The sphere's lower half lies inside the plinth, or below the floor where the camera never looks.
        return p.createVisualShapeArray([p.GEOM_CYLINDER, p.GEOM_SPHERE], radii=[r, r],
                                        lengths=[h - r, 0.0], rgbaColors=[spec.rgba, _shade(spec.rgba, 0.7)],
                                        visualFramePositions=[[0.0, 0.0, (h - r) / 2], [0.0, 0.0, h - r]],
                                        **kw)
    if spec.shape in ("gate", "stack"):
        ext, positions, colors = _box_parts(spec)
        return p.createVisualShapeArray([p.GEOM_BOX] * len(ext), halfExtents=ext, rgbaColors=colors,
                                        visualFramePositions=positions, **kw)
    if spec.shape == "tiered":
        r = spec.size[0]
        radii, heights = [r, 0.75 * r, 0.5 * r], [h * 0.4, h * 0.35, h * 0.25]
        z = np.cumsum([0.0, *heights[:-1]]) + np.array(heights) / 2
        shades = [_shade(spec.rgba, f) for f in (1.0, 0.8, 1.2)]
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


def _box_parts(spec: ObstacleSpec) -> tuple[list[list[float]], list[list[float]], list[Rgba]]:
    """Half extents, centres and colours of a gate's or a stack's boxes, all inside its footprint."""
    (length, width), h = spec.size[:2], spec.height
    if spec.shape == "stack":
        z = 0.0
        ext, positions = [], []
        for side, share in STACK:
            ext.append([side * length / 2, side * width / 2, share * h / 2])
            positions.append([0.0, 0.0, z + share * h / 2])
            z += share * h
        return ext, positions, [_shade(spec.rgba, f) for f in (1.0, 0.75, 1.25)]
    leg = min(max(0.12 * length, GATE_LEG[0]), GATE_LEG[1])
    rail, lintel = min(GATE_RAIL, h / 2), min(GATE_LINTEL, h / 4)
    x, span = length / 2 - leg / 2, length / 2 - leg  # rail and lintel between the legs: no coplanar faces
    ext = [[leg / 2, width / 2, h / 2]] * 2 + [[span, width / 2, t / 2] for t in (rail, lintel)]
    positions = [[-x, 0.0, h / 2], [x, 0.0, h / 2], [0.0, 0.0, rail / 2], [0.0, 0.0, h - lintel / 2]]
    dark = _shade(spec.rgba, 0.6)
    return ext, positions, [spec.rgba, spec.rgba, dark, dark]


def _frustum_mesh(radius: float, top: float, height: float, sides: int = CONE_SIDES) -> dict[str, Any]:
    """A cone (top 0) or frustum standing on z = 0: smooth-shaded side and a flat top, with UVs."""
    angles = np.arange(sides + 1) * 2 * math.pi / sides
    ring = np.stack([np.cos(angles), np.sin(angles)], 1)
    slope = math.atan2(radius - top, height)  # the side's normal tilts up by this
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    uvs: list[list[float]] = []
    idx: list[int] = []
    for k, (cx, cy) in enumerate(ring):
        u = k / sides
        normal = [cx * math.cos(slope), cy * math.cos(slope), math.sin(slope)]
        verts += [[radius * cx, radius * cy, 0.0], [top * cx, top * cy, height]]
        normals += [normal, normal]
        uvs += [[u, 0.0], [u, 1.0]]
    for k in range(sides):
        a, b = 2 * k, 2 * k + 2
        idx += [a, b, b + 1, a, b + 1, a + 1]
    if top > 0.0:
        centre = len(verts)
        verts.append([0.0, 0.0, height])
        normals.append([0.0, 0.0, 1.0])
        uvs.append([0.5, 0.5])
        verts += [[top * cx, top * cy, height] for cx, cy in ring]  # the rim again, with the top's normal
        normals += [[0.0, 0.0, 1.0]] * len(ring)
        uvs += [[0.5 + cx / 2, 0.5 + cy / 2] for cx, cy in ring]
        idx += [i for k in range(sides) for i in (centre, centre + 1 + k, centre + 2 + k)]
    return {"vertices": verts, "indices": idx, "normals": normals, "uvs": uvs}


def _extrusion_mesh(ring: np.ndarray, height: float, top: float = 1.0) -> dict[str, Any]:
    """A convex polygon (counter-clockwise) extruded from z = 0 to `height`, its top ring scaled by `top`
    about the centroid (1: straight sides; less: a sloping frustum): flat-shaded sides and top with
    per-face normals and UVs."""
    sides = len(ring)
    centre = ring.mean(0) if top != 1.0 else np.zeros(2)
    upper = centre + top * (ring - centre)
    radius = float(np.hypot(*(upper - centre).T).max())
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    uvs: list[list[float]] = []
    idx: list[int] = []
    for k in range(sides):
        (x0, y0), (x1, y1) = ring[k], ring[(k + 1) % sides]
        (u0, v0), (u1, v1) = upper[k], upper[(k + 1) % sides]
        n = [(y1 - y0), -(x1 - x0), 0.0]
        norm = math.hypot(n[0], n[1])
        inset = ((x0 - u0) * n[0] + (y0 - v0) * n[1]) / norm  # how far the top edge steps in
        tilt = math.atan2(inset, height)  # the face's normal tilts up by this (0 for straight sides)
        c, s = math.cos(tilt), math.sin(tilt)
        base = len(verts)
        verts += [[x0, y0, 0.0], [x1, y1, 0.0], [u1, v1, height], [u0, v0, height]]
        normals += [[c * n[0] / norm, c * n[1] / norm, s]] * 4
        uvs += [[0, 0], [1, 0], [1, 1], [0, 1]]
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]  # counter-clockwise from outside
    first = len(verts)
    verts += [[x, y, height] for x, y in upper]
    normals += [[0.0, 0.0, 1.0]] * sides
    uvs += [[0.5 + (x - centre[0]) / (2 * radius), 0.5 + (y - centre[1]) / (2 * radius)] for x, y in upper]
    for k in range(1, sides - 1):
        idx += [first, first + k, first + k + 1]
    return {"vertices": verts, "indices": idx, "normals": normals, "uvs": uvs}


def _merged(meshes: list[dict[str, Any]]) -> dict[str, Any]:
    """Several meshes as one (their indices moved past the vertices before them): one visual shape, one
    colour and texture."""
    out: dict[str, Any] = {"vertices": [], "indices": [], "normals": [], "uvs": []}
    for mesh in meshes:
        out["indices"] += [i + len(out["vertices"]) for i in mesh["indices"]]
        for key in ("vertices", "normals", "uvs"):
            out[key] += mesh[key]
    return out
