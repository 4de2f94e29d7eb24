"""Maps the top-level code folders onto the ``neuroplan`` namespace.

The repository keeps ``kernels/``, ``service/`` and ``clients/`` at the top level, but they must
install as ``neuroplan.kernels`` etc. setuptools' ``package-dir`` silently drops subpackages that
are not listed, so the list is computed here per folder instead of written by hand.
"""

from setuptools import find_packages, setup

FOLDERS = ("kernels", "service", "clients")

packages: list[str] = []
package_dir: dict[str, str] = {}
for folder in FOLDERS:
    packages.append(f"neuroplan.{folder}")
    package_dir[f"neuroplan.{folder}"] = folder
    for sub in find_packages(where=folder):
        name = f"neuroplan.{folder}.{sub}"
        packages.append(name)
        package_dir[name] = f"{folder}/{sub.replace('.', '/')}"

setup(
    packages=packages,
    package_dir=package_dir,
    package_data={"neuroplan.service.robot": ["models/*.urdf"]},
)
