"""Test and example material: generated URDF arms and their meshes.

:mod:`tsmc_pin.testing.arms` writes the example arms shipped in ``urdf/examples/`` and builds
serial chains of any number of joints for tests and benchmarks.
"""
