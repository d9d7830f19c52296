"""Small synthetic scenes for the RenderFormer tests: a closed box room with a ceiling light, and floor queries
whose target irradiance is the inverse-square, cosine-weighted field of a point at the light (a smooth, positive
field a tiny model can learn; not a rendering)."""

from __future__ import annotations

import torch


def box_room(n_points: int, n_queries: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """-> scene_points [n, 12], query_points [m, 9], target irradiance [m, 3] for a 4 × 3 × 2.5 m room."""
    g = torch.Generator().manual_seed(seed)
    size = torch.tensor([4.0, 3.0, 2.5])
    faces = []  # (axis, side) of the six walls, normals pointing into the room
    for axis in range(3):
        for side in (0.0, 1.0):
            faces.append((axis, side))
    face = torch.randint(0, 6, (n_points,), generator=g)
    pos = torch.rand(n_points, 3, generator=g) * size
    normal = torch.zeros(n_points, 3)
    for i, (axis, side) in enumerate(faces):
        sel = face == i
        pos[sel, axis] = side * size[axis]
        normal[sel, axis] = 1.0 - 2.0 * side
    albedo = 0.2 + 0.6 * torch.rand(n_points, 3, generator=g)
    emission = torch.zeros(n_points, 3)
    light_center = torch.tensor([2.0, 1.5, 2.5])
    on_light = (face == 5) & ((pos[:, :2] - light_center[:2]).abs() < 0.5).all(dim=1)
    emission[on_light] = torch.tensor([12.0, 10.0, 8.0])
    scene = torch.cat([pos, normal, albedo, emission], dim=1)

    q_pos = torch.cat([torch.rand(n_queries, 2, generator=g) * size[:2], torch.zeros(n_queries, 1)], dim=1)
    q_normal = torch.zeros(n_queries, 3)
    q_normal[:, 2] = 1.0
    q_albedo = 0.2 + 0.6 * torch.rand(n_queries, 3, generator=g)
    queries = torch.cat([q_pos, q_normal, q_albedo], dim=1)

    d = light_center - q_pos
    r2 = (d * d).sum(dim=1)
    cos = d[:, 2] / r2.sqrt()
    target = (20.0 * cos / r2)[:, None] * torch.tensor([1.0, 0.85, 0.7])
    return scene, queries, target


def random_inputs(n: int, m: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Unstructured but valid inputs: unit normals, albedo in [0, 1], sparse emission."""
    g = torch.Generator().manual_seed(seed)
    scene = torch.rand(n, 12, generator=g)
    scene[:, :3] = scene[:, :3] * 5.0 - 1.0
    scene[:, 3:6] = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)
    scene[:, 9:12] *= (torch.rand(n, 1, generator=g) < 0.1) * 20.0
    queries = torch.rand(m, 9, generator=g)
    queries[:, :3] = queries[:, :3] * 5.0 - 1.0
    queries[:, 3:6] = torch.nn.functional.normalize(torch.randn(m, 3, generator=g), dim=1)
    return scene, queries
