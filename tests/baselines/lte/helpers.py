"""Small synthetic scenes for the LTE tests: a box room with a bright ceiling patch."""

from __future__ import annotations

import torch


def box_room(n: int, m: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(scene_points [n, 12], query_points [m, 9]) float32 on the faces of a 4 x 3 x 2.5 m box, with an emissive
    patch under the ceiling; albedo varies smoothly with position."""
    g = torch.Generator().manual_seed(seed)
    size = torch.tensor([4.0, 3.0, 2.5])

    def on_faces(count: int) -> tuple[torch.Tensor, torch.Tensor]:
        face = torch.randint(0, 6, (count,), generator=g)
        axis, side = face // 2, (face % 2).float()
        p = torch.rand(count, 3, generator=g) * size
        rows = torch.arange(count)
        p[rows, axis] = side * size[axis]
        normal = torch.zeros(count, 3)
        normal[rows, axis] = 1.0 - 2.0 * side
        return p, normal

    p, nrm = on_faces(n)
    albedo = 0.5 + 0.4 * torch.sin(p[:, [0, 1, 2]] * torch.tensor([1.3, 1.7, 2.1]))
    emission = torch.zeros(n, 3)
    light = (p[:, 2] == size[2]) & ((p[:, :2] - torch.tensor([2.0, 1.5])).abs() < 0.5).all(1)
    emission[light] = 20.0
    scene = torch.cat([p, nrm, albedo, emission], 1)
    qp, qn = on_faces(m)
    query = torch.cat([qp, qn, 0.5 + 0.4 * torch.cos(qp * 1.1)], 1)
    return scene, query


def smooth_target(query: torch.Tensor) -> torch.Tensor:
    """A made-up smooth irradiance [m, 3] (W·m⁻²): bright under the ceiling light, falling off with distance."""
    d2 = ((query[:, :3] - torch.tensor([2.0, 1.5, 2.5])) ** 2).sum(1, keepdim=True)
    return 40.0 / (1.0 + 2.0 * d2) * torch.tensor([1.0, 0.9, 0.8]) + 0.5
