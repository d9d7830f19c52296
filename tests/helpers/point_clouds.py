"""Point tensors for the model tests (no dataset, no Mitsuba): the box room as scene points [n, 12] (x, y, z,
normal, albedo, emission) and query points [m, 9] (x, y, z, normal, albedo), float32, and made-up smooth targets."""

from __future__ import annotations

import torch

SIZE = (4.0, 3.0, 2.5)  # the box room, metres: [0, 4] × [0, 3] × [0, 2.5]
LIGHT_CENTER = (2.0, 1.5, 2.5)  # the emissive patch is |x - 2| < 0.5, |y - 1.5| < 0.5 on the ceiling


def box_room_points(n: int, m: int, seed: int = 0, *, albedo: str = "smooth", light=20.0,
                    queries: str = "faces") -> tuple[torch.Tensor, torch.Tensor]:
    """(scene_points [n, 12], query_points [m, 9]) of a closed 4 × 3 × 2.5 m box with an emissive 1 × 1 m patch
    under the ceiling, drawn from one torch.Generator seeded with `seed`.

    Scene points lie on the six faces with inward normals. albedo: "smooth" (varies smoothly with position) or
    "random" (uniform in [0.2, 0.8], drawn per point). light: the patch's emission (a number, or one per channel).
    queries: "faces" (on the six faces, albedo varying smoothly with position) or "floor" (on the floor, facing up,
    random albedo in [0.2, 0.8])."""
    g = torch.Generator().manual_seed(seed)
    size = torch.tensor(SIZE)

    def on_faces(count: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        face = torch.randint(0, 6, (count,), generator=g)  # axis face // 2; side face % 2 (0: at 0, 1: at SIZE)
        axis, side = face // 2, (face % 2).float()
        p = torch.rand(count, 3, generator=g) * size
        rows = torch.arange(count)
        p[rows, axis] = side * size[axis]
        normal = torch.zeros(count, 3)
        normal[rows, axis] = 1.0 - 2.0 * side
        return p, normal, face

    p, nrm, face = on_faces(n)
    if albedo == "smooth":
        alb = 0.5 + 0.4 * torch.sin(p[:, [0, 1, 2]] * torch.tensor([1.3, 1.7, 2.1]))
    elif albedo == "random":
        alb = 0.2 + 0.6 * torch.rand(n, 3, generator=g)
    else:
        raise ValueError(f"albedo {albedo!r}: smooth or random")
    emission = torch.zeros(n, 3)
    on_light = (face == 5) & ((p[:, :2] - torch.tensor(LIGHT_CENTER[:2])).abs() < 0.5).all(dim=1)
    emission[on_light] = torch.as_tensor(light, dtype=torch.float32)
    scene = torch.cat([p, nrm, alb, emission], dim=1)
    if queries == "faces":
        qp, qn, _ = on_faces(m)
        q_albedo = 0.5 + 0.4 * torch.cos(qp * 1.1)
    elif queries == "floor":
        qp = torch.cat([torch.rand(m, 2, generator=g) * size[:2], torch.zeros(m, 1)], dim=1)
        qn = torch.zeros(m, 3)
        qn[:, 2] = 1.0
        q_albedo = 0.2 + 0.6 * torch.rand(m, 3, generator=g)
    else:
        raise ValueError(f"queries {queries!r}: faces or floor")
    return scene, torch.cat([qp, qn, q_albedo], dim=1)


def point_light_target(queries: torch.Tensor) -> torch.Tensor:
    """A smooth, positive made-up irradiance [m, 3] a tiny model can learn (not a rendering): the inverse-square,
    cosine-weighted field (about +Z, i.e. for floor queries) of a point at LIGHT_CENTER."""
    d = torch.tensor(LIGHT_CENTER) - queries[:, :3]
    r2 = (d * d).sum(dim=1)
    cos = d[:, 2] / r2.sqrt()
    return (20.0 * cos / r2)[:, None] * torch.tensor([1.0, 0.85, 0.7])


def smooth_target(query: torch.Tensor) -> torch.Tensor:
    """A made-up smooth irradiance [m, 3] (W·m⁻²): bright under the ceiling light, falling off with distance."""
    d2 = ((query[:, :3] - torch.tensor(LIGHT_CENTER)) ** 2).sum(1, keepdim=True)
    return 40.0 / (1.0 + 2.0 * d2) * torch.tensor([1.0, 0.9, 0.8]) + 0.5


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
