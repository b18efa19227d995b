"""Description files: read, checked and loaded into Pinocchio's own model.

A description (a URDF, a xacro file or an MJCF file) is untrusted input: the file, and every
file it or its meshes name. This package is the only code that opens them:

* :mod:`.reading` is the front door: it tells the formats apart by content;
* :mod:`.xml` reads a regular, size-capped, UTF-8 file and parses it with a hardened XML
  parser (no DTD, no entities, no network, a tag limit);
* :mod:`.xacro_files` expands xacro in-process with its file access, package lookup,
  environment and expression evaluator replaced; :mod:`.mjcf` hands MuJoCo an MJCF file with
  every file it names checked and in memory, and writes Pinocchio's model from MuJoCo's;
* :mod:`.mimic` resolves mimic joints (chains, locks, what Pinocchio can build);
* :mod:`.checks` refuses content the toolkit does not support (the tree, the joint types,
  every number) with a message naming what is wrong;
* :mod:`.folders` decides where a file the description names may be read from (the user's
  folders, the ROS package paths, the description's own tree; lexical containment);
* :mod:`.visuals` and :mod:`.mesh_files` report the mesh and texture files, and check every
  visual mesh and the files it names before the viewer (or any native loader) sees them;
* :mod:`.loading` builds :class:`pinocchio.Model` from the checked text
  (:func:`load_description`), and reads it with yourdfpy for the cross-checks;
* :mod:`.resources` holds the shipped descriptions (:data:`PAPER_URDF`).

It returns Pinocchio's objects and knows nothing of the toolkit's models:
:meth:`tsmc_pin.PinocchioModel.from_file` is built on :func:`load_description`.
"""

from .checks import MAX_DOF, MAX_LINKS, SUPPORTED_JOINT_TYPES, check_urdf_tree
from .folders import Located, MeshFolders, lexical_path, locate_mesh, resolve_mesh_path
from .loading import (
    LoadedDescription,
    check_urdf_file,
    description_problems,
    load_description,
    load_yourdfpy,
)
from .reading import read_description, read_urdf
from .resources import PAPER_URDF, urdf_dir
from .visuals import MeshReference, mesh_references, missing_meshes, visual_files
from .xml import MAX_URDF_BYTES, MAX_XML_TAGS, canonical_text, parse_urdf_xml, read_urdf_text

__all__ = [
    "MAX_DOF",
    "MAX_LINKS",
    "MAX_URDF_BYTES",
    "MAX_XML_TAGS",
    "PAPER_URDF",
    "SUPPORTED_JOINT_TYPES",
    "LoadedDescription",
    "Located",
    "MeshFolders",
    "MeshReference",
    "canonical_text",
    "check_urdf_file",
    "check_urdf_tree",
    "description_problems",
    "lexical_path",
    "load_description",
    "load_yourdfpy",
    "locate_mesh",
    "mesh_references",
    "missing_meshes",
    "parse_urdf_xml",
    "read_description",
    "read_urdf",
    "read_urdf_text",
    "resolve_mesh_path",
    "urdf_dir",
    "visual_files",
]
