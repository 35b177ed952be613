"""VTU pieces with raw appended data: the same meshes as meshio's, read by VTK, and
clear errors for cut or inconsistent files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from meshio import Mesh
from meshio import read as meshio_read
from meshio import vtu as meshio_vtu

from odtmesh.errors import MeshError
from odtmesh.io import pvtu, rawvtu
from odtmesh.parallel import partition


def mixed_mesh(seed: int = 0) -> Mesh:
    """Two triangle blocks with a line block and a wedge block between them (VTK and
    meshio order a wedge's nodes differently), data of several types and widths."""
    rng = np.random.default_rng(seed)
    n = 60
    blocks = [
        ("triangle", rng.integers(0, n, (30, 3))),
        ("line", rng.integers(0, n, (7, 2))),
        ("wedge", rng.integers(0, n, (3, 6))),
        ("triangle6", rng.integers(0, n, (2, 6)).astype(np.int32)),
        ("triangle", rng.integers(0, n, (4, 3))),
    ]
    sizes = [len(b[1]) for b in blocks]
    return Mesh(
        rng.random((n, 2)),
        blocks,
        point_data={
            "a": rng.random(n),
            "v": rng.random((n, 3)).astype(np.float32),
            "ids": np.arange(n, dtype=np.int32),
            "flags": rng.integers(0, 3, n).astype(np.uint8),
        },
        cell_data={
            "tag": [np.arange(s, dtype=np.int64) + 10 * k for k, s in enumerate(sizes)],
            "w": [rng.random((s, 2)) for s in sizes],
        },
    )


def same(a: Mesh, b: Mesh) -> None:
    assert a.points.shape == b.points.shape and np.array_equal(a.points, b.points)
    assert [c.type for c in a.cells] == [c.type for c in b.cells]
    for x, y in zip(a.cells, b.cells):
        assert x.data.dtype == y.data.dtype and np.array_equal(x.data, y.data)
    assert a.point_data.keys() == b.point_data.keys()
    for k in a.point_data:
        x, y = a.point_data[k], b.point_data[k]
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)
    assert a.cell_data.keys() == b.cell_data.keys()
    for k in a.cell_data:
        for x, y in zip(a.cell_data[k], b.cell_data[k], strict=True):
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def test_what_it_writes_reads_back_as_meshio_reads_it(tmp_path):
    m = mixed_mesh()
    path = tmp_path / "a.vtu"
    assert rawvtu.write(path, m)
    ours, theirs = rawvtu.read(path), meshio_read(path)
    same(ours, theirs)
    assert np.array_equal(ours.points[:, :2], m.points) and not ours.points[:, 2].any()
    for got, put in zip(ours.cells, m.cells):
        assert np.array_equal(got.data, put.data)  # the wedge's nodes in meshio's order
    for k, v in m.cell_data.items():
        for got, put in zip(ours.cell_data[k], v):
            assert np.array_equal(got, put)


def test_vtk_reads_it(tmp_path):
    import vtk  # the test extra's: ParaView's reader

    m = mixed_mesh(1)
    path = tmp_path / "a.vtu"
    rawvtu.write(path, m)
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == len(m.points)
    assert grid.GetNumberOfCells() == sum(len(c.data) for c in m.cells)
    tri = m.cells[0].data
    cell = grid.GetCell(3)
    assert cell.GetCellType() == vtk.VTK_TRIANGLE
    assert [cell.GetPointId(i) for i in range(3)] == tri[3].tolist()
    wedge = grid.GetCell(30 + 7)
    assert wedge.GetCellType() == vtk.VTK_WEDGE
    vtk_order = m.cells[2].data[0, [0, 2, 1, 3, 5, 4]]
    assert [wedge.GetPointId(i) for i in range(6)] == vtk_order.tolist()
    v = grid.GetPointData().GetArray("v")
    assert v.GetNumberOfComponents() == 3
    assert np.allclose(v.GetTuple3(5), m.point_data["v"][5])
    tag = grid.GetCellData().GetArray("tag")
    assert tag.GetValue(30 + 7 + 3) == 30  # the first triangle6: block 3's first tag


def test_what_it_leaves_to_meshio(tmp_path):
    m = mixed_mesh()
    path = tmp_path / "a.vtu"
    for other in [
        Mesh(m.points, [("polygon", np.array([[0, 1, 2, 3, 4]]))]),
        Mesh(m.points, m.cells, point_data={"b": np.ones(len(m.points), dtype=bool)}),
        Mesh(m.points, m.cells, point_data={"t": np.ones((len(m.points), 3, 3))}),
        Mesh(m.points, m.cells, cell_sets={"s": [np.array([0])] + [np.array([], int)] * 4}),
        Mesh(m.points, []),
        Mesh(m.points, [("triangle", np.array([[0, 1, 2, 3]]))]),  # not a triangle's nodes
    ]:
        assert not rawvtu.write(path, other)
        assert not path.exists()
    m.point_data[pvtu.GLOBAL_POINT] = np.arange(len(m.points))
    for compression in (None, "zlib"):
        meshio_vtu.write(path, m, compression=compression)
        assert rawvtu.read(path) is None
        piece = pvtu.read_piece(path, 0, 1)  # then meshio reads it
        assert len(piece.cells) == len(m.cells)


