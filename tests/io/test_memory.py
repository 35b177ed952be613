"""What a run keeps in memory: one copy of the connectivity where the file's equals the
mesh's, the input's derived arrays let go during smoothing, the allocator's setting."""

from __future__ import annotations

import sys

import meshio
import numpy as np
import pytest
from conftest import paper_square

import odtmesh
from odtmesh.io import memory as _malloc
from odtmesh.io.extract import from_meshio
from odtmesh.smoothing import driver


def _square_file(tmp_path, reverse=False, name="in.vtu"):
    pts, cells = paper_square(1, per_side=6, interior=30)
    cells = np.asarray(cells, dtype=np.int64)
    if reverse:  # one cell stored clockwise
        cells = cells.copy()
        cells[0, :2] = cells[0, 1::-1]
    m = meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("line", np.array([[0, 1]])),
                                                      ("triangle", cells)])  # fmt: skip
    path = tmp_path / name
    meshio.write(path, m)
    return path, pts, cells


def test_a_read_mesh_shares_its_connectivity_with_its_source(tmp_path):
    path, _, cells = _square_file(tmp_path)
    mesh = odtmesh.read(path)
    block = mesh.source.meshio_mesh.cells[1]
    assert block.type == "triangle"
    assert np.shares_memory(block.data, mesh.cells)
    assert np.array_equal(block.data, cells)
    assert not block.data.flags.writeable and not mesh.cells.flags.writeable
    # the write puts the same cells back, the smoothed mesh's new points with them
    out = tmp_path / "out.vtu"
    result = odtmesh.smooth(mesh, sweeps=2, swap=False)
    odtmesh.write(result.mesh, out)
    back = meshio.read(out)
    assert [b.type for b in back.cells] == ["line", "triangle"]
    assert np.array_equal(back.cells[1].data, cells)
    assert np.array_equal(back.cells[0].data, [[0, 1]])


def test_a_ranks_piece_shares_its_connectivity_with_its_mesh(tmp_path):
    from odtmesh.parallel import smooth as parallel

    _, pts, cells = _square_file(tmp_path)
    piece = meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells.copy())])
    mesh, _ = parallel._prepare(piece, {"metric": "iso", "hessian_floor": 1e-8, "lp": None}, None)
    assert np.shares_memory(piece.cells[0].data, mesh.cells)
    assert np.array_equal(piece.cells[0].data, cells)
    # a caller's meshio mesh is never changed
    mine = meshio.Mesh(pts, [("triangle", cells)])
    assert not np.shares_memory(from_meshio(mine).cells, mine.cells[0].data)
    assert mine.cells[0].data is cells


def test_a_reversed_cell_keeps_the_sources_own_copy(tmp_path):
    path, _, cells = _square_file(tmp_path, reverse=True)
    mesh = odtmesh.read(path)
    block = mesh.source.meshio_mesh.cells[1]
    assert not np.shares_memory(block.data, mesh.cells)
    assert np.array_equal(block.data, cells)  # as stored
    assert not np.array_equal(mesh.cells[0], cells[0])  # the mesh's is reoriented
    out = tmp_path / "out.vtu"
    odtmesh.write(odtmesh.smooth(mesh, sweeps=1, swap=False).mesh, out)
    assert np.array_equal(meshio.read(out).cells[1].data[0], cells[0])  # written as stored


def test_a_callers_meshio_mesh_is_not_touched(tmp_path):
    pts, cells = paper_square(1, per_side=6, interior=30)
    cells = np.asarray(cells, dtype=np.int64)
    m = meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)])
    data = m.cells[0].data
    mesh = from_meshio(m)
    assert m.cells[0].data is data and data.flags.writeable
    assert not np.shares_memory(mesh.cells, data)


def test_labels_number_the_blocks_that_hold_cells(tmp_path):
    pts, cells = paper_square(1, per_side=6, interior=30)
    cells = np.asarray(cells, dtype=np.int64)
    half = len(cells) // 2
    m = meshio.Mesh(
        np.c_[pts, np.zeros(len(pts))],
        [("triangle", cells[:half]), ("triangle", np.zeros((0, 3), dtype=np.int64)),
         ("triangle", cells[half:])],
    )  # fmt: skip
    mesh = from_meshio(m)
    assert mesh.labels.dtype == np.int64
    assert np.array_equal(mesh.labels, np.repeat([0, 1], [half, len(cells) - half]))
    # the empty block goes through a run: written back empty where the format has
    # blocks (Medit), left out where it has none (VTK: one list of typed cells)
    result = odtmesh.smooth(mesh, sweeps=2).mesh
    for name, sizes in (("out.mesh", [half, 0, len(cells) - half]), ("out.vtu", [len(cells)])):
        odtmesh.write(result, tmp_path / name)
        back = meshio.read(tmp_path / name)
        assert [len(b.data) for b in back.cells] == sizes


def test_smoothing_lets_the_inputs_derived_arrays_go(tmp_path):
    path, _, _ = _square_file(tmp_path)
    mesh = odtmesh.read(path)
    nbr = np.array(mesh.neighbours)
    fixed = np.array(mesh.fixed)
    assert "neighbours" in mesh.__dict__
    result = odtmesh.smooth(mesh, sweeps=2)
    assert not any(name in mesh.__dict__ for name in mesh.DERIVED)
    # asked for again, they are computed again, the same
    assert np.array_equal(mesh.neighbours, nbr)
    assert np.array_equal(mesh.fixed, fixed)
    assert result.input is mesh


@pytest.mark.parametrize("dim", [2, 3])
def test_spare_rows_do_not_change_a_run(dim, monkeypatch):
    """The working mesh grows when its spare rows run out (2-3 flips add tetrahedra):
    the outputs are the same with no spare row at all."""
    if dim == 2:
        pts, cells = paper_square(3, per_side=10, interior=150)
        mesh = odtmesh.Mesh(pts, cells)
        opts = dict(free_boundary=True)
    else:
        from test_tetra_flips import cube_mesh

        mesh = odtmesh.Mesh(*cube_mesh(5))
        opts = {}
    runs = []
    for spare in (0.0, 0.25):
        monkeypatch.setitem(driver.SPARE, dim, spare)
        runs.append(odtmesh.smooth(mesh, sweeps=4, **opts).mesh)
    a, b = runs
    if dim == 3:
        assert len(a.cells) != len(mesh.cells)  # flips did add or remove cells
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.cells, b.cells)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_mmap_threshold_is_set_on_linux():
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    assert _malloc.fix_mmap_threshold() is True
    # a large array is still an ordinary array
    a = np.ones(_malloc.THRESHOLD // 8 + 1)
    assert a.sum() == len(a)


def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_freed_heap_memory_is_given_back_after_a_read():
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    blocks = [bytes(1000) + bytes([i % 256]) for i in range(60_000)]  # 60 MB in the heap
    above = bytes(1000) + b"x"  # alive above them: freeing them cannot shrink the heap
    held = _rss_kb()
    del blocks
    assert _rss_kb() > held - 10_000  # freed, but still the process's
    assert _malloc.release_free_memory() is True
    assert _rss_kb() < held - 30_000  # most of it given back
    assert len(above) == 1001
