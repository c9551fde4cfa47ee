"""File formats: point clouds in, meshes in and out, every write atomic."""

from printprep.io.atomic import atomic_output, check_output_path, output_folder
from printprep.io.clouds import CLOUD_EXTENSIONS, Cloud, read_cloud
from printprep.io.inputs import INPUT_EXTENSIONS, check_complete, file_sha256, read_input
from printprep.io.meshes import MESH_EXTENSIONS, WRITE_EXTENSIONS, WRITE_FORMATS, read_mesh, write_mesh

__all__ = [
    "CLOUD_EXTENSIONS",
    "INPUT_EXTENSIONS",
    "MESH_EXTENSIONS",
    "WRITE_EXTENSIONS",
    "WRITE_FORMATS",
    "Cloud",
    "atomic_output",
    "check_complete",
    "check_output_path",
    "file_sha256",
    "output_folder",
    "read_cloud",
    "read_input",
    "read_mesh",
    "write_mesh",
]
