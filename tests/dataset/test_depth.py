"""A depth pass: one EXR channel of metres, read back as float64."""

import numpy as np

from stereo_lightning.dataset.depth import read_depth


def test_a_depth_exr_reads_back_as_metres(tmp_path):
    import OpenEXR

    depth = np.linspace(2.0, 40.0, 9 * 16, dtype=np.float32).reshape(9, 16)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"Z": depth}).write(str(tmp_path / "left.exr"))
    found = read_depth(tmp_path / "left.exr")
    assert found.dtype == np.float64 and found.shape == (9, 16)
    np.testing.assert_allclose(found, depth)
