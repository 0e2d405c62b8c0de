"""What the wheel carries besides the code (the project's metadata is in pyproject.toml).

The project's own files (configs/, blend_assets/, the dataset card's template) stay where a
checkout has them; a wheel carries them as data of stereo_lightning.resources.*, where
stereo_lightning/project_files.py finds them when the package runs outside a checkout.
pyproject.toml cannot map a folder outside the package into it, hence this file.
"""

from setuptools import find_packages, setup

# package in the wheel: (folder in the checkout, the files it carries)
RESOURCES = {
    "stereo_lightning.resources.configs": ("configs", ["**/*.yaml", "**/*.md"]),
    "stereo_lightning.resources.blend_assets": ("blend_assets", ["**/*"]),
    "stereo_lightning.resources.docs": ("docs", ["dataset-card-template.md"]),
}

setup(
    # blender: the scene code `stereo-lightning render` runs, importable as in a checkout.
    packages=[*find_packages(include=["stereo_lightning*", "blender*"]), *RESOURCES],
    package_dir={package: folder for package, (folder, _) in RESOURCES.items()},
    package_data={
        "stereo_lightning.estimator": ["shipped/*.npz"],
        **{package: files for package, (_, files) in RESOURCES.items()},
    },
    include_package_data=False,
)
