"""Renders a melanin scene file in Blender Cycles: with the materials of a `melanin export --to
blender` script (the check that Blender draws an exported fit as `melanin render` does), or
with a Principled Hair BSDF built from the scene itself (`--material scene`: the comparison of
the forward model with Cycles, bounce by bounce with `--bounces`).

    blender -b --factory-startup --python-exit-code 2 --python eval/blender/render_scene.py -- \
        --scene data/cycles/scenes/ombre.json (--export OUT.py | --material scene) --out PREFIX \
        [--crop X,Y,W,H]... [--spp N] [--threads N] [--seed N] [--bounces N]

From the scene file it takes the strands (`hair.file`, a Cem Yuksel .hair file, and
`hair.radius` or the file's thickness), the orthographic camera, the directional lights
(irradiance = the sun's Strength), the ambient (the world colour) and the image size. It adds
the set of the bundled Cycles renders (data/cycles/README.md): a black diffuse backdrop at
z = -5 that hides the sky from behind, and the two grey cards.

* `--export OUT.py`: the exported script makes the material (run as `OUT.py -- --object
  melanin_hair`); the scene's regions and fibre are not used.
* `--material scene`: Cycles' Principled Hair BSDF in its "Absorption coefficient" mode with
  the scene's `fiber` (a Chiang fibre: IOR, Roughness, Radial Roughness, Offset; Coat 0) and
  the sigma_a of its one region, which must have constant eumelanin and pheomelanin (the
  absorption formula of docs/reference.md).
* `--bounces N`: Cycles' total, glossy and transmission bounce limits (default 256, where
  nothing is truncated). Cycles' N bounces are `melanin render --mode path` with
  `render.max_bounces` N + 1 (that counts path vertices).

Each --crop (Cycles pixels, origin top left) is rendered on its own, cropped to the border, to
PREFIX_N.exr (linear, float), and its mean linear RGB is printed; without --crop the whole
image goes to PREFIX_0.exr. Numbers and axes are the scene's: 1 Blender unit = 1 scene unit
(mm for the bundled swatch).
"""
import json
import math
import os
import runpy
import struct
import sys

import bpy
from mathutils import Matrix, Vector

HAIR_OBJECT = "melanin_hair"


def options(argv):
    args = argv[argv.index("--") + 1:] if "--" in argv else []
    o = {"crops": [], "spp": 64, "threads": 2, "seed": 0, "bounces": 256}
    i = 0
    while i < len(args):
        key, value = args[i], args[i + 1] if i + 1 < len(args) else None
        if value is None:
            raise SystemExit("render_scene.py: %s needs a value" % key)
        if key == "--crop":
            o["crops"].append([int(v) for v in value.split(",")])
        elif key in ("--scene", "--export", "--out", "--material"):
            o[key[2:]] = value
        elif key in ("--spp", "--threads", "--seed", "--bounces"):
            o[key[2:]] = int(value)
        else:
            raise SystemExit("render_scene.py: unknown option %s" % key)
        i += 2
    for k in ("scene", "out"):
        if k not in o:
            raise SystemExit("render_scene.py: --%s is required" % k)
    if ("export" in o) == ("material" in o):
        raise SystemExit("render_scene.py: give one of --export OUT.py and --material scene")
    if o.get("material", "scene") != "scene":
        raise SystemExit("render_scene.py: --material takes only `scene`")
    if o["bounces"] < 0:
        raise SystemExit("render_scene.py: --bounces must be >= 0")
    return o


