"""Build etp-rl-grpo from ../../src: only the modules listed in modules.txt go into the wheel."""

from __future__ import annotations

import re
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SRC = HERE.parent.parent / "src"
MODULES = [line.strip() for line in (HERE / "modules.txt").read_text().splitlines()
           if line.strip() and not line.startswith("#")]
PACKAGES = [m for m in MODULES if (SRC / m.replace(".", "/") / "__init__.py").is_file()]
VERSION = re.search(r'__version__ = "([^"]+)"', (SRC / "etp_rl" / "__init__.py").read_text()).group(1)


class BuildListedModules(build_py):
    """build_py that keeps only the listed modules of each package (no data files)."""

    def find_package_modules(self, package, package_dir):
        keep = []
        for pkg, module, path in super().find_package_modules(package, package_dir):
            name = pkg if module == "__init__" else f"{pkg}.{module}"
            if name in MODULES:
                keep.append((pkg, module, path))
        return keep


setup(
    version=VERSION,
    packages=PACKAGES,
    package_dir={pkg: str(Path("..", "..", "src", *pkg.split("."))) for pkg in PACKAGES},
    include_package_data=False,
    cmdclass={"build_py": BuildListedModules},
)
