"""setuptools hook: the stubs are generated from ../../proto into the build
folder when the package is built (pyproject.toml has the metadata)."""
import os
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import generate_stubs  # noqa: E402


class BuildWithStubs(build_py):
    def run(self):
        super().run()
        generate_stubs.generate(self.build_lib, copy_sources=False)


setup(cmdclass={"build_py": BuildWithStubs})
