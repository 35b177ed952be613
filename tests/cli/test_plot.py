"""odtmesh plot writes real pictures, and says clearly what is missing."""

from __future__ import annotations

import sys

import meshio
import numpy as np
from click.testing import CliRunner
from conftest import SAMPLES
from matplotlib import colormaps
from matplotlib.image import imread
from scipy.spatial import cKDTree

from odtmesh.cli.group import cli


def radius_ratio_by_area(path):
    """The area-weighted mean radius ratio 2r/R of a mesh's triangles (r = area / s,
    R = abc / (4 area)), from the file by meshio."""
    m = meshio.read(path)
    x = m.points[m.cells_dict["triangle"]][:, :, :2]
    a, b, c = (np.linalg.norm(x[:, i] - x[:, j], axis=1) for i, j in ((1, 2), (2, 0), (0, 1)))
    s = (a + b + c) / 2
    area = np.sqrt(s * (s - a) * (s - b) * (s - c))
    rr = 2 * (area / s) / (a * b * c / (4 * area))
    return float((rr * area).sum() / area.sum())


def decoded_radius_ratio(img):
    """The mesh panel of a picture read back: its pixels whose colour is one of the
    viridis colour map's 256 (within 1.5/255; the black edges and the white background
    are not), the panel being the widest run of columns holding such pixels (the colour
    bar is a narrow one); returns the mean of the values those colours stand for, their
    count and the panel's width and height in pixels."""
    lut = colormaps["viridis"](np.linspace(0, 1, 256))[:, :3]
    rgb = np.round(img[:, :, :3] * 255).astype(np.int64)  # 8-bit channels (PNG)
    keys, inverse = np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2],
                              return_inverse=True)  # fmt: skip
    colours = np.stack([keys >> 16, (keys >> 8) & 255, keys & 255], axis=1) / 255
    near, entry = cKDTree(lut).query(colours, p=np.inf)  # the nearest entry (max-norm)
    dist = near[inverse.ravel()].reshape(img.shape[:2])
    idx = entry[inverse.ravel()].reshape(img.shape[:2])
    hit = dist < 1.5 / 255
    cols = np.flatnonzero(hit.any(axis=0))
    runs = np.split(cols, np.flatnonzero(np.diff(cols) > 1) + 1)
    panel = max(runs, key=len)
    sub = hit[:, panel[0] : panel[-1] + 1]
    rows = np.flatnonzero(sub.any(axis=1))
    value = (idx[:, panel[0] : panel[-1] + 1][sub] + 0.5) / 256
    return float(value.mean()), int(sub.sum()), len(panel), int(rows[-1] - rows[0] + 1)


def test_plot_writes_png_with_log(tmp_path):
    out, log = tmp_path / "o.vtu", tmp_path / "l.csv"
    r = CliRunner().invoke(
        cli,
        ["smooth", str(SAMPLES / "square.vtu"), "-o", str(out), "--log", str(log), "-q", "-n", "3"],
    )
    assert r.exit_code == 0
    png, before = tmp_path / "p.png", tmp_path / "b.png"
    r = CliRunner().invoke(cli, ["plot", str(out), "-o", str(png), "--log", str(log)])
    assert r.exit_code == 0, r.stderr
    r = CliRunner().invoke(cli, ["plot", str(SAMPLES / "square.vtu"), "-o", str(before)])
    assert r.exit_code == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.png", "l.csv", "o.vtu", "p.png"]
    img = imread(png)
    assert img.shape == (600, 1320, 4)  # two 5.5 x 5 inch panels at 120 dpi, RGBA
    assert imread(before).shape == (600, 660, 4)  # the mesh alone
    # the mesh panel: a square (the unit square, aspect kept) filled with the colours of
    # the cells' radius ratios, whose area-weighted mean they give back (the edges take
    # a few pixels from each cell); the smoothed mesh's picture is brighter than the
    # input's as its cells are rounder
    means = []
    for path, pic in ((out, img), (SAMPLES / "square.vtu", imread(before))):
        mean, count, width, height = decoded_radius_ratio(pic)
        assert abs(width - height) <= 2 and width > 350 and count > 0.6 * width * height
        assert abs(mean - radius_ratio_by_area(path)) < 0.03, path
        means.append(mean)
    assert means[0] > means[1] + 0.1
    # the log panel: the error per sweep in the first colour of the cycle, on the right
    # half only; it starts near the top and, halfway, is in the lower half (the error fell
    # by a factor of two in the first sweep, read from the log)
    errors = [float(row.split(",")[1]) for row in log.read_text().splitlines()[1:]]
    assert errors[1] < 0.6 * errors[0]
    blue = np.abs(img[:, :, :3] - np.array([31, 119, 180]) / 255).max(axis=2) < 2 / 255
    rows, cols = np.nonzero(blue)
    assert len(cols) > 500 and cols.min() > 660
    assert rows[cols <= cols.min() + 3].mean() < 0.2 * 600
    mid = (cols.min() + cols.max()) // 2
    assert rows[abs(cols - mid) <= 2].mean() > 0.5 * 600


def test_plot_errors(tmp_path, monkeypatch):
    sq = str(SAMPLES / "square.vtu")
    r = CliRunner().invoke(cli, ["plot", sq, "-o", str(tmp_path / "nodir" / "p.png")])
    assert r.exit_code == 1 and "does not exist" in r.stderr
    r = CliRunner().invoke(cli, ["plot", sq, "-o", str(tmp_path / "p.jpg")])
    assert r.exit_code == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    r = CliRunner().invoke(cli, ["plot", sq, "-o", str(tmp_path / "p.png"), "--log", str(bad)])
    assert r.exit_code == 1 and "not an odtmesh log" in r.stderr
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    r = CliRunner().invoke(cli, ["plot", sq, "-o", str(tmp_path / "p.png")])
    assert r.exit_code == 1 and "odtmesh[plot]" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]
