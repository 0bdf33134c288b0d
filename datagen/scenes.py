"""Pure scene descriptions for datagen: geometry from trimesh, materials as small specs, no bpy.

Families: ``primitive`` (cubes, spheres, cylinders, cones, tori on a ground plane), ``realistic`` (a street
with sidewalks, buildings with window grids and roofs, poles, fences, parked cars, trees and bushes on uneven
terrain), ``rural``, ``plaza``, ``lot`` and ``forest_edge`` (the training mix, ``varied``), and two that the
project keeps out of training as held-out families: ``park`` (open lawn with paths, scattered trees, bushes and
benches, a tree line and hills on a distant horizon) and ``village`` (a narrow lane between terraced houses,
most of the sky cut off by the eaves). Every sampler takes an
explicit ``numpy.random.Generator``.

Geometry and materials are sampled separately, so a triplet's "same shading" image keeps the geometry,
camera and light and draws new materials (:func:`resample_materials`).
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from estimator.core.crops import srgb_decode
from estimator.core.geometry import camera_pose, rotation_z


@dataclass(frozen=True)
class Material:
    """A diffuse material: a flat colour or a procedural texture mixing ``colors`` (linear RGB albedos).

    ``kind`` is one of flat, noise, checker, voronoi, wave, brick, windows; ``scale`` is the pattern size in
    metres; ``offset`` shifts the pattern so that two objects of one kind differ.
    """

    kind: str
    colors: tuple[tuple[float, float, float], ...]
    scale: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "colors": [list(map(float, c)) for c in self.colors], "scale": float(self.scale),
                "offset": list(map(float, self.offset))}


@dataclass
class SceneObject:
    """A mesh in its local frame, placed by ``location`` (m) and a rotation ``rot_z_deg`` about world +Z
    (counter-clockwise seen from above, Blender's ``rotation_euler.z``)."""

    name: str
    role: str
    vertices: np.ndarray
    faces: np.ndarray
    location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rot_z_deg: float = 0.0
    material: Material | None = None

    def world_vertices(self) -> np.ndarray:
        return self.vertices @ rotation_z(self.rot_z_deg).T + np.asarray(self.location)


@dataclass
class Scene:
    kind: str
    objects: list[SceneObject] = field(default_factory=list)
    focus: tuple[float, float, float] = (0.0, 0.0, 1.0)  # what cameras look at
    street_heading_deg: float | None = None  # realistic: heading of the street, clockwise from north
    street_half_width: float = 0.0

    def summary(self) -> dict:
        roles: dict[str, int] = {}
        for o in self.objects:
            roles[o.role] = roles.get(o.role, 0) + 1
        return {"kind": self.kind, "objects": len(self.objects), "roles": roles,
                "triangles": int(sum(len(o.faces) for o in self.objects))}


# ---------------------------------------------------------------------------------------------- materials

# role -> (texture kinds it may take, hue range, saturation range, value range). Values are albedo brightness.
_ROLE_STYLE = {
    "ground": (("noise", "checker", "voronoi", "brick", "wave"), (0.0, 1.0), (0.0, 0.6), (0.1, 0.6)),
    "primitive": (("noise", "checker", "voronoi", "wave", "brick"), (0.0, 1.0), (0.0, 0.9), None),
    "terrain": (("noise", "voronoi"), (0.12, 0.3), (0.3, 0.7), (0.08, 0.35)),
    "road": (("noise",), (0.0, 1.0), (0.0, 0.08), (0.05, 0.18)),
    "sidewalk": (("noise", "brick", "checker"), (0.05, 0.15), (0.0, 0.2), (0.25, 0.6)),
    "building": (("windows", "brick", "noise"), (0.0, 0.15), (0.05, 0.5), (0.2, 0.8)),
    "roof": (("noise", "brick"), (0.0, 0.1), (0.0, 0.5), (0.08, 0.4)),
    "car": ((), (0.0, 1.0), (0.0, 0.9), (0.05, 0.8)),
    "glass": ((), (0.5, 0.65), (0.0, 0.3), (0.03, 0.1)),
    "tyre": ((), (0.0, 1.0), (0.0, 0.05), (0.02, 0.05)),
    "pole": ((), (0.0, 1.0), (0.0, 0.15), (0.1, 0.5)),
    "fence": (("wave", "noise"), (0.05, 0.12), (0.2, 0.6), (0.15, 0.5)),
    "trunk": (("wave", "noise"), (0.05, 0.1), (0.3, 0.6), (0.08, 0.25)),
    "foliage": (("noise", "voronoi"), (0.18, 0.33), (0.4, 0.85), (0.06, 0.3)),
    "user": (("noise", "checker", "voronoi"), (0.0, 1.0), (0.0, 0.8), None),
}
_ROLE_SCALE = {"building": (1.0, 1.6), "sidewalk": (0.3, 1.2), "road": (0.15, 0.4), "terrain": (0.3, 3.0),
               "foliage": (0.1, 0.4), "trunk": (0.05, 0.2)}


# role -> range of broadband (luminance) albedo, linear, from measured surfaces: fresh to aged asphalt 0.04 to
# 0.18, concrete and paving 0.2 to 0.45, brick 0.2 to 0.4, grass 0.15 to 0.26, foliage 0.08 to 0.2, bark
# 0.1 to 0.2, soil 0.1 to 0.3, paint 0.05 to 0.85 (Taha et al. 1992; ASHRAE; the ECOSTRESS spectral library).
_MEASURED_ALBEDO = {
    "ground": (0.1, 0.4), "primitive": (0.05, 0.85), "terrain": (0.12, 0.26), "road": (0.04, 0.18),
    "sidewalk": (0.2, 0.45), "building": (0.2, 0.6), "roof": (0.08, 0.35), "car": (0.04, 0.8),
    "glass": (0.03, 0.08), "tyre": (0.02, 0.05), "pole": (0.1, 0.5), "fence": (0.12, 0.45),
    "trunk": (0.1, 0.2), "foliage": (0.08, 0.2), "user": (0.05, 0.85),
}
_LUMA = np.array([0.2126, 0.7152, 0.0722])


def _colour(rng, hue, sat, val, albedo=None) -> tuple[float, float, float]:
    """A linear RGB albedo: hue and saturation drawn in HSV; brightness either the HSV value in sRGB terms
    (``albedo`` None) or a broadband albedo drawn from ``albedo`` (luminance, linear)."""
    r, g, b = colorsys.hsv_to_rgb(rng.uniform(*hue) % 1.0, rng.uniform(*sat), rng.uniform(*val))
    lin = srgb_decode(np.asarray([r, g, b], dtype=np.float64))
    if albedo is not None:
        lin = lin * (float(rng.uniform(*albedo)) / max(float(lin @ _LUMA), 1e-4))
    return tuple(float(x) for x in np.clip(lin, 0.005, 0.9))


def sample_material(role: str, rng: np.random.Generator, texture_probability: float = 0.6,
                    albedo_value=(0.05, 0.85), albedo_model: str = "hsv") -> Material:
    """A material for ``role``. ``albedo_model`` "hsv" draws brightness as an sRGB HSV value (the first
    datasets); "measured" draws it from the role's measured broadband albedo range."""
    kinds, hue, sat, val = _ROLE_STYLE.get(role, _ROLE_STYLE["primitive"])
    val = val or albedo_value
    albedo = _MEASURED_ALBEDO.get(role, albedo_value) if albedo_model == "measured" else None
    textured = bool(kinds) and (role in ("building", "road", "terrain", "foliage") or rng.random() < texture_probability)
    kind = str(rng.choice(kinds)) if textured else "flat"
    n = 1 if kind == "flat" else 2
    colors = [_colour(rng, hue, sat, val, albedo) for _ in range(n)]
    if kind == "windows":  # facade wall + darker window glass
        colors = [colors[0], _colour(rng, (0.5, 0.65), (0.05, 0.3), (0.03, 0.15),
                                     _MEASURED_ALBEDO["glass"] if albedo else None)]
    lo, hi = _ROLE_SCALE.get(role, (0.2, 1.5))
    return Material(kind, tuple(colors), float(rng.uniform(lo, hi)), tuple(float(x) for x in rng.uniform(-50, 50, 3)))


def resample_materials(scene: Scene, rng: np.random.Generator, texture_probability: float = 0.6,
                       albedo_value=(0.05, 0.85), albedo_model: str = "hsv") -> Scene:
    """Same geometry, new materials for every object: the first draw of a scene's materials, and the
    triplet's "different albedo"."""
    objs = [replace(o, material=sample_material(o.role, rng, texture_probability, albedo_value, albedo_model))
            for o in scene.objects]
    return replace(scene, objects=objs)


# ---------------------------------------------------------------------------------------------- geometry


def _mesh(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def _box(sx, sy, sz, z0=0.0, cx=0.0, cy=0.0):
    v, f = _mesh(trimesh.creation.box(extents=(sx, sy, sz)))
    return v + np.array([cx, cy, z0 + sz / 2]), f


def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return trimesh.transformations.quaternion_matrix(q)[:3, :3]


def _grid(size_x, size_y, nx, ny, height_fn=None):
    xs = np.linspace(-size_x / 2, size_x / 2, nx + 1)
    ys = np.linspace(-size_y / 2, size_y / 2, ny + 1)
    X, Y = np.meshgrid(xs, ys)
    Z = height_fn(X, Y) if height_fn else np.zeros_like(X)
    v = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=-1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    f = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])
    return v, f


