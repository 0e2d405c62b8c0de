import os

import matplotlib

matplotlib.use("agg")

# Tests compare numbers across code paths; the CPU-dependent bf16 default would make them differ
# between machine types. The default itself is tested with the flags patched (test_hardware).
os.environ.setdefault("STEREO_PRECISION", "fp32")

SLOW_TEST_TIMEOUT_S = 1800  # `make test-slow`: whole pipelines, still bounded


def pytest_collection_modifyitems(config, items):
    import pytest

    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TEST_TIMEOUT_S))
