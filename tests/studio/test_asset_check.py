"""User assets are checked from their bytes before a render writes anything."""

import pytest

from stereo_lightning.studio.aerial_texture import aerial_image, write_png
from stereo_lightning.studio.asset_check import check_image_file, check_model_file

CUBE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n"


def test_real_images_and_meshes_pass(tmp_path):
    png = tmp_path / "ground.png"
    write_png(png, aerial_image(1, size_px=64, metres_per_pixel=10.0))
    check_image_file(png)
    obj = tmp_path / "cube.obj"
    obj.write_text(CUBE_OBJ)
    check_model_file(obj)
    blend = tmp_path / "plane.blend"
    blend.write_bytes(b"BLENDER-v300" + bytes(64))
    check_model_file(blend)


BAD_GROUND_IMAGES = [
    ("text.png", b"this is not an image\n", "is not a PNG image"),
    ("empty.png", b"", "is empty"),
    ("cut.png", b"\x89PNG\r\n\x1a\n" + bytes(40), "cut short"),
    ("photo.jpg", b"GIF89a", "is not a JPG image"),
    ("ground.gif", b"GIF89a", "unsupported image type"),
    ("fake.webp", b"RIFF\x00\x00\x00\x00WAVE", "is not a WEBP image"),
]
BAD_RECEIVER_MODELS = [
    ("notes.obj", b"hello world\n", "needs vertices and faces"),
    ("empty.obj", b"", "is empty"),
    ("random.blend", bytes(range(256)), "is not a Blender file"),
    ("random.fbx", bytes(range(256)), "is not an FBX file"),
    ("random.glb", b"\x00" * 20, "is not a binary glTF"),
    ("nomesh.gltf", b'{"asset": {"version": "2.0"}}', "holds no mesh"),
    ("model.stl", b"solid x", "unsupported model type"),
]


@pytest.mark.parametrize(
    ("check", "name", "content", "match"),
    [(check_image_file, *case) for case in BAD_GROUND_IMAGES]
    + [(check_model_file, *case) for case in BAD_RECEIVER_MODELS],
)
def test_bad_ground_images_and_receiver_models_are_named(tmp_path, check, name, content, match):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(ValueError, match=match):
        check(path)


def _chunk(kind: bytes, body: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png(width: int, height: int, pixels: bytes, damage_idat: bool = False) -> bytes:
    import struct
    import zlib

    header = _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    idat = _chunk(b"IDAT", zlib.compress(pixels))
    if damage_idat:
        idat = idat[:-5] + bytes([idat[-5] ^ 0xFF]) + idat[-4:]  # the CRC no longer matches
    return b"\x89PNG\r\n\x1a\n" + header + idat + _chunk(b"IEND", b"")


def test_a_png_is_decoded_in_full_before_blender_sees_it(tmp_path):
    path = tmp_path / "ground.png"
    rows = b"".join(b"\x00" + bytes(3 * 4) for _ in range(3))  # 4×3 RGB, filter 0
    path.write_bytes(_png(4, 3, rows))
    check_image_file(path)  # whole: passes
    cases = {
        "bad checksum in its IDAT chunk": _png(4, 3, rows, damage_idat=True),
        "larger than": _png(60000, 60000, rows),  # a header promising 3.6 G pixels
        "wrong size": _png(4, 4, rows),  # fewer rows than the header says
    }
    for match, content in cases.items():
        path.write_bytes(content)
        with pytest.raises(ValueError, match=match):
            check_image_file(path)


def test_a_tiff_cut_short_is_decoded_and_refused(tmp_path):
    import numpy as np
    from PIL import Image

    path = tmp_path / "ground.tif"
    pixels = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype="uint8")
    Image.fromarray(pixels).save(path)
    check_image_file(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # its magic and header are intact
    with pytest.raises(ValueError, match="damaged image"):
        check_image_file(path)


def _gltf(uri: str, image_uri: str | None = None) -> dict:
    document = {
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"uri": uri, "byteLength": 36}],
    }
    if image_uri is not None:
        document["images"] = [{"uri": image_uri}]
    return document


def _glb(document: dict) -> bytes:
    import json
    import struct

    body = json.dumps(document).encode()
    body += b" " * (-len(body) % 4)
    chunk = struct.pack("<I", len(body)) + b"JSON" + body
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunk)) + chunk


@pytest.mark.parametrize(
    "uri",
    ["../../../../../../etc/passwd", "%2E%2E/%2E%2E/etc/passwd", "/etc/passwd",
     "file:///etc/passwd", "https://example.com/b.bin", "sub/../../outside.bin", "link.bin"],
)  # fmt: skip
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_a_gltf_naming_a_file_outside_its_folder_is_refused(tmp_path, uri, suffix):
    import json

    folder = tmp_path / "asset"
    folder.mkdir()
    (folder / "link.bin").symlink_to("/etc/passwd")  # a symlink out is as far out
    for document in (_gltf(uri), _gltf("mesh.bin", image_uri=uri)):
        path = folder / f"receiver{suffix}"
        path.write_bytes(_glb(document) if suffix == ".glb" else json.dumps(document).encode())
        with pytest.raises(ValueError, match=r"\.uri .*(leaves the asset's folder|not a path)"):
            check_model_file(path)


def test_a_gltf_with_its_files_beside_it_or_inline_passes(tmp_path):
    import json

    (tmp_path / "textures").mkdir()
    path = tmp_path / "receiver.gltf"
    document = _gltf("mesh%20data.bin", image_uri="textures/skin.png")
    document["buffers"].append({"uri": "data:application/octet-stream;base64,AAAA"})
    path.write_text(json.dumps(document))
    check_model_file(path)
    (tmp_path / "receiver.glb").write_bytes(_glb(_gltf("data:application/gltf-buffer;base64,")))
    check_model_file(tmp_path / "receiver.glb")


def test_an_obj_whose_material_names_a_file_outside_is_refused(tmp_path):
    mesh = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    path = tmp_path / "receiver.obj"
    path.write_text("mtllib ../../etc/passwd\n" + mesh)
    with pytest.raises(ValueError, match=r"mtllib .* leaves the asset's folder"):
        check_model_file(path)
    (tmp_path / "skin.mtl").write_text("newmtl skin\nmap_Kd -s 1 1 1 ../../../etc/passwd\n")
    path.write_text("mtllib skin.mtl\n" + mesh)
    with pytest.raises(ValueError, match=r"map_Kd .* leaves the asset's folder"):
        check_model_file(path)
    (tmp_path / "skin.mtl").write_text("newmtl skin\nmap_Kd -s 1 1 1 skin.png\n")
    check_model_file(path)  # the corrected material passes