def _smooth_noise(rng, amplitude, wavelengths=(40.0, 17.0, 7.0)):
    terms = [(rng.uniform(0, 2 * np.pi, 2), rng.uniform(0, 2 * np.pi), w, amplitude / (i + 1))
             for i, w in enumerate(wavelengths)]

    def fn(X, Y):
        Z = np.zeros_like(X)
        for (ax, ay), ph, w, a in terms:
            k = 2 * np.pi / w
            Z += a * np.sin(k * (np.cos(ax) * X + np.sin(ax) * Y) + ph) * np.cos(k * 0.7 * (np.sin(ay) * X - np.cos(ay) * Y))
        return Z

    return fn


def primitive_scene(rng: np.random.Generator, n_objects=(4, 10), user_meshes: list[Path] = (), n_user=(0, 0)) -> Scene:
    """Random cubes, spheres, cylinders, cones and tori resting on a ground plane around the origin."""
    objs = []
    v, f = _grid(80, 80, 1, 1)
    objs.append(SceneObject("ground", "ground", v, f))
    n = int(rng.integers(n_objects[0], n_objects[1] + 1))
    placed: list[tuple[float, float, float]] = []
    for i in range(n):
        kind = str(rng.choice(["cube", "sphere", "cylinder", "cone", "torus"]))
        s = float(rng.uniform(0.4, 2.2))
        if kind == "cube":
            m = trimesh.creation.box(extents=rng.uniform(0.5, 1.0, 3) * s)
        elif kind == "sphere":
            m = trimesh.creation.icosphere(subdivisions=3, radius=s / 2)
        elif kind == "cylinder":
            m = trimesh.creation.cylinder(radius=s * rng.uniform(0.2, 0.5), height=s * rng.uniform(0.6, 1.6), sections=32)
        elif kind == "cone":
            m = trimesh.creation.cone(radius=s * rng.uniform(0.3, 0.6), height=s * rng.uniform(0.8, 1.6), sections=32)
        else:
            m = trimesh.creation.torus(major_radius=s * 0.4, minor_radius=s * rng.uniform(0.08, 0.18),
                                       major_sections=32, minor_sections=16)
        verts, faces = _mesh(m)
        if kind != "sphere":
            verts = verts @ _random_rotation(rng).T
        verts[:, 2] -= verts[:, 2].min() + rng.uniform(0, 0.15) * s  # rest on the ground, some sunk a little
        radius = float(np.linalg.norm(verts[:, :2], axis=1).max())
        for _ in range(30):
            x, y = rng.uniform(-4.5, 4.5, 2)
            if all(math.hypot(x - px, y - py) > radius + pr for px, py, pr in placed):
                break
        placed.append((x, y, radius))
        objs.append(SceneObject(f"{kind}_{i}", "primitive", verts, faces, (float(x), float(y), 0.0),
                                float(rng.uniform(0, 360))))
    objs += _user_objects(rng, user_meshes, n_user, extent=4.5)
    top = max(float(o.world_vertices()[:, 2].max()) for o in objs[1:]) if len(objs) > 1 else 1.0
    return Scene("primitive", objs, focus=(0.0, 0.0, min(top / 2, 1.2)))


def _user_objects(rng, paths, count, extent) -> list[SceneObject]:
    paths = list(paths)
    if not paths:
        return []
    out = []
    for j in range(int(rng.integers(count[0], count[1] + 1))):
        p = paths[int(rng.integers(len(paths)))]
        m = trimesh.load(p, force="mesh")
        verts, faces = _mesh(m)
        verts = verts - verts.mean(axis=0)
        verts *= rng.uniform(0.5, 3.0) / max(float(np.ptp(verts, axis=0).max()), 1e-6)
        verts[:, 2] -= verts[:, 2].min()
        x, y = rng.uniform(-extent, extent, 2)
        out.append(SceneObject(f"user_{j}_{Path(p).stem}", "user", verts, faces, (float(x), float(y), 0.0),
                               float(rng.uniform(0, 360))))
    return out


def _building(rng, name, cx, cy, width, depth, height, side) -> list[SceneObject]:
    """A building whose street facade faces the street (side = -1 left of the street, +1 right)."""
    parts = []
    v, f = _box(width, depth, height)
    parts.append((v, f, "building"))
    if rng.random() < 0.3:  # L-shaped footprint
        w2, d2 = width * rng.uniform(0.3, 0.6), depth * rng.uniform(0.4, 0.8)
        v2, f2 = _box(w2, d2, height * rng.uniform(0.5, 1.0), cx=(width - w2) / 2 * rng.choice([-1, 1]),
                      cy=(depth + d2) / 2 * 0.999)  # behind, away from the street
        parts.append((v2, f2, "building"))
    if height < 14 and rng.random() < 0.6:  # gable roof: triangular prism along the width
        rh = rng.uniform(1.5, 4.0)
        hx, hy = width / 2 + 0.3, depth / 2 + 0.3
        verts = np.array([[-hx, -hy, height], [hx, -hy, height], [hx, hy, height], [-hx, hy, height],
                          [-hx, 0, height + rh], [hx, 0, height + rh]])
        faces = np.array([[0, 1, 5], [0, 5, 4], [2, 3, 4], [2, 4, 5], [0, 4, 3], [1, 2, 5], [0, 3, 2], [0, 2, 1]])
        parts.append((verts, faces, "roof"))
    else:  # flat roof with a parapet
        v3, f3 = _box(width + 0.2, depth + 0.2, 0.4, z0=height)
        parts.append((v3, f3, "roof"))
    # local +Y of the building is away from the street; rotate so its front faces the street
    rot = 90.0 if side < 0 else -90.0
    return [SceneObject(f"{name}_{k}", role, v, f, (cx, cy, 0.0), rot) for k, (v, f, role) in enumerate(parts)]


