import os

import matplotlib

matplotlib.use("agg")

# Tests compare numbers across code paths; the CPU-dependent bf16 default would make them differ
# between machine types. The default itself is tested with the flags patched (test_hardware).
os.environ.setdefault("STEREO_PRECISION", "fp32")
