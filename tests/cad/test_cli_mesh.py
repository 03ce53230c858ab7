"""``wireframe100k curves`` end to end, and the mesh.ply writer."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from wireframe100k.cad import write_mesh_ply
from wireframe100k.cli import main
from wireframe100k.curves import CurvesDocument, curves_bbox


def test_curves_command_on_the_abc_sample(abc_step, tmp_path, capsys):
    out, ply = tmp_path / "curves.json", tmp_path / "mesh.ply"
    assert main(["curves", str(abc_step), "--out", str(out), "--mesh-out", str(ply)]) == 0
    line = capsys.readouterr().out.strip()
    assert "\n" not in line
    assert line.startswith("00000050: 106 curves (52 line, 47 ellipse, 7 bezier), 77 sharp (abc_features), 7 seam")
    doc = CurvesDocument.load(out)
    assert len(doc.curves) == 106 and doc.sharp_source == "abc_features"
    mesh = trimesh.load(ply, process=False)
    assert len(mesh.faces) > 1000 and mesh.volume > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.json", "mesh.ply"]  # no temp files left


def test_curves_command_procedural_object_size(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert main(["curves", "procedural:7", "--out", str(out), "--object-size", "2"]) == 0
    assert capsys.readouterr().out.startswith("proc-000007: ")
    doc = CurvesDocument.load(out)
    box = curves_bbox(doc.curves)
    assert (box[1] - box[0]).max() == pytest.approx(2.0, abs=1e-3)
    assert doc.normalization["object_size"] == 2.0


def test_curves_command_bad_options(tmp_path, capsys):
    assert main(["curves", "procedural:1", "--out", str(tmp_path / "c.json"), "--object-size", "0"]) == 2
    assert "--object-size must be positive" in capsys.readouterr().err
    assert main(["curves", "procedural:1", "--out", str(tmp_path / "no" / "c.json")]) == 2
    assert "output folder does not exist" in capsys.readouterr().err


def test_write_mesh_ply_is_deterministic_and_round_trips(abc_geometric, tmp_path):
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    write_mesh_ply(abc_geometric.mesh, a)
    write_mesh_ply(abc_geometric.mesh, b)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")
    back = trimesh.load(a, process=False)
    assert np.array_equal(back.faces, abc_geometric.mesh.faces)
    assert np.abs(back.vertices - abc_geometric.mesh.vertices).max() < 1e-6  # float32 positions
    normals = np.asarray(back.metadata["_ply_raw"]["vertex"]["data"][["nx", "ny", "nz"]].tolist())
    assert np.abs(normals - abc_geometric.mesh.vertex_normals).max() < 1e-6