def _car(rng, name, x, y, heading_rot) -> list[SceneObject]:
    L, W = rng.uniform(3.8, 4.8), rng.uniform(1.65, 1.9)
    body_h = rng.uniform(0.55, 0.8)
    lift = 0.3
    parts = [(*_box(W, L, body_h, z0=lift), "car")]
    cab_l = L * rng.uniform(0.45, 0.6)
    parts.append((*_box(W * 0.92, cab_l, rng.uniform(0.45, 0.65), z0=lift + body_h, cy=-L * 0.05), "glass"))
    r = 0.33
    for sx in (-1, 1):
        for sy in (-1, 1):
            m = trimesh.creation.cylinder(radius=r, height=0.22, sections=16)
            v, f = _mesh(m)
            v = v @ trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])[:3, :3].T
            parts.append((v + np.array([sx * (W / 2 - 0.1), sy * L * 0.32, r]), f, "tyre"))
    return [SceneObject(f"{name}_{k}", role, v, f, (x, y, 0.0), heading_rot) for k, (v, f, role) in enumerate(parts)]


def _tree(rng, name, x, y) -> list[SceneObject]:
    h = rng.uniform(2.0, 4.0)
    tv, tf = _mesh(trimesh.creation.cylinder(radius=rng.uniform(0.12, 0.3), height=h, sections=12))
    tv[:, 2] += h / 2
    cr = rng.uniform(1.3, 3.2)
    cv, cf = _mesh(trimesh.creation.icosphere(subdivisions=2, radius=cr))
    cv *= (1 + 0.25 * rng.uniform(-1, 1, (len(cv), 1)))
    cv[:, 2] *= rng.uniform(0.8, 1.4)
    cv[:, 2] += h + cr * 0.6
    return [SceneObject(f"{name}_trunk", "trunk", tv, tf, (x, y, 0.0)),
            SceneObject(f"{name}_crown", "foliage", cv, cf, (x, y, 0.0), float(rng.uniform(0, 360)))]


def _bush(rng, name, x, y) -> SceneObject:
    r = rng.uniform(0.4, 1.1)
    v, f = _mesh(trimesh.creation.icosphere(subdivisions=2, radius=r))
    v *= (1 + 0.3 * rng.uniform(-1, 1, (len(v), 1)))
    v[:, 2] = v[:, 2] * rng.uniform(0.6, 1.0) + r * 0.5
    return SceneObject(name, "foliage", v, f, (x, y, 0.0))


def _fence(rng, name, x, y0, y1) -> list[SceneObject]:
    parts = []
    h = rng.uniform(0.8, 1.8)
    length = abs(y1 - y0)
    for k, yy in enumerate(np.arange(min(y0, y1), max(y0, y1) + 1e-6, rng.uniform(1.5, 2.5))):
        parts.append(SceneObject(f"{name}_post{k}", "fence", *_box(0.1, 0.1, h, cy=yy), (x, 0.0, 0.0)))
    for k, z in enumerate((h * 0.35, h * 0.85)):
        parts.append(SceneObject(f"{name}_rail{k}", "fence", *_box(0.05, length, 0.12, z0=z, cy=(y0 + y1) / 2), (x, 0.0, 0.0)))
    return parts


def realistic_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 3)) -> Scene:
    """A street with sidewalks, buildings, poles, fences, parked cars, trees and bushes on uneven terrain.

    Built in a street frame (street along +Y), then turned to a random heading.
    """
    half = float(rng.uniform(3.0, 6.0))  # half road width
    walk = float(rng.uniform(1.5, 4.0))
    length = 110.0
    objs: list[SceneObject] = []
    corridor = half + walk + 22.0
    noise = _smooth_noise(rng, float(rng.uniform(0.0, 1.5)))

    def terrain_h(X, Y):
        flat = np.clip((np.abs(X) - corridor) / 15.0, 0, 1)
        return noise(X, Y) * flat - 0.02

    objs.append(SceneObject("terrain", "terrain", *_grid(240, 240, 60, 60, terrain_h)))
    objs.append(SceneObject("road", "road", *_box(2 * half, length, 0.02, z0=-0.01)))
    kerb = rng.uniform(0.1, 0.2)
    for side in (-1, 1):
        objs.append(SceneObject(f"sidewalk_{side}", "sidewalk",
                                *_box(walk, length, kerb, cx=side * (half + walk / 2))))
        # buildings along the street
        y = -length / 2 + rng.uniform(0, 5)
        b = 0
        while y < length / 2 - 5:
            width = float(rng.uniform(6, 20))
            gap = float(rng.uniform(0, 5)) if rng.random() < 0.6 else 0.0
            depth = float(rng.uniform(8, 15))
            height = float(rng.choice([rng.uniform(3.5, 9), rng.uniform(9, 30)], p=[0.5, 0.5]))
            setback = float(rng.uniform(0, 3))
            cx = side * (half + walk + setback + depth / 2)
            if rng.random() < 0.12:  # an empty lot with a fence and bushes
                objs += _fence(rng, f"fence_{side}_{b}", side * (half + walk + 0.3), y, y + width)
                for k in range(int(rng.integers(0, 4))):
                    objs.append(_bush(rng, f"bush_{side}_{b}_{k}", cx + rng.uniform(-3, 3), y + rng.uniform(0, width)))
            else:
                objs += _building(rng, f"bldg_{side}_{b}", cx, y + width / 2, width, depth, height, side)
            y += width + gap
            b += 1
        # poles, trees, cars along this side
        for k, py in enumerate(np.arange(-length / 2 + rng.uniform(0, 15), length / 2, rng.uniform(12, 30))):
            ph = rng.uniform(4, 8)
            pv, pf = _mesh(trimesh.creation.cylinder(radius=rng.uniform(0.06, 0.14), height=ph, sections=12))
            pv[:, 2] += ph / 2
            objs.append(SceneObject(f"pole_{side}_{k}", "pole", pv, pf, (side * (half + 0.4), float(py), kerb)))
        for k, ty in enumerate(np.arange(-length / 2 + rng.uniform(0, 10), length / 2, rng.uniform(8, 20))):
            if rng.random() < 0.6:
                objs += _tree(rng, f"tree_{side}_{k}", side * (half + walk * rng.uniform(0.4, 0.8)), float(ty))
        for k, cy in enumerate(np.arange(-length / 2 + rng.uniform(0, 6), length / 2, rng.uniform(5.5, 12))):
            if rng.random() < 0.55:
                objs += _car(rng, f"car_{side}_{k}", side * (half - 1.2), float(cy), float(rng.choice([0, 180])))
    objs += _user_objects(rng, user_meshes, n_user, extent=half)
    heading = float(rng.uniform(0, 360))
    # rotate the street frame so that the street's +Y points along `heading` (clockwise from north)
    turn = -heading
    Rz = rotation_z(turn)
    for o in objs:
        o.location = tuple(float(x) for x in Rz @ np.asarray(o.location))
        o.rot_z_deg = o.rot_z_deg + turn
    return Scene("realistic", objs, focus=(0.0, 0.0, 2.0), street_heading_deg=heading, street_half_width=half)


