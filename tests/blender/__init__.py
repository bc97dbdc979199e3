"""Blender client tests (real bpy); see conftest.py."""