def test_cut_or_inconsistent_files_are_mesh_errors(tmp_path):
    m = mixed_mesh()
    path = tmp_path / "a.vtu"
    rawvtu.write(path, m)
    data = path.read_bytes()
    cut = tmp_path / "cut.vtu"
    for size in (len(data) - 40, len(data) // 2, data.index(b"_", data.index(b"<Appended")) + 3):
        cut.write_bytes(data[:size])
        with pytest.raises(MeshError, match="cut short"):
            rawvtu.read(cut)
    start = data.index(b"_", data.index(b"<Appended")) + 1  # the first block's byte count
    huge = data[:start] + np.uint64(1 << 60).tobytes() + data[start + 8 :]
    cut.write_bytes(huge)
    with pytest.raises(MeshError, match="cut short"):  # not a MemoryError
        rawvtu.read(cut)
    bad = tmp_path / "bad.vtu"
    bad.write_bytes(data.replace(b'NumberOfPoints="60"', b'NumberOfPoints="61"'))
    with pytest.raises(MeshError, match="not 61"):
        rawvtu.read(bad)
    big = mixed_mesh()
    big.cells[0].data[0, 0] = 60  # a node beyond the points
    rawvtu.write(bad, big)
    with pytest.raises(MeshError, match="point that does not exist"):
        rawvtu.read(bad)
    index = tmp_path / "p.pvtu"
    pvtu.write_pvtu(partition.split(m, 2), index)
    piece = tmp_path / "p" / "p_1.vtu"
    piece.write_bytes(piece.read_bytes()[:-200])
    with pytest.raises(MeshError, match=r"piece 2 of 2 .* cannot be read: array .* cut short"):
        pvtu.read_pvtu(index)


def test_pieces_are_written_raw_and_read_as_before(tmp_path):
    m = mixed_mesh(2)
    m.cells = [m.cells[0], m.cells[1], m.cells[4]]  # simplices with their lines
    m.cell_data = {k: [v[0], v[1], v[4]] for k, v in m.cell_data.items()}
    m.point_data = {}
    index = tmp_path / "s.pvtu"
    pieces = partition.split(m, 2)
    pvtu.write_pvtu(pieces, index)
    for k in range(len(pieces)):
        path = tmp_path / "s" / f"s_{k}.vtu"
        assert b'<AppendedData encoding="raw">' in path.read_bytes()
        same(pvtu.read_piece(path, k, 2), meshio_read(path))
    whole, _ = pvtu.read_pvtu(index)
    assert sum(len(c.data) for c in whole.cells) == sum(len(c.data) for c in m.cells)


def test_every_command_reads_a_raw_vtu_file(tmp_path):
    from click.testing import CliRunner

    import odtmesh
    from odtmesh.cli.group import cli

    sample = meshio_read(Path(__file__).parents[2] / "sample_meshes" / "square.vtu")
    sample.point_data = {"t": np.arange(len(sample.points), dtype=np.float64)}
    raw, b64 = tmp_path / "raw.vtu", tmp_path / "b64.vtu"
    assert rawvtu.write(raw, sample)
    meshio_vtu.write(b64, sample)
    a, b = odtmesh.read(raw), odtmesh.read(b64)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.cells, b.cells)
    out = tmp_path / "out.vtu"
    r = CliRunner().invoke(cli, ["smooth", str(raw), "-n", "2", "-q", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert np.array_equal(meshio_read(out).point_data["t"], sample.point_data["t"])
    # and the other commands, each on what it read
    r = CliRunner().invoke(cli, ["quality", str(raw), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["vertices"] == len(sample.points)
    adapted = tmp_path / "adapted.vtu"
    r = CliRunner().invoke(cli, ["adapt", str(raw), "--metric", "iso", "-N", "600", "-q",
                                 "-o", str(adapted)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert abs(len(meshio_read(adapted).points) - 600) <= 0.015 * 600
    index = tmp_path / "parts.pvtu"
    r = CliRunner().invoke(cli, ["partition", str(raw), "-n", "2", "-q", "-o", str(index)])
    assert r.exit_code == 0, r.output
    whole, _ = pvtu.read_pvtu(index)
    assert len(whole.points) == len(sample.points)
    png = tmp_path / "m.png"
    r = CliRunner().invoke(cli, ["plot", str(raw), "-o", str(png)])
    assert r.exit_code == 0, r.output
    from matplotlib.image import imread

    assert imread(png).shape[0] > 100  # a picture, read back
    data = raw.read_bytes()
    raw.write_bytes(data[: len(data) - 100])
    r = CliRunner().invoke(cli, ["smooth", str(raw), "-n", "2", "-o", str(out)])
    assert r.exit_code == 1
    assert r.output.strip().splitlines() == [
        f"odtmesh: error: cannot read '{raw}': array 'types' is cut short"
    ]


def test_vtk_written_raw_files_read_as_meshio_reads_them(tmp_path):
    import vtk

    src, out = tmp_path / "m.vtu", tmp_path / "vtk.vtu"
    meshio_vtu.write(src, mixed_mesh(3))
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(src))
    reader.Update()
    writer = vtk.vtkXMLUnstructuredGridWriter()  # UInt32 block headers, VTK's own layout
    writer.SetFileName(str(out))
    writer.SetInputData(reader.GetOutput())
    writer.SetDataModeToAppended()
    writer.EncodeAppendedDataOff()
    writer.SetCompressorTypeToNone()
    writer.Write()
    ours = rawvtu.read(out)
    assert ours is not None
    same(ours, meshio_read(out))


def test_point_and_cell_data_of_one_name(tmp_path):
    m = Mesh(
        np.random.default_rng(5).random((6, 2)),
        [("triangle", np.array([[0, 1, 2], [2, 3, 4], [3, 4, 5]]))],
        point_data={"tag": np.arange(6.0)},
        cell_data={"tag": [np.array([7, 8, 9])]},
    )
    path = tmp_path / "a.vtu"
    assert rawvtu.write(path, m)
    same(rawvtu.read(path), meshio_read(path))
    assert np.array_equal(rawvtu.read(path).cell_data["tag"][0], [7, 8, 9])