def park_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """Open parkland: a lawn on gentle terrain with a gravel path, scattered trees, bushes and benches, a ring
    of trees 60 to 120 m away and hills on the horizon. The camera stands in the open near the centre."""
    objs: list[SceneObject] = []
    noise = _smooth_noise(rng, float(rng.uniform(0.2, 1.2)), wavelengths=(60.0, 25.0, 9.0))
    hill_h = rng.uniform(8, 45, 7)
    hill_az = rng.uniform(0, 2 * np.pi, 7)

    def terrain_h(X, Y):
        r = np.hypot(X, Y)
        a = np.arctan2(Y, X)
        hills = sum(h * np.exp(-((np.angle(np.exp(1j * (a - az)))) / 0.5) ** 2) for h, az in zip(hill_h, hill_az))
        far = np.clip((r - 150.0) / 200.0, 0, 1)
        return noise(X, Y) * np.clip(r / 20.0, 0, 1) + far * hills - 0.02

    objs.append(SceneObject("terrain", "terrain", *_grid(900, 900, 90, 90, terrain_h)))
    path_w = float(rng.uniform(1.5, 3.5))
    objs.append(SceneObject("path", "sidewalk", *_box(path_w, 160.0, 0.03, z0=-0.01, cx=float(rng.uniform(-8, 8)))))
    for k in range(int(rng.integers(6, 16))):  # scattered trees, never within 9 m of the centre
        r, a = float(rng.uniform(9, 45)), float(rng.uniform(0, 2 * np.pi))
        objs += _tree(rng, f"tree_{k}", r * math.cos(a), r * math.sin(a))
    for k in range(int(rng.integers(3, 10))):
        r, a = float(rng.uniform(6, 35)), float(rng.uniform(0, 2 * np.pi))
        objs.append(_bush(rng, f"bush_{k}", r * math.cos(a), r * math.sin(a)))
    for k in range(int(rng.integers(0, 4))):
        r, a = float(rng.uniform(5, 20)), float(rng.uniform(0, 2 * np.pi))
        objs.append(SceneObject(f"bench_{k}", "fence", *_box(1.8, 0.5, 0.45), (r * math.cos(a), r * math.sin(a), 0.0),
                                float(rng.uniform(0, 360))))
    r_line = float(rng.uniform(60, 120))
    for k, a in enumerate(np.arange(0, 2 * np.pi, rng.uniform(0.06, 0.12))):  # the tree line, with gaps
        if rng.random() < 0.75:
            rr = r_line + float(rng.uniform(-10, 10))
            objs += _tree(rng, f"line_{k}", rr * math.cos(a), rr * math.sin(a))
    objs += _user_objects(rng, user_meshes, n_user, extent=5.0)
    for o in objs:  # trees and bushes sit on the terrain
        if o.role in ("trunk", "foliage", "fence"):
            x, y, z = o.location
            o.location = (x, y, z + float(terrain_h(np.array(x), np.array(y))))
    return Scene("park", objs, focus=(0.0, 0.0, 1.5))


def _turned(objs: list[SceneObject], deg: float) -> list[SceneObject]:
    """Turn objects about the world origin by ``deg`` (counter-clockwise seen from above)."""
    Rz = rotation_z(deg)
    for o in objs:
        o.location = tuple(float(x) for x in Rz @ np.asarray(o.location))
        o.rot_z_deg = o.rot_z_deg + deg
    return objs


def _open_terrain(rng, flat_radius: float, size: float = 900.0, corridor: float | None = None):
    """Gently rolling ground, flat within ``flat_radius`` of the origin (or, with ``corridor``, within that
    distance of the line x = 0: a road), with hills on the horizon: the terrain object and its height
    function."""
    noise = _smooth_noise(rng, float(rng.uniform(0.1, 1.0)), wavelengths=(60.0, 25.0, 9.0))
    n_hills = int(rng.integers(3, 9))
    hill_h, hill_az, hill_w = rng.uniform(5, 50, n_hills), rng.uniform(0, 2 * np.pi, n_hills), rng.uniform(0.25, 0.8, n_hills)

    def height(X, Y):
        r = np.hypot(X, Y)
        a = np.arctan2(Y, X)
        hills = sum(h * np.exp(-((np.angle(np.exp(1j * (a - az)))) / w) ** 2) for h, az, w in zip(hill_h, hill_az, hill_w))
        far = np.clip((r - 150.0) / 200.0, 0, 1)
        near = np.abs(X) - corridor if corridor is not None else r - flat_radius
        return noise(X, Y) * np.clip(near / 20.0, 0, 1) + far * hills - 0.02

    return SceneObject("terrain", "terrain", *_grid(size, size, 90, 90, height)), height


def _on_terrain(objs: list[SceneObject], height) -> list[SceneObject]:
    for o in objs:
        x, y, z = o.location
        o.location = (x, y, z + float(height(np.array(x), np.array(y))))
    return objs


def rural_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """A country road through fields: hedgerows with gaps, fence lines, a row of utility poles, field trees,
    a few farm buildings 40 to 150 m off, and hills on the horizon."""
    half = float(rng.uniform(2.0, 3.5))
    terrain, height = _open_terrain(rng, flat_radius=0.0, corridor=half + 1.0)
    objs: list[SceneObject] = [terrain, SceneObject("road", "road", *_box(2 * half, 400.0, 0.03, z0=-0.01))]
    for side in (-1, 1):
        off = side * (half + float(rng.uniform(2.5, 8.0)))
        if rng.random() < 0.7:  # a hedgerow with gaps
            y = -120.0
            while y < 120.0:
                seg = float(rng.uniform(6, 30))
                if rng.random() < 0.8:
                    hh = float(rng.uniform(0.9, 2.8))
                    objs.append(SceneObject(f"hedge_{side}_{int(y)}", "foliage",
                                            *_box(float(rng.uniform(0.8, 2.0)), seg, hh, cx=off, cy=y + seg / 2)))
                y += seg + float(rng.uniform(0, 8))
        else:
            objs += _fence(rng, f"fence_{side}", off, -60.0, 60.0)
    pole_x = float(rng.choice([-1, 1])) * (half + 1.2)
    for k, py in enumerate(np.arange(-150 + rng.uniform(0, 40), 150, rng.uniform(35, 60))):
        ph = float(rng.uniform(7, 10))
        pv, pf = _mesh(trimesh.creation.cylinder(radius=0.13, height=ph, sections=10))
        pv[:, 2] += ph / 2
        objs.append(SceneObject(f"pole_{k}", "pole", pv, pf, (pole_x, float(py), 0.0)))
    for k in range(int(rng.integers(4, 18))):  # field trees
        x, y = float(rng.choice([-1, 1]) * rng.uniform(half + 10, 120)), float(rng.uniform(-150, 150))
        objs += _tree(rng, f"tree_{k}", x, y)
    for k in range(int(rng.integers(0, 4))):  # farm buildings
        side = float(rng.choice([-1, 1]))
        objs += _building(rng, f"farm_{k}", side * float(rng.uniform(40, 150)), float(rng.uniform(-120, 120)),
                          float(rng.uniform(8, 25)), float(rng.uniform(8, 15)), float(rng.uniform(4, 9)), -side)
    objs += _user_objects(rng, user_meshes, n_user, extent=half)
    _on_terrain([o for o in objs if o.role not in ("terrain", "road")], height)
    heading = float(rng.uniform(0, 360))
    _turned(objs, -heading)
    return Scene("rural", objs, focus=(0.0, 0.0, 1.5), street_heading_deg=heading, street_half_width=half)


