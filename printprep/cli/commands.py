"""Imports every command module so that each registers itself on the app."""

from printprep.cli import info  # noqa: F401
