"""STEP files that OpenCASCADE reads but cannot fully use, written with OCP for the tests.

- ``write_unmeshable_step``: a 1x1x1 box beside a planar face whose boundary is three collinear
  points (zero area): the face survives the STEP round trip and ``ShapeFix_Shape``, and
  ``BRepMesh`` gives it no triangles (7 faces, 1 without triangles);
- ``write_tessellated_step``: the box's faces as triangulations only (AP242 tessellated shapes,
  no surfaces): what OCCT used to reject with ``Standard_ConstructionError: Bnd_Box is void``.
"""

from __future__ import annotations

from pathlib import Path


def _write(shape, path: Path) -> Path:
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    w = STEPControl_Writer()
    w.Transfer(shape, STEPControl_AsIs)
    w.Write(str(path))
    return path


def write_unmeshable_step(path) -> Path:
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pln, gp_Pnt
    from OCP.TopoDS import TopoDS_Compound

    box = BRepPrimAPI_MakeBox(gp_Pnt(3, 0, 0), 1, 1, 1).Shape()
    wire = BRepBuilderAPI_MakePolygon(gp_Pnt(0, 0, 0), gp_Pnt(1, 0, 0), gp_Pnt(2, 0, 0), True).Wire()
    face = BRepBuilderAPI_MakeFace(gp_Pln(), wire, True).Face()
    compound, b = TopoDS_Compound(), BRep_Builder()
    b.MakeCompound(compound)
    b.Add(compound, box)
    b.Add(compound, face)
    return _write(compound, Path(path))


def write_tessellated_step(path) -> Path:
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Face

    box = BRepPrimAPI_MakeBox(1, 1, 1).Shape()
    BRepMesh_IncrementalMesh(box, 0.1)
    compound, b = TopoDS_Compound(), BRep_Builder()
    b.MakeCompound(compound)
    ex = TopExp_Explorer(box, TopAbs_FACE)
    while ex.More():
        face = TopoDS_Face()
        b.MakeFace(face, BRep_Tool.Triangulation_s(TopoDS.Face_s(ex.Current()), TopLoc_Location()))
        b.Add(compound, face)
        ex.Next()
    return _write(compound, Path(path))
