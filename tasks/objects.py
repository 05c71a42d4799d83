"""Object assets derived once per sequence and cached as artifacts (thin: the library computes)."""

from c2dex_flow.geometry import ConvexDecompositionConfig, ObjectModel, write_convex_parts
from c2dex_flow.io.hoi import read_hoi


def convex_parts(ctx):
    """CoACD convex parts of the perceived object mesh, for MuJoCo collision geometry."""
    track = read_hoi(ctx.input("perception"))
    model = ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
    cfg = ConvexDecompositionConfig(**ctx.params["objects.convex"])
    parts = model.convex_decomposition(cfg)
    write_convex_parts(parts, ctx.out.folder / "parts", "stl")
    volume = sum(p.volume for p in parts) / model.mesh.volume
    ctx.out.info.update({"parts": len(parts), "volume_ratio": volume})