def plaza_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """A paved town square 30 to 70 m across, closed by building fronts on three or four sides, with trees,
    benches, lamp posts and a fountain basin."""
    half = float(rng.uniform(15, 35))
    objs: list[SceneObject] = [SceneObject("ground", "road", *_grid(600, 600, 1, 1)),
                               SceneObject("paving", "sidewalk", *_box(2 * half, 2 * half, 0.03, z0=-0.01))]
    sides = 4 if rng.random() < 0.5 else 3
    for k in range(sides):
        edge: list[SceneObject] = []
        y = -half
        b = 0
        while y < half - 4:
            width = float(rng.uniform(7, 18))
            depth = float(rng.uniform(8, 14))
            height = float(rng.choice([rng.uniform(6, 12), rng.uniform(12, 28)], p=[0.6, 0.4]))
            edge += _building(rng, f"bldg_{k}_{b}", half + depth / 2, y + width / 2, width, depth, height, 1)
            y += width + (float(rng.uniform(2, 10)) if rng.random() < 0.25 else 0.0)
            b += 1
        objs += _turned(edge, 90.0 * k)
    for k in range(int(rng.integers(0, 9))):
        objs += _tree(rng, f"tree_{k}", *(float(t) for t in rng.uniform(-half + 3, half - 3, 2)))
    for k in range(int(rng.integers(2, 8))):
        ph = float(rng.uniform(3.5, 5.5))
        pv, pf = _mesh(trimesh.creation.cylinder(radius=0.08, height=ph, sections=10))
        pv[:, 2] += ph / 2
        objs.append(SceneObject(f"lamp_{k}", "pole", pv, pf, (*(float(t) for t in rng.uniform(-half + 2, half - 2, 2)), 0.0)))
    for k in range(int(rng.integers(0, 6))):
        objs.append(SceneObject(f"bench_{k}", "fence", *_box(1.8, 0.5, 0.45),
                                (*(float(t) for t in rng.uniform(-half + 2, half - 2, 2)), 0.0), float(rng.uniform(0, 360))))
    if rng.random() < 0.5:
        fv, ff = _mesh(trimesh.creation.cylinder(radius=float(rng.uniform(2, 5)), height=0.6, sections=32))
        fv[:, 2] += 0.3
        objs.append(SceneObject("fountain", "fence", fv, ff, (*(float(t) for t in rng.uniform(-half / 3, half / 3, 2)), 0.0)))
    objs += _user_objects(rng, user_meshes, n_user, extent=half / 2)
    _turned(objs, float(rng.uniform(0, 360)))
    return Scene("plaza", objs, focus=(0.0, 0.0, 1.5), street_half_width=half * 0.8)


def lot_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """A parking lot: asphalt with rows of parked cars and aisles between, tall light poles, a long low
    store front on one or two edges, and planted trees and open land beyond."""
    terrain, height = _open_terrain(rng, flat_radius=70.0)
    hx, hy = float(rng.uniform(25, 50)), float(rng.uniform(20, 40))
    objs: list[SceneObject] = [terrain, SceneObject("lot", "road", *_box(2 * hx, 2 * hy, 0.03, z0=-0.01))]
    rows = np.arange(-hy + 4, hy - 4, 16.0)
    for r, ry in enumerate(rows):  # a double row of cars every 16 m, aisles between
        for dy in (-2.6, 2.6):
            for k, cx in enumerate(np.arange(-hx + 3, hx - 3, 2.7)):
                if rng.random() < float(rng.uniform(0.3, 0.8)):
                    objs += _car(rng, f"car_{r}_{dy > 0}_{k}", float(cx), float(ry + dy), 90.0 + float(rng.choice([0, 180])))
    for k, (px, py) in enumerate(zip(rng.uniform(-hx, hx, 6), rng.uniform(-hy, hy, 6))):
        ph = float(rng.uniform(8, 12))
        pv, pf = _mesh(trimesh.creation.cylinder(radius=0.15, height=ph, sections=10))
        pv[:, 2] += ph / 2
        objs.append(SceneObject(f"light_{k}", "pole", pv, pf, (float(px), float(py), 0.0)))
    for k in range(1 if rng.random() < 0.6 else 2):
        edge = _building(rng, f"store_{k}", hx + 10, 0.0, float(rng.uniform(40, 90)), 20.0, float(rng.uniform(5, 10)), 1)
        objs += _turned(edge, 180.0 * k)
    for k, a in enumerate(np.arange(0, 2 * np.pi, rng.uniform(0.15, 0.3))):  # planted trees around the edge
        if rng.random() < 0.6:
            rr = float(np.hypot(hx, hy)) + float(rng.uniform(3, 12))
            objs += _tree(rng, f"edge_{k}", rr * math.cos(a), rr * math.sin(a))
    objs += _user_objects(rng, user_meshes, n_user, extent=5.0)
    _turned(objs, float(rng.uniform(0, 360)))
    return Scene("lot", objs, focus=(0.0, 0.0, 1.5), street_half_width=min(hx, hy) * 0.8)


