"""Weights shipped with sfmbench: ``<name>.pt`` checkpoints and their ``<name>.json`` manifests,
found and matched to table rows by :mod:`sfmbench.runner.shipped` (package data only)."""
