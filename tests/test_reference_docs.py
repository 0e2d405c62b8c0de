"""docs/reference/cli.md and render-config.md: what scripts/reference_docs.py writes from the
code, so that a new option or config key cannot go undocumented."""

from tests.helpers import REPO, load_script

reference_docs = load_script("scripts/reference_docs.py")


def test_the_committed_reference_pages_are_what_the_code_generates():
    for path, text in reference_docs.pages().items():
        assert path.read_text() == text, f"{path.relative_to(REPO)} is stale: run make docs"


def test_every_render_config_key_is_documented_with_its_default():
    from stereo_lightning.studio.config import StudioConfig

    keys = [row[0] for row in reference_docs.config_rows(StudioConfig)]
    assert {"name", "camera.hfov_deg", "scene.ground.per_sequence.offset_m"} <= set(keys)
    assert len(keys) == len(set(keys))
    page = reference_docs.render_config_page()
    assert "| `camera.hfov_deg` | `float` | `90.0` | in (0, 180) |" in page
    assert '`render.workbench_aa` | `str` | `"OFF"` | one of OFF, FXAA' in page


def test_the_cli_page_has_every_job_and_no_lightning_help_dump():
    from stereo_lightning import console

    page = reference_docs.cli_page()
    for job in console.JOBS:
        assert f"\n## {job}\n" in page
    assert "usage: stereo-lightning classical" in page
    assert "--trainer.max_epochs" not in page
