"""The view rasters' query rows are exact: the same bits on every machine.

Mitsuba's float32 hit arithmetic follows the host's instruction set, so `render_view` takes from it only which
triangles a pixel's ray may hit and computes the rows in float64 from the scene's own triangles
(`gi_bench.render.views.exact_primary_hits`). A CPU cannot be switched inside a test, so these tests check what
makes the rows machine-independent:

- (a) the rows equal an independent float64 brute force (plane intersection and edge functions over every
  triangle of the scene, no Mitsuba), rounded to float32, bit for bit, apart from pixels whose ray passes within
  a hair of a triangle edge;
- (b) reruns, and a Mitsuba scene in another frame (centred: every float32 operation of Mitsuba differs), give the
  same bits, while Mitsuba's own hit positions do differ between the frames; a machine whose Mitsuba picks the
  other triangle of an edge the ray grazes gives the same rows;
- (c) every position lies on its triangle in float64.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.scenes import box_room

from gi_bench.generators import generate_scene, scene_rng
from gi_bench.render import views as views_module
from gi_bench.render.mitsuba_scene import light_mesh, to_mitsuba
from gi_bench.render.views import (
    PIXEL_QUERY,
    exact_primary_hits,
    pixel_directions,
    place_cameras,
    render_view,
)
from gi_bench.scene import Camera

W, H = 32, 24
EDGE_MARGIN = 1e-6  # barycentric: pixels whose ray passes this close to any triangle edge are not compared


@pytest.fixture(scope="module")
def patterned():
    """Tiny scene 0 (a patterned wall of 11,636 faces in three colours), its camera, and its Mitsuba scene."""
    scene = generate_scene("tiny", 0, 0)
    cam = place_cameras(scene, 1, scene_rng("tiny", 0, 0, "cameras"))[0]
    return scene, cam, to_mitsuba(scene)


def _all_triangles(scene):
    """Every triangle Mitsuba is given: (v0, v1, v2 [T, 3] float64, albedo [T, 3] float32, is_light [T])."""
    v0, v1, v2, albedo, light = [], [], [], [], []
    for mesh in scene.meshes:
        v = mesh.vertices.astype(np.float64)
        f = mesh.faces
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        keep = np.linalg.norm(np.cross(b - a, c - a), axis=1) >= 2e-12  # the converter drops degenerate faces
        alb = np.clip(np.asarray(mesh.albedo_per_face(scene.materials[mesh.material]), np.float32), 0, 1)
        v0.append(a[keep]), v1.append(b[keep]), v2.append(c[keep]), albedo.append(alb[keep])
        light.append(np.zeros(int(keep.sum()), bool))
    for lt in scene.lights:
        if lt.kind == "distant":
            continue
        v, f = light_mesh(lt)
        v0.append(v[f[:, 0]]), v1.append(v[f[:, 1]]), v2.append(v[f[:, 2]])
        albedo.append(np.zeros((len(f), 3), np.float32)), light.append(np.ones(len(f), bool))
    return (*(np.concatenate(x) for x in (v0, v1, v2, albedo)), np.concatenate(light))


def brute_force(scene, origin, dirs, chunk: int = 48):
    """Nearest hit of every ray over every triangle, in float64, by a method of its own (plane intersection,
    edge functions). Returns (hit, p [N, 3], n [N, 3], albedo [N, 3], is_light, fragile): `fragile` marks rays
    that pass within EDGE_MARGIN (barycentric) of an edge of any triangle in front of or at the hit."""
    v0, v1, v2, albedo, light = _all_triangles(scene)
    nrm = np.cross(v1 - v0, v2 - v0)
    nn = np.einsum("ij,ij->i", nrm, nrm)
    n_out = len(dirs)
    hit = np.zeros(n_out, bool)
    fragile = np.zeros(n_out, bool)
    index = np.full(n_out, -1)
    t_hit = np.full(n_out, np.inf)
    for s in range(0, n_out, chunk):
        d = dirs[s:s + chunk]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = np.einsum("tj,tj->t", v0 - origin, nrm)[None, :] / (d @ nrm.T)
            t = np.where(np.isfinite(t), t, -1.0)  # parallel to the plane: no hit
            p = origin + t[..., None] * d[:, None, :]  # [R, T, 3]
            w2 = np.einsum("rtj,tj->rt", np.cross(v1 - v0, p - v0), nrm) / nn
            w0 = np.einsum("rtj,tj->rt", np.cross(v2 - v1, p - v1), nrm) / nn
            w1 = 1.0 - w0 - w2
        front = t > 0
        low = np.minimum(np.minimum(w0, w1), w2)
        inside = front & (low >= 0)
        tt = np.where(inside, t, np.inf)
        k = np.argmin(tt, axis=1)
        rows = np.arange(len(d))
        t_hit[s:s + chunk] = tt[rows, k]
        hit[s:s + chunk] = np.isfinite(tt[rows, k])
        index[s:s + chunk] = np.where(hit[s:s + chunk], k, -1)
        near_edge = front & (np.abs(low) < EDGE_MARGIN) & (t <= tt[rows, k][:, None] * (1 + 1e-6))
        fragile[s:s + chunk] = near_edge.any(axis=1)
    k = np.maximum(index, 0)
    p = origin + np.where(hit, t_hit, 0.0)[:, None] * dirs
    # on the plane, a point's coordinates carry float64 noise (1e-17 at z = 0): take it from its barycentrics
    w2 = np.einsum("ij,ij->i", np.cross(v1[k] - v0[k], p - v0[k]), nrm[k]) / nn[k]
    w1 = np.einsum("ij,ij->i", np.cross(v0[k] - v2[k], p - v2[k]), nrm[k]) / nn[k]
    p = v0[k] + w1[:, None] * (v1[k] - v0[k]) + w2[:, None] * (v2[k] - v0[k])
    n = nrm[k] / np.sqrt(nn[k])[:, None]
    return hit, p, n, albedo[k], light[k] & hit, fragile


def _f32(a):
    return np.asarray(a).astype(np.float32)


def test_rows_equal_an_independent_float64_brute_force(patterned):
    scene, cam, converted = patterned
    hits, dirs = exact_primary_hits(converted, cam, W, H)
    np.testing.assert_array_equal(dirs, pixel_directions(cam, W, H))
    hit, p, n, albedo, is_light, fragile = brute_force(scene, np.asarray(cam.position, np.float64), dirs)
    assert fragile.sum() <= 0.01 * W * H, f"{fragile.sum()} pixels near an edge"
    ok = ~fragile
    assert hit[ok].sum() > 0.9 * ok.sum()
    np.testing.assert_array_equal(hits.valid[ok], hit[ok])
    both = ok & hit
    for name, mine, theirs in (("position", hits.p, p), ("normal", hits.n, n), ("albedo", hits.albedo, albedo)):
        same = (_f32(mine[both]) == _f32(theirs[both])).all(axis=1)
        assert same.all(), f"{name}: {(~same).sum()} of {both.sum()} pixels differ from the brute force"

    # the rows render_view writes are those values, at the query pixels; the patterned wall is in view
    r = render_view(converted, cam, W, H, view_id="exact", target_rel_error=0.5, min_spp=4, max_spp=8, pt_spp=0,
                    scene=scene)
    flat = r.py.astype(np.int64) * W + r.px
    assert len(flat) > 0.8 * W * H and (r.pixel_class.ravel()[flat] == PIXEL_QUERY).all()
    assert not is_light[flat].any()
    keep = ok[flat]
    want = np.concatenate([_f32(p[flat]), _f32(n[flat]), _f32(albedo[flat])], axis=1)
    np.testing.assert_array_equal(r.queries[keep], want[keep])
    assert len(np.unique(r.queries[:, 6:9], axis=0)) >= 3  # several albedos, the pattern's among them


def _mitsuba_positions(converted, cam):
    dirs = pixel_directions(cam, W, H)
    return views_module._primary_hits(converted, np.asarray(cam.position, np.float64), dirs)


def test_rows_are_the_same_bits_on_a_rerun_and_in_another_mitsuba_frame(patterned):
    scene, cam, converted = patterned
    centred = to_mitsuba(scene, centre=True)
    assert np.abs(centred.origin).max() >= 1.0  # Mitsuba works in another frame: other float32 arithmetic
    a, _ = exact_primary_hits(converted, cam, W, H)
    b, _ = exact_primary_hits(converted, cam, W, H)
    c, _ = exact_primary_hits(centred, cam, W, H)
    for other in (b, c):
        np.testing.assert_array_equal(a.valid, other.valid)
        np.testing.assert_array_equal(a.group, other.group)
        for name in ("p", "n", "albedo", "t", "emission"):
            assert getattr(a, name).tobytes() == getattr(other, name).tobytes(), name
    # ... which Mitsuba's own hits are not: the test would see the machine dependence
    world, local = _mitsuba_positions(converted, cam), _mitsuba_positions(centred, cam)
    assert (world.valid == local.valid).all()
    assert (_f32(world.p) != _f32(local.p)).any(axis=1).sum() > 0.05 * W * H

    first = render_view(converted, cam, W, H, view_id="v", target_rel_error=0.5, min_spp=4, max_spp=8, pt_spp=0)
    again = render_view(centred, cam, W, H, view_id="v", target_rel_error=0.5, min_spp=4, max_spp=8, pt_spp=0)
    assert first.queries.tobytes() == again.queries.tobytes()
    assert first.px.tobytes() == again.px.tobytes() and first.py.tobytes() == again.py.tobytes()


def test_a_machine_that_picks_the_other_triangle_of_an_edge_gives_the_same_rows(monkeypatch):
    """Where the neighbour rays see another triangle than the centre ray (the ray grazes an edge), make Mitsuba
    report that other triangle for the centre ray, as another machine's float32 arithmetic may: same rows."""
    scene = box_room()
    converted = to_mitsuba(scene)
    cam = Camera("test", position=(0.5, 0.4, 1.6), target=(3.2, 2.4, 1.55), fov_deg=62.0, room=0)
    w, h = 256, 192
    want, _ = exact_primary_hits(converted, cam, w, h)
    original = views_module._primary_hits
    swapped = []

    def other_machine(conv, origin, dirs, *clip):
        out = original(conv, origin, dirs, *clip)
        m = len(dirs) // (1 + views_module.HIT_NEIGHBOURS)
        group, prim = out.group.reshape(-1, m), out.prim.reshape(-1, m)
        for j in range(1, group.shape[0]):
            differ = (group[j] != group[0]) | (prim[j] != prim[0])
            take = np.flatnonzero(differ)
            swapped.append(len(take))
            for a in (out.group, out.prim, out.valid):
                a[:m][take] = a.reshape(-1, m)[j][take]
        return out

    monkeypatch.setattr(views_module, "_primary_hits", other_machine)
    got, _ = exact_primary_hits(converted, cam, w, h)
    assert sum(swapped) > 20  # edges the rays graze: the wall diagonals, the room's corners, the block
    for name in ("valid", "group", "prim", "p", "n", "albedo"):
        assert getattr(want, name).tobytes() == getattr(got, name).tobytes(), name


