"""Shared pytest setup for all tiers.

Each tier runs in its own Python (``scripts/run_tests.sh``): ``tests/core`` in the core venv
(numpy only), ``tests/bpy`` in a bpy venv (its conftest enables the extension), and
``tests/blender`` drives a real Blender through subprocess. This file must never import bpy:
``tests/bpy/conftest.py`` has to set ``BLENDER_USER_RESOURCES`` first.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
