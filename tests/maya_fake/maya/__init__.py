"""Fake `maya` package for tests (see tests/maya_fake/scene.py)."""
