"""The bpy scene (blender/scene): geometry of the rig, depth, boom, ground, masks, imports.

bpy runs only in subprocesses (conftest.run_python); each test renders a few 64×36 pairs.
Expected pixels come from the plan side's pinhole model (stereo_lightning/studio/camera.py), so
these tests also pin the renderer to the geometry the labels are computed with.
"""

import json
import shutil
import subprocess
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from stereo_lightning.studio import aircraft
from stereo_lightning.studio.aerial_texture import aerial_image, write_png
from stereo_lightning.studio.camera import StereoRig
from tests.helpers import REPO, run_python

W, H = 64, 36
# The scene's default cache folder: the 2048² procedural tile is drawn once per machine.
SHARED_CACHE = Path(tempfile.gettempdir()) / "stereo_lightning-cache"
RIG = StereoRig(W, H, 90.0, 2.0)

# Runs in the child: builds a StudioScene from the config dict in argv[1] and renders the jobs
# in argv[2] (a JSON list of render_pair keyword arguments).
RENDER = """
import json, sys
from blender.scene import StudioScene
from stereo_lightning.studio.config import config_from_dict
config = config_from_dict(json.loads(sys.argv[1]))
scene = StudioScene(config, cache_dir=sys.argv[3])
for job in json.loads(sys.argv[2]):
    scene.render_pair(**job)
print("BLENDER", scene.blender_version)
"""


def config(subject="sphere", boom=False, ground=False, engine="workbench", size=(W, H), **scene):
    return {
        "name": "test",
        "camera": {"hfov_deg": 90.0, "resolution": list(size), "baseline_m": 2.0},
        "scene": {"subject": subject, "boom": boom, "ground": {"enabled": ground}, **scene},
        "render": {"engine": engine, "cycles_samples": 16},
    }