def test_positions_lie_on_their_triangle_in_float64(patterned):
    scene, cam, converted = patterned
    hits, dirs = exact_primary_hits(converted, cam, W, H)
    rows = np.flatnonzero(hits.valid)
    v0, v1, v2 = views_module._group_triangles(converted, hits.group[rows], hits.prim[rows])
    p = hits.p[rows]
    nrm = np.cross(v1 - v0, v2 - v0)
    unit = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    scale = np.abs(p).max()
    assert np.abs(np.einsum("ij,ij->i", p - v0, unit)).max() < 1e-14 * max(scale, 1.0)  # on the plane
    nn = np.einsum("ij,ij->i", nrm, nrm)
    w2 = np.einsum("ij,ij->i", np.cross(v1 - v0, p - v0), nrm) / nn
    w0 = np.einsum("ij,ij->i", np.cross(v2 - v1, p - v1), nrm) / nn
    w1 = 1.0 - w0 - w2
    assert min(w0.min(), w1.min(), w2.min()) >= -1e-9  # inside the triangle (up to the edge tolerance)
    np.testing.assert_allclose(hits.n[rows], unit, atol=1e-15)  # the winding rule's geometric normal
    np.testing.assert_allclose(np.linalg.norm(p - np.asarray(cam.position), axis=1), hits.t[rows], rtol=1e-14)
    # the float32 rows are within rounding of the plane
    p32 = _f32(p).astype(np.float64)
    assert np.abs(np.einsum("ij,ij->i", p32 - v0, unit)).max() < 2 * np.spacing(np.float32(scale))