def read_hair(path):
    """Strands of a Cem Yuksel .hair file: (list of point lists, default diameter)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"HAIR":
        raise SystemExit("render_scene.py: %s is not a .hair file" % path)
    count, points, flags, default_segments = struct.unpack_from("<4I", data, 4)
    (thickness,) = struct.unpack_from("<f", data, 20)
    offset = 128
    if flags & 1:
        segments = struct.unpack_from("<%dH" % count, data, offset)
        offset += 2 * count
    else:
        segments = [default_segments] * count
    if not flags & 2:
        raise SystemExit("render_scene.py: %s has no points" % path)
    xyz = struct.unpack_from("<%df" % (3 * points), data, offset)
    strands, k = [], 0
    for s in segments:
        strands.append([xyz[3 * j:3 * j + 3] for j in range(k, k + s + 1)])
        k += s + 1
    return strands, thickness


def add_strands(strands, radius):
    """A hair Curves object of round curves: the strands as edge chains of a mesh, turned into
    curves by Geometry Nodes (Mesh to Curve, Set Curve Radius) and applied, since Blender 3.4's
    Python API cannot size a Curves datablock. Intercept is then arc length / length."""
    mesh = bpy.data.meshes.new("melanin_strands")
    flat = [c for s in strands for p in s for c in p]
    mesh.vertices.add(len(flat) // 3)
    mesh.vertices.foreach_set("co", flat)
    edges, k = [], 0
    for s in strands:
        for j in range(len(s) - 1):
            edges += [k + j, k + j + 1]
        k += len(s)
    mesh.edges.add(len(edges) // 2)
    mesh.edges.foreach_set("vertices", edges)
    mesh.update()
    source = bpy.data.objects.new("melanin_strands", mesh)
    bpy.context.scene.collection.objects.link(source)
    obj = bpy.data.objects.new(HAIR_OBJECT, bpy.data.hair_curves.new(HAIR_OBJECT))
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("melanin_strands_to_curves", "GeometryNodeTree")
    tree.outputs.new("NodeSocketGeometry", "Geometry")
    info = tree.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = source
    to_curve = tree.nodes.new("GeometryNodeMeshToCurve")
    set_radius = tree.nodes.new("GeometryNodeSetCurveRadius")
    set_radius.inputs["Radius"].default_value = radius
    out = tree.nodes.new("NodeGroupOutput")
    tree.links.new(info.outputs["Geometry"], to_curve.inputs["Mesh"])
    tree.links.new(to_curve.outputs["Curve"], set_radius.inputs["Curve"])
    tree.links.new(set_radius.outputs["Curve"], out.inputs[0])
    modifier = obj.modifiers.new("strands", "NODES")
    modifier.node_group = tree
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.modifier_apply(modifier=modifier.name)
    bpy.data.objects.remove(source)
    if len(obj.data.curves) != len(strands):
        raise SystemExit("render_scene.py: built %d curves for %d strands" % (len(obj.data.curves), len(strands)))
    return obj


def frame(z_axis, up):
    """A rotation whose local +Z is `z_axis` and whose local +Y is as close to `up` as possible."""
    z = Vector(z_axis).normalized()
    x = Vector(up).cross(z)
    if x.length < 1e-9:
        x = Vector((1, 0, 0)).cross(z)
    x.normalize()
    y = z.cross(x)
    return Matrix((x, y, z)).transposed().to_4x4()


def diffuse(name, albedo):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    mat.node_tree.nodes.remove(bsdf)
    d = mat.node_tree.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (albedo, albedo, albedo, 1.0)
    d.inputs["Roughness"].default_value = 0.0
    mat.node_tree.links.new(d.outputs["BSDF"], mat.node_tree.nodes["Material Output"].inputs["Surface"])
    return mat


def add_plane(name, centre, size, albedo):
    mesh = bpy.data.meshes.new(name)
    hx, hy = size[0] / 2, size[1] / 2
    mesh.from_pydata([(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0)], [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new(name, mesh)
    obj.location = centre
    mesh.materials.append(diffuse(name, albedo))
    bpy.context.scene.collection.objects.link(obj)


def build(scene_path, spp, threads, seed, bounces):
    with open(scene_path) as f:
        spec = json.load(f)
    base = os.path.dirname(os.path.abspath(scene_path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    hair = spec["hair"]
    strands, thickness = read_hair(os.path.join(base, hair["file"]))
    add_strands(strands, hair.get("radius", thickness / 2))

    cam_spec = spec["camera"]
    if cam_spec["projection"] != "orthographic":
        raise SystemExit("render_scene.py: only orthographic cameras")
    cam = bpy.data.cameras.new("melanin_camera")
    cam.type = "ORTHO"
    cam.sensor_fit = "VERTICAL"
    cam.ortho_scale = cam_spec["ortho_scale"]
    cam.clip_start, cam.clip_end = 0.01, 10000.0
    cam_obj = bpy.data.objects.new("melanin_camera", cam)
    position = Vector(cam_spec["position"])
    cam_obj.matrix_world = Matrix.Translation(position) @ frame(position - Vector(cam_spec["look_at"]), cam_spec.get("up", [0, 1, 0]))
    sc.collection.objects.link(cam_obj)
    sc.camera = cam_obj

    for i, light in enumerate(spec.get("lights", [])):
        e = light["irradiance"]
        strength = max(e)
        sun = bpy.data.lights.new("melanin_sun_%d" % i, "SUN")
        sun.energy = strength
        sun.color = [c / strength for c in e] if strength > 0 else (1, 1, 1)
        sun.angle = math.radians(0.5)
        sun_obj = bpy.data.objects.new(sun.name, sun)
        sun_obj.matrix_world = frame(light["direction"], (0, 1, 0))
        sc.collection.objects.link(sun_obj)

    world = bpy.data.worlds.new("melanin_world")
    world.use_nodes = True
    ambient = spec.get("ambient", [0, 0, 0])
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (*ambient, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 1.0
    sc.world = world

    # The set of the bundled Cycles renders: black backdrop, white 80 % and grey 18 % cards.
    add_plane("melanin_backdrop", (0, 0, -5), (120, 120), 0.0)
    add_plane("melanin_card_white80", (8, 11, 0.5), (5, 5), 0.8)
    add_plane("melanin_card_grey18", (8, -11, 0.5), (5, 5), 0.18)

    r = spec["render"]
    sc.render.engine = "CYCLES"
    sc.render.resolution_x, sc.render.resolution_y = r["width"], r["height"]
    sc.render.resolution_percentage = 100
    sc.render.threads_mode = "FIXED"
    sc.render.threads = threads
    sc.render.film_transparent = False
    sc.cycles.filter_width = 1.5
    sc.cycles.device = "CPU"
    sc.cycles.samples = spp
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.use_denoising = False
    sc.cycles.seed = seed
    sc.cycles.max_bounces = bounces
    sc.cycles.glossy_bounces = bounces
    sc.cycles.transmission_bounces = bounces
    sc.cycles.diffuse_bounces = 8
    sc.cycles.caustics_reflective = True
    sc.cycles.caustics_refractive = True
    sc.cycles.blur_glossy = 0.0
    sc.cycles.sample_clamp_direct = 0.0
    sc.cycles.sample_clamp_indirect = 0.0
    sc.cycles.pixel_filter_type = "BLACKMAN_HARRIS"
    sc.cycles_curves.shape = "THICK"
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    return sc, spec


# The absorption formula: sigma_a per unit radius = K (rho_e^2 SIGMA_E + rho_p^2 SIGMA_P).
K = 33.0
SIGMA_E = (0.419, 0.697, 1.37)
SIGMA_P = (0.187, 0.4, 1.05)


def scene_material(spec):
    """A Principled Hair BSDF ("Absorption coefficient") from the scene's fibre and its one
    region of constant melanin, assigned to the hair."""
    fiber = spec.get("fiber", {})
    if fiber.get("model", "chiang") != "chiang":
        raise SystemExit("render_scene.py: --material scene needs a Chiang fibre")
    regions = spec.get("regions", [])
    if len(regions) != 1:
        raise SystemExit("render_scene.py: --material scene needs exactly one region")
    rho_e, rho_p = regions[0].get("eumelanin"), regions[0].get("pheomelanin", 0.0)
    if not all(isinstance(v, (int, float)) for v in (rho_e, rho_p)):
        raise SystemExit("render_scene.py: --material scene needs constant eumelanin and pheomelanin")
    sigma = [K * (rho_e ** 2 * e + rho_p ** 2 * p) for e, p in zip(SIGMA_E, SIGMA_P)]
    mat = bpy.data.materials.new("melanin_scene_hair")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.remove(nodes["Principled BSDF"])
    hair = nodes.new("ShaderNodeBsdfHairPrincipled")
    hair.parametrization = "ABSORPTION"
    hair.inputs["Absorption Coefficient"].default_value = sigma
    hair.inputs["IOR"].default_value = fiber.get("eta", 1.55)
    hair.inputs["Roughness"].default_value = fiber.get("beta_m", 0.3)
    hair.inputs["Radial Roughness"].default_value = fiber.get("beta_n", 0.3)
    hair.inputs["Offset"].default_value = math.radians(fiber.get("alpha_deg", 2.0))
    hair.inputs["Coat"].default_value = 0.0
    hair.inputs["Random Roughness"].default_value = 0.0
    mat.node_tree.links.new(hair.outputs["BSDF"], nodes["Material Output"].inputs["Surface"])
    bpy.data.objects[HAIR_OBJECT].data.materials.append(mat)
    print("render_scene.py: material %s, sigma_a %s" % (mat.name, sigma))


def apply_export(script):
    """Runs the exported script as Blender would with `-- --object melanin_hair`."""
    saved = sys.argv
    sys.argv = ["blender", "--", "--object", HAIR_OBJECT]
    try:
        runpy.run_path(script, run_name="__main__")
    finally:
        sys.argv = saved
    slots = bpy.data.objects[HAIR_OBJECT].data.materials
    if len(slots) == 0 or slots[0] is None:
        raise SystemExit("render_scene.py: the export assigned no material to %s" % HAIR_OBJECT)
    print("render_scene.py: material %s" % slots[0].name)


def render(sc, crops, prefix):
    width, height = sc.render.resolution_x, sc.render.resolution_y
    for n, crop in enumerate(crops or [[0, 0, width, height]]):
        x, y, w, h = crop
        sc.render.use_border = True
        sc.render.use_crop_to_border = True
        sc.render.border_min_x, sc.render.border_max_x = x / width, (x + w) / width
        sc.render.border_min_y, sc.render.border_max_y = 1 - (y + h) / height, 1 - y / height
        sc.render.filepath = "%s_%d.exr" % (prefix, n)
        bpy.ops.render.render(write_still=True)
        pixels = bpy.data.images.load(sc.render.filepath).pixels[:]
        n = len(pixels) // 4
        mean = [sum(pixels[c::4]) / n for c in range(3)]
        print("render_scene.py: wrote %s (crop %s), mean linear RGB %.6f %.6f %.6f"
              % (sc.render.filepath, crop, mean[0], mean[1], mean[2]))


def main():
    o = options(sys.argv)
    sc, spec = build(o["scene"], o["spp"], o["threads"], o["seed"], o["bounces"])
    if "export" in o:
        apply_export(o["export"])
    else:
        scene_material(spec)
    render(sc, o["crops"], o["out"])


main()
