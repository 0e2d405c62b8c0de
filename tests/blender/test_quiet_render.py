"""Blender's render chatter is dropped; everything else it prints still gets through."""

import os

from blender.scene.quiet import quiet_render


def test_saved_and_egl_lines_are_dropped_and_other_lines_kept(capfd, monkeypatch):
    monkeypatch.delenv("STEREO_LIGHTNING_BLENDER_VERBOSE", raising=False)
    with quiet_render():
        os.write(1, b"00:00.649  render           | Saved: '/x/.tmp-1-colour'\n")
        os.write(2, b"EGL Error (0x3009)\n")
        os.write(1, b"Saved: '/x/y.png'\n")
        os.write(2, b"Error: could not open /missing.blend\n")
    out, err = capfd.readouterr()
    assert "Saved" not in out + err and "EGL" not in out + err
    assert "could not open /missing.blend" in err