def forest_edge_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """A meadow at the edge of a wood: a dense wall of trees 10 to 30 m off along one side, a track, a few
    single trees and bushes in the open, and hills beyond the meadow."""
    terrain, height = _open_terrain(rng, flat_radius=25.0)
    objs: list[SceneObject] = [terrain]
    edge = float(rng.uniform(10, 30))
    for k, y in enumerate(np.arange(-150, 150, rng.uniform(2.5, 4.5))):  # the wood: three staggered ranks
        for rank in range(3):
            if rng.random() < 0.85:
                objs += _tree(rng, f"wood_{k}_{rank}", edge + rank * float(rng.uniform(3, 6)) + float(rng.uniform(-1.5, 1.5)),
                              float(y + rng.uniform(-1.5, 1.5)))
    for o in objs[1:]:  # forest trees are tall
        if o.role == "trunk":
            o.vertices = o.vertices * np.array([1.0, 1.0, 2.2])
        elif o.role == "foliage":
            o.vertices = o.vertices * np.array([1.0, 1.0, 1.6]) + np.array([0.0, 0.0, 3.5])
    objs.append(SceneObject("track", "sidewalk", *_box(float(rng.uniform(2, 3.5)), 300.0, 0.03, z0=-0.01,
                                                       cx=float(rng.uniform(-8, edge - 6)))))
    for k in range(int(rng.integers(0, 6))):
        objs += _tree(rng, f"tree_{k}", -float(rng.uniform(10, 80)), float(rng.uniform(-80, 80)))
    for k in range(int(rng.integers(2, 10))):
        objs.append(_bush(rng, f"bush_{k}", float(rng.uniform(-40, edge - 3)), float(rng.uniform(-60, 60))))
    objs += _user_objects(rng, user_meshes, n_user, extent=5.0)
    _on_terrain([o for o in objs if o.role not in ("terrain",)], height)
    _turned(objs, float(rng.uniform(0, 360)))
    return Scene("forest_edge", objs, focus=(0.0, 0.0, 1.5), street_half_width=6.0)


def village_scene(rng: np.random.Generator, user_meshes: list[Path] = (), n_user=(0, 2)) -> Scene:
    """A village lane: a narrow cobbled street 4 to 7 m wide between terraced houses of two or three storeys
    with gable roofs, garden walls with trees behind them in the gaps, a few lamp posts and bollards, now and
    then a church tower at the lane's end or a parked car, and fields and hills beyond the roofs. Most of the
    sky is cut off by the eaves: the strip overhead and down the lane is what a camera sees of it. The
    project keeps it out of training, with ``park``, as a held-out family for walks."""
    half = float(rng.uniform(2.0, 3.5))
    length = 120.0
    terrain, height = _open_terrain(rng, flat_radius=0.0, corridor=half + 30.0)
    objs: list[SceneObject] = [terrain, SceneObject("lane", "sidewalk", *_box(2 * half, length, 0.03, z0=-0.01))]
    for side in (-1, 1):
        y = -length / 2 + float(rng.uniform(0, 4))
        b = 0
        while y < length / 2 - 4:
            width = float(rng.uniform(5, 10))
            depth = float(rng.uniform(7, 11))
            setback = float(rng.uniform(0, 1.5))
            cx = side * (half + setback + depth / 2)
            if rng.random() < 0.18:  # a garden: a wall along the lane and a tree or bush behind it
                objs.append(SceneObject(f"wall_{side}_{b}", "fence",
                                        *_box(0.4, width, float(rng.uniform(0.9, 2.0)), cx=side * (half + 0.3),
                                              cy=y + width / 2)))
                if rng.random() < 0.7:
                    objs += _tree(rng, f"garden_{side}_{b}", side * (half + float(rng.uniform(2.5, 5.0))),
                                  y + width / 2)
                else:
                    objs.append(_bush(rng, f"garden_{side}_{b}", side * (half + 1.8), y + width / 2))
            else:  # a house, gable roof mostly (below 14 m, _building gives one 60 % of the time)
                storeys = int(rng.choice([2, 2, 3]))
                objs += _building(rng, f"house_{side}_{b}", cx, y + width / 2, width, depth,
                                  storeys * float(rng.uniform(2.6, 3.1)), side)
            y += width + (float(rng.uniform(0.5, 3.0)) if rng.random() < 0.2 else 0.0)
            b += 1
        for k, py in enumerate(np.arange(-length / 2 + rng.uniform(0, 20), length / 2, rng.uniform(18, 35))):
            ph = float(rng.uniform(3.5, 5.0)) if rng.random() < 0.6 else float(rng.uniform(0.8, 1.1))  # lamp or bollard
            pv, pf = _mesh(trimesh.creation.cylinder(radius=0.07 if ph > 2 else 0.12, height=ph, sections=10))
            pv[:, 2] += ph / 2
            objs.append(SceneObject(f"post_{side}_{k}", "pole", pv, pf, (side * (half - 0.3), float(py), 0.0)))
        if rng.random() < 0.4:
            objs += _car(rng, f"car_{side}", side * (half - 1.0), float(rng.uniform(-30, 30)), float(rng.choice([0, 180])))
    if rng.random() < 0.5:  # a church tower closing the lane's view, with a pyramid roof
        end = float(rng.choice([-1, 1])) * float(rng.uniform(45, 70))
        tw, th = float(rng.uniform(4, 7)), float(rng.uniform(14, 24))
        objs.append(SceneObject("tower", "building", *_box(tw, tw, th, cy=end)))
        rv, rf = _mesh(trimesh.creation.cone(radius=tw * 0.75, height=float(rng.uniform(4, 9)), sections=4))
        rv[:, 2] += th
        objs.append(SceneObject("tower_roof", "roof", rv, rf, (0.0, end, 0.0), 45.0))
    objs += _user_objects(rng, user_meshes, n_user, extent=half)
    heading = float(rng.uniform(0, 360))
    _turned(objs, -heading)
    return Scene("village", objs, focus=(0.0, 0.0, 1.6), street_heading_deg=heading, street_half_width=half)


# scene.kind "varied" (the training mix): every family but park and village, which validation and test keep
# to themselves
VARIED_KINDS = {"realistic": 0.3, "rural": 0.17, "plaza": 0.15, "lot": 0.15, "forest_edge": 0.13, "primitive": 0.1}
_BUILDERS = {"park": park_scene, "village": village_scene, "rural": rural_scene, "plaza": plaza_scene, "lot": lot_scene,
             "forest_edge": forest_edge_scene}


def build_scene(kind: str, rng: np.random.Generator, n_objects=(4, 10), user_meshes=(), n_user=(0, 3)) -> Scene:
    if kind == "mixed":
        kind = "primitive" if rng.random() < 0.3 else "realistic"
    elif kind == "varied":
        kind = str(rng.choice(list(VARIED_KINDS), p=list(VARIED_KINDS.values())))
    if kind in _BUILDERS:
        return _BUILDERS[kind](rng, user_meshes, n_user)
    if kind == "primitive":
        return primitive_scene(rng, n_objects, user_meshes, n_user)
    return realistic_scene(rng, user_meshes, n_user)


def list_user_meshes(folder: str) -> list[Path]:
    if not folder:
        return []
    p = Path(folder)
    if not p.is_dir():
        from estimator.core.errors import InputError

        raise InputError(f"config key 'scene.user_meshes': {folder} is not a folder")
    return sorted(x for x in p.iterdir() if x.suffix.lower() in (".obj", ".glb", ".ply"))


# ---------------------------------------------------------------------------------------------- cameras


@dataclass(frozen=True)
class CameraSpec:
    location: tuple[float, float, float]
    yaw_deg: float  # heading, clockwise from north
    pitch_deg: float
    roll_deg: float
    hfov_deg: float

    @property
    def R_world_from_camera(self) -> np.ndarray:
        return camera_pose(self.yaw_deg, self.pitch_deg, self.roll_deg)

    def as_dict(self) -> dict:
        return {"location": list(map(float, self.location)), "yaw_deg": self.yaw_deg, "pitch_deg": self.pitch_deg,
                "roll_deg": self.roll_deg, "hfov_deg": self.hfov_deg}


