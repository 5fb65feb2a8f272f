"""Package discovery: two top-level folders install inside the ``sfmbench`` namespace.

`metrics/` and `baselines/` sit at the top of the repository but install as
`sfmbench.metrics` and `sfmbench.baselines`, never as generic top-level modules
(`import metrics` would collide with other distributions). Everything else is in
pyproject.toml.
"""
from setuptools import find_packages, setup

MAPPED = {"sfmbench.metrics": "metrics", "sfmbench.baselines": "baselines"}

packages = find_packages(include=["sfmbench", "sfmbench.*"])
for namespace, folder in MAPPED.items():
    packages.append(namespace)
    packages += [f"{namespace}.{sub}" for sub in find_packages(folder)]

setup(packages=packages, package_dir={"sfmbench": "sfmbench", **MAPPED})
