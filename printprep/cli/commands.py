"""Imports every command module so that each registers itself on the app."""

from printprep.cli import check, export, info, mesh, report, view  # noqa: F401