_FLOOR_ROLES = ("ground", "terrain", "road")


def _lane(scene: Scene) -> tuple[np.ndarray, np.ndarray] | None:
    """A village lane's unit vectors (forward along the lane, right across it) in world xy; None elsewhere."""
    if scene.kind != "village" or scene.street_heading_deg is None:
        return None
    h = math.radians(scene.street_heading_deg)
    return np.array([math.sin(h), math.cos(h)]), np.array([math.cos(h), -math.sin(h)])


def to_clearance_frame(scene: Scene, xy) -> np.ndarray:
    """World xy (..., 2) in the frame :func:`obstacle_boxes` draws its boxes in: a village lane's own
    (across, along), where its houses line up with the axes, and the world's x, y elsewhere."""
    xy = np.asarray(xy, dtype=np.float64)[..., :2]
    lane = _lane(scene)
    if lane is None:
        return xy
    fwd, right = lane
    return np.stack([xy @ right, xy @ fwd], axis=-1)


def obstacle_boxes(scene: Scene) -> np.ndarray:
    """(N, 4) bounds (x0, y0, x1, y1), in :func:`to_clearance_frame`'s frame, of everything a camera must not
    stand in or against: objects more than 0.25 m tall, not the ground, terrain or road. In a village the boxes
    are drawn in the lane's frame, so that a house beside a lane that runs diagonally does not cover the lane."""
    boxes = []
    for o in scene.objects:
        if o.role in _FLOOR_ROLES:
            continue
        v = o.world_vertices()
        if np.ptp(v[:, 2]) > 0.25:
            f = to_clearance_frame(scene, v[:, :2])
            boxes.append((*f.min(axis=0), *f.max(axis=0)))
    return np.asarray(boxes, dtype=np.float64).reshape(-1, 4)


def is_clear(xy, boxes: np.ndarray, clearance: float) -> bool:
    """True when ``xy`` (in the boxes' frame) lies at least ``clearance`` metres outside every box."""
    x, y = float(xy[0]), float(xy[1])
    inside = ((boxes[:, 0] - clearance < x) & (x < boxes[:, 2] + clearance)
              & (boxes[:, 1] - clearance < y) & (y < boxes[:, 3] + clearance))
    return not bool(inside.any())


def sample_camera(scene: Scene, rng: np.random.Generator, cam_cfg) -> CameraSpec:
    """A camera at eye or car-roof height looking at the scene's content, pitch near the horizon. With
    ``camera.clearance_m`` > 0 the spot is drawn again (up to 100 times) until it stands that far from every
    object: never inside a car or against a wall."""
    clearance = float(getattr(cam_cfg, "clearance_m", 0.0))
    if clearance <= 0:
        return _sample_camera(scene, rng, cam_cfg)
    boxes = obstacle_boxes(scene)
    for _ in range(100):
        cam = _sample_camera(scene, rng, cam_cfg)
        if is_clear(to_clearance_frame(scene, cam.location[:2]), boxes, clearance):
            break
    return cam


def _sample_camera(scene: Scene, rng: np.random.Generator, cam_cfg) -> CameraSpec:
    h = float(rng.uniform(*cam_cfg.height_m))
    hfov = float(rng.uniform(*cam_cfg.hfov_deg))
    roll = float(rng.uniform(*cam_cfg.roll_deg))
    lo, hi = cam_cfg.pitch_deg
    if scene.kind in ("realistic", "rural", "village") and scene.street_heading_deg is not None:
        along = float(rng.uniform(-25, 25))
        across = float(rng.uniform(-0.6, 0.6) * scene.street_half_width)
        sh = math.radians(scene.street_heading_deg)
        fwd = np.array([math.sin(sh), math.cos(sh)])
        right = np.array([math.cos(sh), -math.sin(sh)])
        xy = fwd * along + right * across
        yaw = (scene.street_heading_deg + float(rng.choice([0.0, 180.0])) + float(rng.uniform(-40, 40))) % 360
        pitch = float(rng.uniform(lo, hi))
        return CameraSpec((float(xy[0]), float(xy[1]), h), yaw, pitch, roll, hfov)
    if scene.kind == "park":  # in the open near the centre, any heading
        x, y = (float(t) for t in rng.uniform(-3, 3, 2))
        return CameraSpec((x, y, h), float(rng.uniform(0, 360)), float(rng.uniform(lo, hi)), roll, hfov)
    if scene.kind in ("plaza", "lot", "forest_edge"):  # standing in the open space, any heading
        r, a = scene.street_half_width * math.sqrt(float(rng.random())), float(rng.uniform(0, 2 * np.pi))
        return CameraSpec((r * math.cos(a), r * math.sin(a), h), float(rng.uniform(0, 360)), float(rng.uniform(lo, hi)),
                          roll, hfov)
    fx, fy, fz = scene.focus
    dist = float(rng.uniform(4.5, 10.0))
    heading = float(rng.uniform(0, 360))  # camera looks along this heading towards the focus
    x = fx - dist * math.sin(math.radians(heading))
    y = fy - dist * math.cos(math.radians(heading))
    look = math.degrees(math.atan2(fz - h, dist))
    pitch = float(np.clip(look + rng.uniform(-3, 3), lo, hi))
    yaw = (heading + float(rng.uniform(-8, 8))) % 360
    return CameraSpec((x, y, h), yaw, pitch, roll, hfov)


def camera_path(scene: Scene, rng: np.random.Generator, cam_cfg, frames: int, kind: str = "random") -> tuple[str, list[CameraSpec]]:
    """A camera path of ``frames`` poses: driving (forward with gentle turns; in a village lane the walker
    keeps to the lane, see :func:`lay_lane_walk`), pan, orbit, or static (one pose for every frame, as a
    locked-off camera). Where a path must see the sun, :func:`aim_at_sun` turns it afterwards."""
    if kind == "random":
        kind = str(rng.choice(["driving", "pan", "orbit"], p=[0.45, 0.3, 0.25]))
    start = sample_camera(scene, rng, cam_cfg)
    cams = []
    if kind == "static":
        cams = [start] * frames
    elif kind == "driving":
        step = float(rng.uniform(0.8, 2.5))
        turn = float(rng.uniform(-4, 4))
        x, y, z = start.location
        yaw = start.yaw_deg
        lane = _lane(scene) is not None
        if lane:
            step = min(step, 1.5)
        for _ in range(frames):
            cams.append(CameraSpec((x, y, z), yaw % 360, start.pitch_deg + float(rng.uniform(-1, 1)), start.roll_deg, start.hfov_deg))
            x += step * math.sin(math.radians(yaw))
            y += step * math.cos(math.radians(yaw))
            yaw += turn + float(rng.uniform(-1.5, 1.5))
        if lane:
            cams = lay_lane_walk(scene, cams, step, float(getattr(cam_cfg, "clearance_m", 0.0)))
    elif kind in ("pan", "continuous_pan"):
        wide = (60, 300) if kind == "pan" else (40, 100)
        sweep = float(rng.uniform(*wide)) * float(rng.choice([-1, 1]))
        for k in range(frames):
            yaw = start.yaw_deg + sweep * k / max(frames - 1, 1)
            cams.append(CameraSpec(start.location, yaw % 360, start.pitch_deg + float(rng.uniform(-2, 2)), start.roll_deg, start.hfov_deg))
    else:  # orbit around the focus (or a point ahead on the street)
        if scene.kind in ("realistic", "rural", "village", "plaza", "lot", "forest_edge"):
            fx, fy = start.location[0] + 8 * math.sin(math.radians(start.yaw_deg)), start.location[1] + 8 * math.cos(math.radians(start.yaw_deg))
        else:
            fx, fy = scene.focus[0], scene.focus[1]
        r = math.hypot(start.location[0] - fx, start.location[1] - fy)
        a0 = math.atan2(start.location[0] - fx, start.location[1] - fy)
        arc = math.radians(float(rng.uniform(40, 180))) * float(rng.choice([-1, 1]))
        for k in range(frames):
            a = a0 + arc * k / max(frames - 1, 1)
            x, y = fx + r * math.sin(a), fy + r * math.cos(a)
            yaw = math.degrees(math.atan2(fx - x, fy - y)) % 360
            cams.append(CameraSpec((x, y, start.location[2]), yaw, start.pitch_deg, start.roll_deg, start.hfov_deg))
    return kind, cams


