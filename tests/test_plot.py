"""odtmesh plot writes real pictures, and says clearly what is missing."""

from __future__ import annotations

import sys

from click.testing import CliRunner
from conftest import SAMPLES

from odtmesh.cli import cli


def test_plot_writes_png_with_log(tmp_path):
    out, log = tmp_path / "o.vtu", tmp_path / "l.csv"
    r = CliRunner().invoke(
        cli,
        ["smooth", str(SAMPLES / "square.vtu"), "-o", str(out), "--log", str(log), "-q", "-n", "3"],
    )
    assert r.exit_code == 0
    png = tmp_path / "p.png"
    r = CliRunner().invoke(cli, ["plot", str(out), "-o", str(png), "--log", str(log)])
    assert r.exit_code == 0, r.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.csv", "o.vtu", "p.png"]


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
