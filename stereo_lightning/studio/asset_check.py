"""Is a user's asset file what its name says? Checked from its bytes, before anything renders.

A ground image must be a whole image file of a format Blender reads (PNG, JPEG, TIFF,
OpenEXR, Radiance HDR, WebP, BMP, TGA); a receiver model must be a mesh file of a format the
scene imports (.blend, .glb, .gltf, .obj, .fbx) with geometry in it. The checks read headers
and (for text formats) the content, and a PNG's chunks and image data in full, with the
standard library only, so Blender's own Python runs them too; where Pillow is installed (the
project's environment) every other image is decoded in full as well. libjpeg conceals some
damage inside a JPEG's scan data (it decodes what it can): that is not caught. Every path a
model names (a glTF's buffer and image ``uri``s, an OBJ's ``mtllib`` and its textures) must
stay inside the model's folder (data: URIs are fine): a buffer ``../../../etc/passwd`` once
rendered that file's bytes as vertices. An FBX's or a .blend's own references are not read
here. A file that passes may still fail inside Blender (a .blend without a mesh object, say);
a file that fails would certainly have produced a wrong or failed render.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path
from urllib.parse import unquote

# A ground image larger than this is refused before Blender allocates it: 8192² RGBA float is
# already 1 GiB, and a header may claim 60000² with a few bytes behind it.
MAX_IMAGE_PIXELS = 8192 * 8192
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}  # colour type → samples per pixel

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
IMAGE_MAGIC = {
    ".png": (PNG_SIGNATURE,),
    ".jpg": (b"\xff\xd8\xff",),
    ".jpeg": (b"\xff\xd8\xff",),
    ".tif": (b"II*\x00", b"MM\x00*"),
    ".tiff": (b"II*\x00", b"MM\x00*"),
    ".exr": (b"\x76\x2f\x31\x01",),
    ".bmp": (b"BM",),
    ".hdr": (b"#?RADIANCE", b"#?RGBE"),
    ".webp": (b"RIFF",),
}
BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")  # plain, gzip, zstd
MODEL_TYPES = (".blend", ".glb", ".gltf", ".obj", ".fbx")


def check_image_file(path: Path) -> None:
    """Raise ValueError naming what is wrong with an image asset."""
    data = _read(path)
    suffix = path.suffix.lower()
    if suffix == ".tga":
        if len(data) < 18 or data[2] not in (1, 2, 3, 9, 10, 11):
            raise ValueError(f"{path} is not a TGA image")
        return
    magics = IMAGE_MAGIC.get(suffix)
    if magics is None:
        known = ", ".join(sorted({*IMAGE_MAGIC, ".tga"}))
        raise ValueError(f"{path}: unsupported image type {suffix!r} (use {known})")
    if not any(data.startswith(m) for m in magics):
        raise ValueError(
            f"{path} is not a {suffix[1:].upper()} image (its first bytes say otherwise)"
        )
    if suffix == ".webp" and data[8:12] != b"WEBP":
        raise ValueError(f"{path} is not a WEBP image (its first bytes say otherwise)")
    if suffix == ".png":
        check_png_data(path, data)
    _decode_with_pillow_if_there(path)
    if suffix in (".jpg", ".jpeg") and b"\xff\xd9" not in data[-64:]:
        raise ValueError(f"{path}: JPEG cut short (no end-of-image marker)")


def _decode_with_pillow_if_there(path: Path) -> None:
    """Decode the whole image where Pillow is installed (the project's environment; a bare
    Blender's Python lacks it and keeps the checks above): a JPEG or TIFF damaged inside, or a
    header promising more than MAX_IMAGE_PIXELS, is refused before Blender reads it."""
    try:
        from PIL import Image
    except ImportError:
        return
    if path.suffix.lower() in (".exr", ".hdr"):  # Pillow reads neither
        return
    try:
        with Image.open(path) as image:
            if image.width * image.height > MAX_IMAGE_PIXELS:
                raise ValueError(
                    f"{path}: {image.width}×{image.height} image is larger than "
                    f"{MAX_IMAGE_PIXELS:,} px"
                )
            image.load()
    except (OSError, SyntaxError, Image.DecompressionBombError) as error:
        raise ValueError(f"{path}: damaged image ({error})") from None


def check_png_data(path: Path, data: bytes) -> None:
    """A PNG's bytes whole: ended by IEND, every chunk's CRC right, a bounded size, and the
    image data inflated in full to exactly the bytes its header promises. Blender reads a
    damaged PNG as magenta and goes on; libpng (OpenCV's decoder) prints its own line first."""
    if not data.endswith(b"IEND\xaeB`\x82"):
        raise ValueError(f"{path}: PNG cut short (no IEND chunk)")
    position, header, compressed = 8, None, []
    while position < len(data):
        if position + 12 > len(data):
            raise ValueError(f"{path}: PNG cut short inside a chunk")
        (length,) = struct.unpack(">I", data[position : position + 4])
        kind = data[position + 4 : position + 8]
        body = data[position + 8 : position + 8 + length]
        stored = data[position + 8 + length : position + 12 + length]
        if len(body) != length or len(stored) != 4:
            raise ValueError(f"{path}: PNG cut short inside its {kind!r} chunk")
        if zlib.crc32(kind + body) != struct.unpack(">I", stored)[0]:
            raise ValueError(f"{path}: PNG damaged (bad checksum in its {kind.decode()} chunk)")
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            compressed.append(body)
        position += 12 + length
    if header is None or not compressed:
        raise ValueError(f"{path}: PNG without a header or image data")
    width, height, depth, colour, _, _, interlace = header
    if width * height > MAX_IMAGE_PIXELS:
        raise ValueError(f"{path}: {width}×{height} PNG is larger than {MAX_IMAGE_PIXELS:,} px")
    if colour not in _PNG_CHANNELS:
        raise ValueError(f"{path}: PNG of unknown colour type {colour}")
    row_bytes = (width * _PNG_CHANNELS[colour] * depth + 7) // 8
    expected = height * (1 + row_bytes)  # a filter byte per row
    if interlace:  # Adam7: seven sub-images, each row with its filter byte
        expected = sum(
            rows * (1 + (cols * _PNG_CHANNELS[colour] * depth + 7) // 8)
            for rows, cols in _adam7_passes(width, height)
            if rows and cols
        )
    inflater = zlib.decompressobj()
    try:
        inflated = inflater.decompress(b"".join(compressed), expected + 1)
    except zlib.error:
        raise ValueError(f"{path}: PNG damaged (its image data does not inflate)") from None
    if len(inflated) != expected or not inflater.eof:
        raise ValueError(f"{path}: PNG damaged (image data of the wrong size)")


def _adam7_passes(width: int, height: int) -> list[tuple[int, int]]:
    starts = ((0, 0, 8, 8), (0, 4, 8, 8), (4, 0, 8, 4), (0, 2, 4, 4), (2, 0, 4, 2), (0, 1, 2, 2))
    passes = [
        ((height - y0 + dy - 1) // dy, (width - x0 + dx - 1) // dx) for y0, x0, dy, dx in starts
    ]
    return [*passes, (height // 2, width)]


def check_model_file(path: Path) -> None:
    """Raise ValueError naming what is wrong with a receiver model."""
    data = _read(path)
    suffix = path.suffix.lower()
    if suffix not in MODEL_TYPES:
        raise ValueError(
            f"{path}: unsupported model type {suffix!r} (use {', '.join(MODEL_TYPES)})"
        )
    if suffix == ".blend" and not data.startswith(BLEND_MAGIC):
        raise ValueError(f"{path} is not a Blender file")
    if suffix == ".glb" and not data.startswith(b"glTF"):
        raise ValueError(f"{path} is not a binary glTF file")
    if suffix in (".gltf", ".glb"):
        document = _gltf_json(path, data)
        if not document.get("meshes"):
            raise ValueError(f"{path}: the glTF file holds no mesh")
        for kind in ("buffers", "images"):
            for index, entry in enumerate(document.get(kind) or []):
                uri = entry.get("uri") if isinstance(entry, dict) else None
                if uri is not None:
                    _check_inside(path, path.parent, unquote(str(uri)), f"{kind}[{index}].uri")
    if suffix == ".obj":
        lines = data.decode("utf-8", errors="replace").splitlines()
        _check_obj_references(path, lines)
        vertices = sum(line.startswith("v ") for line in lines)
        faces = sum(line.startswith("f ") for line in lines)
        if vertices < 3 or faces < 1:
            raise ValueError(
                f"{path}: an OBJ mesh needs vertices and faces "
                f"({vertices} 'v' and {faces} 'f' lines)"
            )
    if suffix == ".fbx" and not (
        data.startswith(b"Kaydara FBX Binary") or b"FBXHeaderExtension" in data[:4096]
    ):
        raise ValueError(f"{path} is not an FBX file")


def _gltf_json(path: Path, data: bytes) -> dict:
    """A .gltf's JSON, or a .glb's first chunk (12-byte header, then length, b"JSON", JSON)."""
    if path.suffix.lower() == ".glb":
        if len(data) < 20 or data[16:20] != b"JSON":
            raise ValueError(f"{path}: a binary glTF without its JSON chunk")
        (length,) = struct.unpack("<I", data[12:16])
        data = data[20 : 20 + length]
    try:
        document = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError(f"{path} is not a glTF (JSON) file") from None
    if not isinstance(document, dict):
        raise ValueError(f"{path} is not a glTF (JSON) file")
    return document


# An OBJ names its material libraries, and a material library its textures, by path: each
# is read by Blender's importer.
_MTL_FILE_KEYS = ("map_", "bump", "disp", "decal", "refl", "norm")


def _check_obj_references(path: Path, lines: list[str]) -> None:
    folder = path.parent
    for line in lines:
        keyword, _, rest = line.strip().partition(" ")
        if keyword != "mtllib":
            continue
        for name in rest.split():
            _check_inside(path, folder, name, "mtllib")
            library = folder / name
            if not library.is_file():
                continue  # Blender imports the mesh without its materials
            for entry in library.read_text(errors="replace").splitlines():
                key, _, value = entry.strip().partition(" ")
                if key.lower().startswith(_MTL_FILE_KEYS) and value.split():
                    # options (-s 1 1 1, -bm 0.5) come first; the file name is last
                    _check_inside(library, library.parent, value.split()[-1], key)


def _check_inside(asset: Path, folder: Path, reference: str, where: str) -> None:
    """A path inside a user's asset may name only a file beside it or below (or be a data:
    URI): one that leaves the asset's folder (``../../etc/passwd``, an absolute path, a URL,
    a symlink out) would render, or send, a file the config never named."""
    if reference.startswith("data:"):
        return
    if (
        "://" in reference
        or reference.startswith(("file:", "/", "\\"))
        or (len(reference) > 1 and reference[1] == ":")
    ):
        raise ValueError(f"{asset}: {where} {reference!r} is not a path beside the asset")
    root = Path(os.path.realpath(folder))
    if not Path(os.path.realpath(root / reference)).is_relative_to(root):
        raise ValueError(f"{asset}: {where} {reference!r} leaves the asset's folder")


def _read(path: Path) -> bytes:
    data = Path(path).read_bytes()
    if not data:
        raise ValueError(f"{path} is empty")
    return data
