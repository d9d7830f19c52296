"""Space-filling-curve codes against pure-Python references, and the Hilbert curve's locality."""

import pytest
import torch

from gi_bench.baselines.lte.serialization import DEPTH, encode

BITS = DEPTH


def morton_reference(x: int, y: int, z: int) -> int:
    """Explicit bit interleaving: level b (from the top) contributes x_b y_b z_b, x most significant."""
    code = 0
    for b in reversed(range(BITS)):
        for v in (x, y, z):
            code = (code << 1) | ((v >> b) & 1)
    return code


def hilbert_reference(x: int, y: int, z: int) -> int:
    """Skilling's AxestoTranspose (AIP Conf. Proc. 707, 2004) on Python ints, then explicit interleaving of
    the transposed index (axis 0 most significant at each level)."""
    X = [x, y, z]
    M = 1 << (BITS - 1)
    Q = M
    while Q > 1:
        P = Q - 1
        for i in range(3):
            if X[i] & Q:
                X[0] ^= P
            else:
                t = (X[0] ^ X[i]) & P
                X[0] ^= t
                X[i] ^= t
        Q >>= 1
    for i in range(1, 3):
        X[i] ^= X[i - 1]
    t = 0
    Q = M
    while Q > 1:
        if X[2] & Q:
            t ^= Q - 1
        Q >>= 1
    X = [v ^ t for v in X]
    return morton_reference(*X)


REFERENCES = {
    "z": lambda x, y, z: morton_reference(x, y, z),
    "z-trans": lambda x, y, z: morton_reference(y, x, z),
    "hilbert": lambda x, y, z: hilbert_reference(x, y, z),
    "hilbert-trans": lambda x, y, z: hilbert_reference(y, x, z),
}


@pytest.mark.parametrize("order", list(REFERENCES))
@pytest.mark.parametrize("high", [8, 1 << DEPTH])
def test_codes_match_pure_python_reference(order, high):
    g = torch.Generator().manual_seed(7)
    grid = torch.randint(0, high, (300, 3), generator=g)
    got = encode(grid, order).tolist()
    want = [REFERENCES[order](*row) for row in grid.tolist()]
    assert got == want


def test_morton_reference_is_what_we_think():
    assert morton_reference(1, 0, 0) == 4 and morton_reference(0, 1, 0) == 2 and morton_reference(0, 0, 1) == 1
    assert morton_reference(2, 0, 0) == 32


@pytest.mark.parametrize("order", ["hilbert", "hilbert-trans"])
@pytest.mark.parametrize("k", [1, 2, 4])
def test_hilbert_consecutive_codes_are_face_adjacent_on_a_full_cube(order, k):
    side = 1 << k
    axes = torch.arange(side)
    grid = torch.stack(torch.meshgrid(axes, axes, axes, indexing="ij"), -1).reshape(-1, 3)
    codes = encode(grid, order)
    # the 2^k corner cube is the start of the curve: codes are exactly 0 .. 8^k - 1
    assert sorted(codes.tolist()) == list(range(side ** 3))
    path = grid[torch.argsort(codes)]
    steps = (path[1:] - path[:-1]).abs().sum(1)
    assert bool((steps == 1).all())


def test_z_order_is_not_face_adjacent_so_the_locality_test_can_fail():
    axes = torch.arange(4)
    grid = torch.stack(torch.meshgrid(axes, axes, axes, indexing="ij"), -1).reshape(-1, 3)
    path = grid[torch.argsort(encode(grid, "z"))]
    assert int((path[1:] - path[:-1]).abs().sum(1).max()) > 1


@pytest.mark.parametrize("order", list(REFERENCES))
def test_code_prefix_identifies_the_octree_cell(order):
    """Pooling relies on it: code >> 3l is a one-to-one function of grid >> l."""
    g = torch.Generator().manual_seed(3)
    grid = torch.randint(0, 64, (2000, 3), generator=g)
    codes = encode(grid, order)
    for level in (1, 2, 3):
        cells = {}
        for cell, prefix in zip(map(tuple, (grid >> level).tolist()), (codes >> (3 * level)).tolist(), strict=True):
            assert cells.setdefault(cell, prefix) == prefix
        assert len(set(cells.values())) == len(cells)


def test_bad_grids_are_rejected():
    with pytest.raises(ValueError, match="int64"):
        encode(torch.zeros(4, 3), "z")
    with pytest.raises(ValueError, match="grid_size"):
        encode(torch.tensor([[0, 0, 1 << DEPTH]]), "z")
    with pytest.raises(ValueError, match="unknown serialization order"):
        encode(torch.zeros(4, 3, dtype=torch.long), "peano")
