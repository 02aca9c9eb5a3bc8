"""Build hook only (metadata lives in pyproject.toml): a wheel carries the repository's airports/ and cameras/ as
package data under towerkit/_embedded/, copied from the one source of truth at the top of the repository, so a
non-editable install has the shipped airports (towerkit.descriptors.discovery). Editable installs read the
checkout directly and copy nothing."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DESCRIPTOR_TREES = (("airports", "*.yaml"), ("cameras", "*/*.yaml"))


class BuildWithDescriptors(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        here = Path(__file__).resolve().parent
        for tree, pattern in DESCRIPTOR_TREES:
            for source in sorted((here / tree).glob(pattern)):
                target = Path(self.build_lib) / "towerkit" / "_embedded" / source.relative_to(here)
                self.mkpath(str(target.parent))
                self.copy_file(str(source), str(target))


setup(cmdclass={"build_py": BuildWithDescriptors})