# a lane walk turned to the sun looks at most this far off the lane at its middle frame: a walker films down
# the lane, not across it into a facade
LANE_SUN_DEG = 50.0


def lane_heading_deg(scene: Scene, yaw_deg: float) -> float:
    """The village lane's direction (one of its two headings) nearest to a view's heading."""
    h = float(scene.street_heading_deg)
    return h % 360 if abs((yaw_deg - h + 180) % 360 - 180) <= 90 else (h + 180) % 360


def lay_lane_walk(scene: Scene, cams: list[CameraSpec], step: float, clearance: float = 0.0) -> list[CameraSpec]:
    """A village walk's positions, its views kept: from the first pose, ``step`` metres a frame down the lane
    the way the middle frame looks. Where ``clearance`` > 0 the whole walk is moved across the lane, as little
    as it takes (in 0.1 m steps), until every pose stands that far from everything, a parked car included; a
    lane where cars stand on both sides, too close for that, has each pose moved on its own instead (the walker
    weaves between them); a pose that cannot be cleared at all stays on the line."""
    _, right = _lane(scene)
    heading = math.radians(lane_heading_deg(scene, cams[len(cams) // 2].yaw_deg))
    way = np.array([math.sin(heading), math.cos(heading)])
    xy0 = np.asarray(cams[0].location[:2], dtype=np.float64)
    xy = xy0[None] + step * np.arange(len(cams))[:, None] * way[None]
    if clearance > 0:
        boxes = obstacle_boxes(scene)
        limit = scene.street_half_width - clearance
        shifts = [float(s) for s in sorted(np.arange(-2 * limit, 2 * limit + 1e-9, 0.1), key=abs)]

        def clear(p, s):
            return abs(float(p @ right) + s) <= limit and is_clear(to_clearance_frame(scene, p + s * right), boxes,
                                                                   clearance)

        whole = next((s for s in shifts if all(clear(p, s) for p in xy)), None)
        if whole is not None:
            xy = xy + whole * right[None]
        else:
            xy = np.array([p + next((s for s in shifts if clear(p, s)), 0.0) * right for p in xy])
    return [replace(c, location=(float(p[0]), float(p[1]), c.location[2])) for c, p in zip(cams, xy)]


def aim_at_sun(scene: Scene, cams: list[CameraSpec], path_kind: str, sun_elevation_deg: float,
               sun_azimuth_deg: float, rng: np.random.Generator, clearance: float = 0.0
               ) -> tuple[list[CameraSpec], bool]:
    """A path turned by :func:`face_sun` to have the sun in view, and whether it was turned. A village lane
    walk is turned only where its view of the sun stays within :data:`LANE_SUN_DEG` of the lane's direction
    (it is then laid again down the lane the way it now looks, by :func:`lay_lane_walk`); otherwise it is left
    as drawn, since no one walking down that lane films the sun. "Within": the middle frame, turned to the sun (its
    azimuth within a third of the field of view), looks at most that far off the lane. The random draws are
    the same either way."""
    turned = face_sun(cams, sun_elevation_deg, sun_azimuth_deg, rng)
    if path_kind != "driving" or _lane(scene) is None:
        return turned, True
    mid = turned[len(turned) // 2]
    if abs((mid.yaw_deg - lane_heading_deg(scene, mid.yaw_deg) + 180) % 360 - 180) > LANE_SUN_DEG:
        return cams, False
    # the step down the lane (a walk that weaved round a car has sideways offsets too)
    fwd, _ = _lane(scene)
    step = abs(float((np.asarray(cams[1].location[:2]) - cams[0].location[:2]) @ fwd)) if len(cams) > 1 else 0.0
    return lay_lane_walk(scene, turned, step, clearance), True


def scene_triangles(scene: Scene) -> np.ndarray:
    """(N, 3, 3) world-frame triangles of every object in the scene."""
    return np.concatenate([o.world_vertices()[np.asarray(o.faces)] for o in scene.objects if len(o.faces)], axis=0)


def ray_blocked(origin, direction, triangles: np.ndarray, t_min: float = 1e-3) -> bool:
    """Whether the ray from ``origin`` along ``direction`` meets any triangle beyond ``t_min`` (Moller and
    Trumbore's test, on every triangle at once; trimesh's ray queries need rtree or embree, which the project
    does not install, and a village's 20 000 triangles take 5 ms a ray here)."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return bool(np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > t_min)))


def sun_visible(cams: list[CameraSpec], sun_world, aspect: float, triangles: np.ndarray) -> list[bool]:
    """Per pose, whether the sun's centre falls inside the frame and nothing in the scene (a roof, a tree, a
    hill) stands between the camera and it."""
    from estimator.panoseq import sun_in_frame

    sun = np.asarray(sun_world, dtype=np.float64)
    return [bool(sun_in_frame(c.R_world_from_camera, sun, c.hfov_deg, aspect)
                 and not ray_blocked(c.location, sun, triangles)) for c in cams]


def face_sun(cams: list[CameraSpec], sun_elevation_deg: float, sun_azimuth_deg: float, rng: np.random.Generator,
             pitch_range=(-10.0, 25.0)) -> list[CameraSpec]:
    """Turn a whole path about the vertical so that its middle frame looks within a third of its field of
    view of the sun's azimuth, and tilt it so that the sun sits inside that frame where the pitch range
    allows: footage with the sun disc or its glare in view."""
    mid = cams[len(cams) // 2]
    turn = (sun_azimuth_deg + float(rng.uniform(-1, 1)) * mid.hfov_deg / 3) - mid.yaw_deg
    v_half = math.degrees(math.atan(math.tan(math.radians(mid.hfov_deg / 2)) * 0.75))
    target = sun_elevation_deg - float(rng.uniform(0.2, 0.8)) * v_half
    tilt = float(np.clip(target, *pitch_range)) - mid.pitch_deg
    return [replace(c, yaw_deg=(c.yaw_deg + turn) % 360, pitch_deg=float(np.clip(c.pitch_deg + tilt, -30, 30)))
            for c in cams]
