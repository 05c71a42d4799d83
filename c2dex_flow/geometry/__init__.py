"""Geometry: object models (mesh repair, differentiable SDF, surface samples, convex parts).

Exports are plain imports (not lazy) so that the engine's static code fingerprints can follow
``from c2dex_flow.geometry import ObjectModel`` into the defining module.
"""

from c2dex_flow.geometry.convex import (
    ConvexDecompositionConfig,
    convex_decomposition,
    read_convex_parts,
    write_convex_parts,
)
from c2dex_flow.geometry.mesh_distance import signed_closest_points
from c2dex_flow.geometry.mesh_io import load_mesh_file, mesh_digest
from c2dex_flow.geometry.mesh_repair import RepairConfig, RepairReport, repair_mesh
from c2dex_flow.geometry.object_model import ObjectModel
from c2dex_flow.geometry.sampling import SurfaceSamples, sample_surface
from c2dex_flow.geometry.sdf import SDFGrid, SDFGridConfig

__all__ = [
    "ConvexDecompositionConfig",
    "ObjectModel",
    "RepairConfig",
    "RepairReport",
    "SDFGrid",
    "SDFGridConfig",
    "SurfaceSamples",
    "convex_decomposition",
    "load_mesh_file",
    "mesh_digest",
    "read_convex_parts",
    "repair_mesh",
    "sample_surface",
    "signed_closest_points",
    "write_convex_parts",
]