def render(tmp_path, cfg, jobs, cache=None):
    for job in jobs:
        for key in ("left", "right", "left_depth", "right_depth", "left_mask", "right_mask"):
            if key in job:
                job[key] = str(tmp_path / job[key])
    result = run_python(
        ["-c", RENDER, json.dumps(cfg), json.dumps(jobs), str(cache or tmp_path / "cache")]
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def rgb(path):
    return np.asarray(Image.open(path).convert("RGB")).astype(float)


def read_depth_channel(path):
    """Planar depth in metres: bpy 5.0 writes one channel 'V', Blender 3.4 writes R=G=B."""
    with OpenEXR.File(str(path)) as exr:
        channels = exr.channels()
        name = "V" if "V" in channels else sorted(channels)[0]
        pixels = channels[name].pixels
    return pixels[..., 0] if pixels.ndim == 3 else pixels


def centroid(weights):
    """Weighted mean of pixel centres (index + 0.5); weights may be a boolean mask."""
    weights = np.asarray(weights, dtype=float)
    assert weights.sum() > 0, "nothing found"
    rows, cols = np.indices(weights.shape)
    total = weights.sum()
    return np.array([(weights * (cols + 0.5)).sum(), (weights * (rows + 0.5)).sum()]) / total


def red(image):
    """How much of each pixel is sphere, against a plain sky (the corner's colour): its colour
    distance from the sky, full at 80 % of red's. Anti-aliased edges weigh in by coverage, so
    the centroid is sub-pixel. Not a red threshold: studio light leaves one side dark."""
    sky = image[0, 0]
    distance = np.abs(image - sky).sum(axis=2)
    return np.clip(distance / (0.8 * np.abs(sky - [255, 0, 0]).sum()), 0.0, 1.0)


def assert_mask_covers_box(mask, centre, size, side, tolerance=1.0):
    """The mask's pixel extent equals that of the projected corners of an axis-aligned box
    (up to pixel-centre sampling), which pins position, scale and frame of a model."""
    half = np.asarray(size, dtype=float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pixels, _ = RIG.project(np.asarray(centre) + corners * half, side)
    rows, cols = np.nonzero(mask)
    found = np.array([cols.min(), cols.max() + 1, rows.min(), rows.max() + 1], dtype=float)
    lo, hi = pixels.min(axis=0), pixels.max(axis=0)
    expected = np.array([lo[0], hi[0], lo[1], hi[1]])
    assert np.abs(found - expected).max() < tolerance, (side, found, expected)


SPHERE_POSITIONS = [(6.0, 0.0, 0.0), (7.0, 1.5, -0.8), (8.0, -2.0, 1.0)]


@pytest.mark.parametrize("engine", ["workbench", "cycles"])
def test_sphere_lands_on_its_projection_and_triangulates_to_its_label(tmp_path, engine):
    jobs = [
        {
            "position": list(p),
            "left": f"l{i}.png",
            "right": f"r{i}.png",
            "left_depth": f"ld{i}.exr",
            "right_depth": f"rd{i}.exr",
        }
        for i, p in enumerate(SPHERE_POSITIONS)
    ]
    render(tmp_path, config(engine=engine), jobs)
    for i, position in enumerate(SPHERE_POSITIONS):
        centres = {}
        for side in ("left", "right"):
            image = rgb(tmp_path / f"{side[0]}{i}.png")
            assert image.shape == (H, W, 3)
            centres[side] = centroid(red(image))
            expected, _ = RIG.project(np.array(position), side)
            # Within a pixel: a wrong sign, baseline or FOV would move it by several.
            assert np.abs(centres[side] - expected).max() < 1.0, (side, position, centres[side])
            # And within 0.2 px of the exact centre of the sphere's image.
            exact = RIG.sphere_image_centre(position, side, 1.0)
            assert np.abs(centres[side] - exact).max() < 0.2, (side, position, centres[side])
        # Depth from the centroids' disparity. Two errors: perspective pushes each centroid
        # outwards (exactly `bias` metres of depth, computed from the exact image centres), and
        # each centroid is good to 0.2 px, so the disparity to 0.4 px: Z²·0.4/(f·B) metres.
        x = position[0]
        triangulated = RIG.triangulate(centres["left"], centres["right"])
        exact = RIG.triangulate(
            *(RIG.sphere_image_centre(position, s, 1.0) for s in ("left", "right"))
        )
        bias = abs(exact[0] - x)
        assert abs(triangulated[0] - x) < bias + x**2 * 0.4 / (RIG.focal_px * 2.0), triangulated
        # The depth EXR at the pixel under the projected centre: the planar depth of that
        # pixel's ray where it meets the sphere (to 2 cm: depth-buffer precision, not pixels).
        for side in ("left", "right"):
            depth = read_depth_channel(tmp_path / f"{side[0]}d{i}.exr")
            assert depth.shape == (H, W)
            (u, v), _ = RIG.project(np.array(position), side)
            col, row = int(u), int(v)
            ray = RIG.back_project(np.array([col + 0.5, row + 0.5]), 1.0, side) - RIG.centre(side)
            offset = RIG.centre(side) - np.array(position)
            b, c = ray @ offset, offset @ offset - 1.0
            t = (-b - np.sqrt(b * b - (ray @ ray) * c)) / (ray @ ray)
            assert depth[row, col] == pytest.approx(t, abs=0.02), (side, position)
            assert depth[0, 0] > 1e3, "sky: nothing hit"


def test_boom_shows_in_both_masks_and_hides_part_of_a_low_receiver(tmp_path):
    pose = {"position": [14.0, 0.0, -3.0], "rotation_deg": [0.0, 0.0, 0.0]}
    job = {**pose, "left": "l.png", "right": "r.png", "left_mask": "lm.png", "right_mask": "rm.png"}
    render(tmp_path / "boom", config("receiver", boom=True), [dict(job)])
    render(tmp_path / "none", config("receiver", boom=False), [dict(job)])
    for side in ("l", "r"):
        with_boom = np.asarray(Image.open(tmp_path / "boom" / f"{side}m.png"))
        without = np.asarray(Image.open(tmp_path / "none" / f"{side}m.png"))
        assert with_boom.shape == (H, W) and with_boom.dtype == np.uint8
        assert set(np.unique(with_boom)) <= {0, 128, 255}, "masks are not anti-aliased"
        boom_pixels = with_boom == 128
        assert boom_pixels.mean() > 0.02, "the boom reaches into the view"
        assert not (without == 128).any(), "no boom in the no-boom scene"
        receiver_with, receiver_without = (with_boom == 255).sum(), (without == 255).sum()
        assert receiver_without > 20
        assert receiver_with < receiver_without, "the boom occludes part of the receiver"
        # The boom is drawn in the colour image too, where the mask says.
        colour_with = rgb(tmp_path / "boom" / f"{side}.png")
        colour_without = rgb(tmp_path / "none" / f"{side}.png")
        changed = np.abs(colour_with - colour_without).sum(axis=2) > 30
        assert changed[boom_pixels].mean() > 0.8


def test_procedural_receiver_covers_the_projection_of_its_own_vertices(tmp_path):
    # Nose toward the cameras, span along Y, reference point at the label: the mask's extent
    # equals the extent of the projected aircraft vertices, up to pixel sampling.
    # 128×72, so that the 0.32 m-thick wing tips are over a pixel thick at 18 m.
    position, rotation = np.array([18.0, 1.0, -0.5]), (4.0, -3.0, 6.0)
    job = {"position": list(position), "rotation_deg": list(rotation)}
    job |= {"left": "l.png", "right": "r.png", "left_mask": "lm.png", "right_mask": "rm.png"}
    rig = StereoRig(128, 72, 90.0, 2.0)
    render(tmp_path, config("receiver", size=(128, 72)), [job])
    vertices = np.concatenate([part.mesh()[0] for part in aircraft.RECEIVER_PARTS])
    world = vertices @ aircraft.rotation_matrix(rotation).T + position
    for side in ("left", "right"):
        mask = np.asarray(Image.open(tmp_path / f"{side[0]}m.png")) == 255
        rows, cols = np.nonzero(mask)
        pixels, _ = rig.project(world, side)
        expected = np.array(
            [pixels[:, 0].min(), pixels[:, 0].max(), pixels[:, 1].min(), pixels[:, 1].max()]
        )
        found = np.array([cols.min(), cols.max() + 1, rows.min(), rows.max() + 1], dtype=float)
        # Pixel-centre sampling moves an edge up to a pixel inwards, a little more where the
        # outermost part (a fin tip, 0.16 m thick: 0.6 px here) is thinner than a pixel.
        assert np.abs(found - expected).max() < 1.5, (side, found, expected)


def test_the_attitude_convention_is_what_the_pixels_show(tmp_path):
    # docs/reference/data-format.md: R = Rz(yaw) Ry(pitch) Rx(roll), body → world. A large
    # attitude, rendered, covers the projection of the vertices turned by that matrix, and not
    # by the same angles composed the other way round (which a mixed-up convention would give).
    position, rotation = np.array([18.0, 0.5, 0.0]), (20.0, -15.0, 35.0)
    job = {"position": list(position), "rotation_deg": list(rotation)}
    job |= {"left": "l.png", "right": "r.png", "left_mask": "lm.png", "right_mask": "rm.png"}
    rig = StereoRig(128, 72, 90.0, 2.0)
    render(tmp_path, config("receiver", size=(128, 72)), [job])
    vertices = np.concatenate([part.mesh()[0] for part in aircraft.RECEIVER_PARTS])
    about_one_axis = ((rotation[0], 0, 0), (0, rotation[1], 0), (0, 0, rotation[2]))
    roll, pitch, yaw = (aircraft.rotation_matrix(angles) for angles in about_one_axis)
    conventions = {"contract": yaw @ pitch @ roll, "reversed": roll @ pitch @ yaw}
    np.testing.assert_allclose(conventions["contract"], aircraft.rotation_matrix(rotation))
    mask = np.asarray(Image.open(tmp_path / "lm.png")) == 255
    rows, cols = np.nonzero(mask)
    found = np.array([cols.min(), cols.max() + 1, rows.min(), rows.max() + 1], dtype=float)
    miss = {}
    for name, matrix in conventions.items():
        pixels, _ = rig.project(vertices @ matrix.T + position, "left")
        expected = [pixels[:, 0].min(), pixels[:, 0].max(), pixels[:, 1].min(), pixels[:, 1].max()]
        miss[name] = np.abs(found - np.array(expected)).max()
    assert miss["contract"] < 1.5 and miss["reversed"] > 3.0, miss


def test_ground_texture_is_visible_below_the_horizon(tmp_path):
    texture = tmp_path / "aerial.png"
    write_png(texture, aerial_image(3, size_px=256, metres_per_pixel=40.0))
    job = {"position": [40.0, 0.0, 12.0], "left": "l.png", "right": "r.png"}
    textured = config()
    textured["scene"]["ground"] = {"enabled": True, "texture": str(texture)}
    render(tmp_path / "ground", textured, [dict(job)])
    render(tmp_path / "plain", config(ground=False), [dict(job)])
    sky = np.array([0.45, 0.62, 0.85]) ** (1 / 2.2) * 255  # roughly, through the sRGB curve
    for side in ("l", "r"):
        below = rgb(tmp_path / "ground" / f"{side}.png")[H // 2 + 4 :]
        assert below.std(axis=(0, 1)).max() > 8, "textured ground is not uniform"
        assert np.abs(below.mean(axis=(0, 1)) - sky).max() > 30, "ground, not sky, below"
        plain = rgb(tmp_path / "plain" / f"{side}.png")[H // 2 + 4 :]
        assert plain.std(axis=(0, 1)).max() < 1.0, "without ground: only sky"
        above = rgb(tmp_path / "ground" / f"{side}.png")[:4]
        assert above.std(axis=(0, 1)).max() < 1.0, "above the horizon: sky"


def test_procedural_ground_renders_in_workbench_and_cycles(tmp_path):
    # The default cache folder is shared between runs, so the 2048² tile is drawn once.
    job = {"position": [16.0, 0.0, 0.0], "left": "l.png", "right": "r.png"}
    for engine in ("workbench", "cycles"):
        render(
            tmp_path / engine,
            config("receiver", ground=True, engine=engine),
            [dict(job)],
            cache=str(SHARED_CACHE),
        )
        below = rgb(tmp_path / engine / "l.png")[H - 8 :]
        assert below.std(axis=(0, 1)).max() > 5, engine
        _, green, blue = below.mean(axis=(0, 1))
        assert blue < green, f"{engine}: farmland (blue under green) below, not sky"


def test_an_imported_model_is_placed_by_its_reference_point(tmp_path):
    # A 2 m cube modelled off-centre (corner at the origin), brought back by reference_point.
    obj = tmp_path / "cube.obj"
    corners = [(x, y, z) for x in (0, 2) for y in (0, 2) for z in (0, 2)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    obj.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
        + "".join("f " + " ".join(map(str, f)) + "\n" for f in faces)
    )
    # Blender's OBJ importer turns the file's Y-up into Z-up, (x, y, z) -> (x, −z, y): the
    # cube's centre (1, 1, 1) arrives at (1, −1, 1), and at half that after scale 0.5.
    receiver = {"model": str(obj), "scale": 0.5, "reference_point_m": [0.5, -0.5, 0.5]}
    position = [6.0, 1.0, 0.5]
    job = {
        "position": position,
        "left": "l.png",
        "right": "r.png",
        "left_mask": "lm.png",
        "right_mask": "rm.png",
    }
    render(tmp_path, config("receiver", receiver=receiver), [job])
    for side in ("left", "right"):
        mask = np.asarray(Image.open(tmp_path / f"{side[0]}m.png")) == 255
        assert_mask_covers_box(mask, position, (1.0, 1.0, 1.0), side)


MAKE_MODELS = """
import sys, bpy
from pathlib import Path
out = Path(sys.argv[1])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_cube_add(size=2.0, location=(3.0, 0.0, 0.0))
bpy.context.object.name = "fuselage"
bpy.ops.mesh.primitive_cube_add(size=1.0, location=(3.0, 4.0, 0.0))
bpy.context.object.name = "decoy"  # must stay behind when object_name picks "fuselage"
bpy.ops.wm.save_as_mainfile(filepath=str(out / "model.blend"))
bpy.data.objects.remove(bpy.data.objects["decoy"])
bpy.ops.export_scene.gltf(filepath=str(out / "model.glb"), export_format="GLB")
"""


@pytest.mark.parametrize("suffix", [".blend", ".glb"])
def test_blend_and_gltf_models_are_placed_by_their_reference_point(tmp_path, suffix):
    result = run_python(["-c", MAKE_MODELS, str(tmp_path)])
    assert result.returncode == 0, result.stderr[-2000:]
    # A 2 m cube centred 3 m along the model's x; glTF keeps it there after the round trip.
    receiver = {"model": str(tmp_path / f"model{suffix}"), "reference_point_m": [3.0, 0.0, 0.0]}
    if suffix == ".blend":
        receiver["object_name"] = "fuselage"
    position = [8.0, -1.0, 0.5]
    job = {"position": position, "left": "l.png", "right": "r.png"}
    job |= {"left_mask": "lm.png", "right_mask": "rm.png"}
    render(tmp_path, config("receiver", receiver=receiver), [job])
    for side in ("left", "right"):
        mask = np.asarray(Image.open(tmp_path / f"{side[0]}m.png")) == 255
        assert_mask_covers_box(mask, position, (2.0, 2.0, 2.0), side)  # and no decoy


def test_a_missing_model_is_one_clear_error():
    code = textwrap.dedent(
        """
        from types import SimpleNamespace as NS
        from blender.scene import StudioScene
        from stereo_lightning.studio.config import ConfigError, config_from_dict
        config = config_from_dict({"name": "t", "scene": {"ground": {"enabled": False}}})
        bad = NS(**{**vars(config), "scene": NS(**{**vars(config.scene),
                 "receiver": NS(**{**vars(config.scene.receiver), "model": "nope/missing.glb"})})})
        try:
            StudioScene(bad)
        except ConfigError as error:
            print("ERROR", error)
        """
    )
    result = run_python(code)
    assert result.returncode == 0, result.stderr[-2000:]
    line = next(x for x in result.stdout.splitlines() if x.startswith("ERROR"))
    assert "scene.receiver.model" in line and "nope/missing.glb" in line


def test_per_sample_renders_add_no_data_blocks(tmp_path):
    code = textwrap.dedent(
        """
        import sys, bpy
        from pathlib import Path
        from blender.scene import StudioScene
        from stereo_lightning.studio.config import ConfigError, config_from_dict
        config = config_from_dict({"name": "t", "camera": {"resolution": [32, 18]},
                                   "scene": {"boom": True, "ground": {"enabled": False}}})
        scene = StudioScene(config)
        out = Path(sys.argv[1])
        def counts():
            return {k: len(getattr(bpy.data, k)) for k in
                    ("images", "meshes", "materials", "objects", "node_groups", "textures")}
        def pair(i):
            scene.render_pair((15 + i % 3, 0, 0), (i, 0, 0), left=out / "l.png",
                              right=out / "r.png", left_depth=out / "ld.exr",
                              left_mask=out / "lm.png")
        pair(0)
        before = counts()
        for i in range(1, 6):
            pair(i)
        print("COUNTS", before == counts(), before, counts())
        """
    )
    result = run_python(["-c", code, str(tmp_path)])
    assert result.returncode == 0, result.stderr[-2000:]
    line = next(x for x in result.stdout.splitlines() if x.startswith("COUNTS"))
    assert line.startswith("COUNTS True"), line


BLENDER_SCRIPT = """
import sys
args = sys.argv[sys.argv.index("--") + 1 :]
sys.path.insert(0, args[0])
sys.path.append(args[0] + "/.blender-deps")  # what `make blender-deps` gives Blender's Python
from pathlib import Path
from blender.scene import StudioScene
from stereo_lightning.studio.config import config_from_dict
out, subject, engine = Path(args[1]), args[2], args[3]
config = config_from_dict({
    "camera": {"hfov_deg": 90.0, "resolution": [64, 36], "baseline_m": 2.0},
    "scene": {"subject": subject, "sphere_radius_m": 1.0, "boom": subject == "receiver",
              "ground": {"enabled": subject == "receiver"}},
    "render": {"engine": engine, "cycles_samples": 8, "depth": True, "mask": True},
})
scene = StudioScene(config, cache_dir=args[4])
position = (7.0, 1.5, -0.8) if subject == "sphere" else (16.0, 0.0, -2.0)
scene.render_pair(position, (0, 0, 0), left=out / "l.png", right=out / "r.png",
                  left_depth=out / "ld.exr", right_depth=out / "rd.exr",
                  left_mask=out / "lm.png", right_mask=out / "rm.png")
print("BLENDER", scene.blender_version)
"""


def run_blender(tmp_path, subject, engine):
    script = tmp_path / "render.py"
    script.write_text(BLENDER_SCRIPT)
    out = tmp_path / f"{subject}-{engine}"
    command = ["blender", "-b", "--factory-startup", "--python-exit-code", "1", "-P", str(script)]
    arguments = [str(REPO), str(out), subject, engine, str(SHARED_CACHE)]
    result = subprocess.run(
        [*command, "--", *arguments], capture_output=True, text=True, timeout=300
    )
    assert "No module named 'numpy'" not in result.stdout + result.stderr, (
        "Blender's Python lacks numpy: run `make blender-deps`"
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    return out


@pytest.mark.blender_exe
@pytest.mark.skipif(shutil.which("blender") is None, reason="no `blender` executable on PATH")
def test_the_sphere_renders_under_the_blender_executable(tmp_path):
    out = run_blender(tmp_path, "sphere", "workbench")
    position = np.array([7.0, 1.5, -0.8])
    for side in ("left", "right"):
        image = rgb(out / f"{side[0]}.png")
        expected, _ = RIG.project(position, side)
        assert np.abs(centroid(red(image)) - expected).max() < 1.0, side
        mask = np.asarray(Image.open(out / f"{side[0]}m.png"))
        assert np.abs(centroid(mask == 255) - expected).max() < 1.0, side
        depth = read_depth_channel(out / f"{side[0]}d.exr")
        assert depth.min() == pytest.approx(position[0] - 1.0, abs=0.15)  # the nearest point


@pytest.mark.blender_exe
@pytest.mark.skipif(shutil.which("blender") is None, reason="no `blender` executable on PATH")
@pytest.mark.parametrize("engine", ["workbench", "cycles"])
def test_the_receiver_scene_renders_under_the_blender_executable(tmp_path, engine):
    out = run_blender(tmp_path, "receiver", engine)
    for side in ("l", "r"):
        mask = np.asarray(Image.open(out / f"{side}m.png"))
        assert (mask == 255).sum() > 20 and (mask == 128).sum() > 20, "receiver and boom"
        below = rgb(out / f"{side}.png")[H - 6 :][~(mask[H - 6 :] > 0)]
        assert below.std(axis=0).max() > 5, "textured ground"
        depth = read_depth_channel(out / f"{side}d.exr")
        assert 5.0 < depth[mask == 255].min() < 16.0


def test_sphere_masks_sit_on_the_exact_projection_to_a_tenth_of_a_pixel(tmp_path):
    """At the demo's 320×180 the binary mask's centroid is free of shading (unlike the colour
    image's) and of coarse pixel quantisation, so it pins the renderer to the labels' pinhole
    model: a quarter-pixel shift (pixel corners for centres, an off-by-one in supersampling)
    would move it by 0.25 px; measured here within 0.04 px."""
    width, height = 320, 180
    rig = StereoRig(width, height, 90.0, 2.0)
    positions = [(14.0, 0.0, 0.0), (15.0, 3.0, -2.0), (17.0, -4.0, 3.0)]
    jobs = [
        {"position": list(p), "left": f"l{i}.png", "right": f"r{i}.png"}
        | {"left_mask": f"lm{i}.png", "right_mask": f"rm{i}.png"}
        for i, p in enumerate(positions)
    ]
    render(tmp_path, config(size=(width, height)), jobs)
    for i, position in enumerate(positions):
        for side in ("left", "right"):
            mask = np.asarray(Image.open(tmp_path / f"{side[0]}m{i}.png"))
            found = centroid((mask if mask.ndim == 2 else mask[..., 0]) == 255)
            exact = rig.sphere_image_centre(position, side, 1.0)
            assert np.abs(found - exact).max() < 0.1, (side, position, found - exact)


def scene_draw(**changes):
    """The per-sequence draw that equals the default config's fixed ground, sun and sky."""
    fixed = {
        "ground_texture": "procedural:7", "ground_offset_x_m": 0.0, "ground_offset_y_m": 0.0,
        "ground_rotation_deg": 0.0, "ground_depth_m": 1000.0, "sun_elevation_deg": 55.0,
        "sun_azimuth_deg": 30.0, "sun_strength": 3.0, "sky_red": 0.45, "sky_green": 0.62,
        "sky_blue": 0.85,
    }  # fmt: skip
    return {**fixed, **changes}


def test_a_sequences_ground_slides_by_metres_and_its_sky_takes_the_drawn_colour(tmp_path):
    from stereo_lightning.studio.aerial_texture import METRES_PER_PIXEL, TILE_PX

    tile_m = TILE_PX * METRES_PER_PIXEL
    cfg = config("receiver", ground=True)
    cfg["scene"]["ground"]["per_sequence"] = {"offset_m": tile_m, "texture_seeds": [8]}
    draws = {
        "none": None,
        "fixed": scene_draw(),
        "one_tile": scene_draw(ground_offset_x_m=tile_m, ground_offset_y_m=-tile_m),
        "half_tile": scene_draw(ground_offset_x_m=tile_m / 2),
        "turned": scene_draw(ground_rotation_deg=90.0),
        "other_tile": scene_draw(ground_texture="procedural:8"),
        "red_sky": scene_draw(sky_red=0.9, sky_green=0.1, sky_blue=0.1),
    }
    jobs = []
    for name, draw in draws.items():
        job = {"position": [16.0, 0.0, 0.0], "left": f"{name}.png", "right": f"{name}-r.png"}
        jobs.append(job if draw is None else {**job, "scene_draw": draw})
    render(tmp_path, cfg, jobs, cache=str(SHARED_CACHE))
    image = {name: rgb(tmp_path / f"{name}.png") for name in draws}
    ground = slice(H - 8, H)
    assert np.array_equal(image["fixed"], image["none"]), "the fixed draw is the config's scene"
    # The tile repeats every tile_m metres: a whole tile later the ground is the same.
    assert np.abs(image["one_tile"][ground] - image["none"][ground]).max() <= 2
    for name in ("half_tile", "turned", "other_tile"):
        assert np.abs(image[name][ground] - image["none"][ground]).mean() > 5, name
    sky_pixel = image["red_sky"][0, 0]
    expected = np.array([0.9, 0.1, 0.1]) ** (1 / 2.2) * 255  # roughly, through the sRGB curve
    assert np.abs(sky_pixel - expected).max() < 25, sky_pixel
    assert np.array_equal(image["red_sky"][ground], image["none"][ground])


def test_the_drawn_sun_lights_cycles_renders_and_leaves_workbench_unchanged(tmp_path):
    """Workbench lights every scene with its camera-space studio light (docs/robustness.md)."""
    brightness = {}
    for engine in ("cycles", "workbench"):
        jobs = [{"position": [16.0, 0.0, 0.0], "left": f"{engine}-{s}.png",
                 "right": f"{engine}-{s}-r.png", "scene_draw": scene_draw(sun_strength=s)}
                for s in (0.5, 3.0)]  # fmt: skip
        render(tmp_path, config("receiver", ground=True, engine=engine), jobs, SHARED_CACHE)
        brightness[engine] = [
            rgb(tmp_path / f"{engine}-{s}.png")[H - 8 :].mean() for s in (0.5, 3.0)
        ]
    dim, bright = brightness["cycles"]
    assert bright > dim + 10, brightness
    assert brightness["workbench"][0] == brightness["workbench"][1], brightness


def test_each_receiver_family_renders_where_its_own_vertices_project(tmp_path):
    """A config that mixes families builds each once and shows the one a pair asks for."""
    from stereo_lightning.studio.receivers import family

    position, rotation = np.array([22.0, 0.5, -0.5]), (3.0, -2.0, 4.0)
    rig = StereoRig(128, 72, 90.0, 2.0)
    cfg = config("receiver", size=(128, 72))
    cfg["scene"]["receiver"] = {"families": ["fighter", "transport", "a10"]}
    jobs = [
        {"position": list(position), "rotation_deg": list(rotation), "receiver_family": name,
         "left": f"{name}.png", "right": f"{name}-r.png", "left_mask": f"{name}-m.png"}
        for name in ("fighter", "transport")
    ]  # fmt: skip
    render(tmp_path, cfg, jobs)
    extents = {}
    for name in ("fighter", "transport"):
        vertices = np.concatenate([part.mesh()[0] for part in family(name).parts])
        pixels, _ = rig.project(vertices @ aircraft.rotation_matrix(rotation).T + position, "left")
        expected = np.array(
            [pixels[:, 0].min(), pixels[:, 0].max(), pixels[:, 1].min(), pixels[:, 1].max()]
        )
        rows, cols = np.nonzero(np.asarray(Image.open(tmp_path / f"{name}-m.png")) == 255)
        found = np.array([cols.min(), cols.max() + 1, rows.min(), rows.max() + 1], dtype=float)
        assert np.abs(found - expected).max() < 1.6, (name, found, expected)
        extents[name] = found[1] - found[0]
    # 25 m of transport span against 10 m of fighter: one body at a time in the image.
    assert extents["transport"] > 2 * extents["fighter"], extents


def test_the_specular_highlight_can_be_turned_off_and_moves_no_pixel_of_the_receiver(tmp_path):
    """render.workbench_specular: false changes the receiver's shading, not where it is."""
    images = {}
    for specular in (True, False):
        cfg = config("receiver")
        cfg["render"]["workbench_specular"] = specular
        jobs = [
            {"position": [14.0, 1.0, 0.5], "left": f"{specular}.png", "right": f"{specular}-r.png"}
        ]
        render(tmp_path, cfg, jobs, SHARED_CACHE)
        images[specular] = rgb(tmp_path / f"{specular}.png")
    sky = images[True][0, 0]
    body = [np.abs(image - sky).sum(axis=2) > 30 for image in images.values()]
    assert body[0].sum() > 50 and np.array_equal(body[0], body[1])
    assert np.abs(images[True] - images[False])[body[0]].max() > 10
    assert np.array_equal(images[True][~body[0]], images[False][~body[0]])
