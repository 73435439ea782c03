"""The XDMF sidecar of the HDF5 snapshots: one temporal collection ParaView opens.

The fluid is a ``3DCoRectMesh`` whose points are the cell corners (``ORIGIN_DXDYDZ``, listed
z, y, x as XDMF wants, with the data stored (nz, ny, nx[, 3])), so velocity and pressure are
``Center="Cell"``. Particles are a ``Polyvertex`` grid with radius, velocity and angular velocity
on its nodes. Each time is a spatial collection of the grids it has (fluid, particles).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

from ibmflow.output.atomic import atomic_path


@dataclass
class SnapshotEntry:
    step: int
    time: float
    file: str  # relative to the XDMF file
    fields: tuple[str, ...]
    nparticles: int


def _item(file: str, path: str, dims, indent: str) -> str:
    d = " ".join(str(int(x)) for x in dims)
    return (f'{indent}<DataItem Format="HDF" NumberType="Float" Precision="8" Dimensions="{d}">'
            f'{escape(file)}:{path}</DataItem>\n')


def _fluid_grid(e: SnapshotEntry, cells, spacing, indent: str) -> str:
    nx, ny, nz = cells
    hx, hy, hz = spacing
    i2 = indent + "  "
    s = (f'{indent}<Grid Name="fluid" GridType="Uniform">\n'
         f'{i2}<Topology TopologyType="3DCoRectMesh" Dimensions="{nz + 1} {ny + 1} {nx + 1}"/>\n'
         f'{i2}<Geometry GeometryType="ORIGIN_DXDYDZ">\n'
         f'{i2}  <DataItem Format="XML" NumberType="Float" Precision="8" Dimensions="3">0 0 0</DataItem>\n'
         f'{i2}  <DataItem Format="XML" NumberType="Float" Precision="8" Dimensions="3">'
         f'{hz!r} {hy!r} {hx!r}</DataItem>\n'
         f'{i2}</Geometry>\n')
    if "velocity" in e.fields:
        s += f'{i2}<Attribute Name="velocity" AttributeType="Vector" Center="Cell">\n'
        s += _item(e.file, "/velocity", (nz, ny, nx, 3), i2 + "  ")
        s += f"{i2}</Attribute>\n"
    if "pressure" in e.fields:
        s += f'{i2}<Attribute Name="pressure" AttributeType="Scalar" Center="Cell">\n'
        s += _item(e.file, "/pressure", (nz, ny, nx), i2 + "  ")
        s += f"{i2}</Attribute>\n"
    return s + f"{indent}</Grid>\n"


def _particle_grid(e: SnapshotEntry, indent: str) -> str:
    n = e.nparticles
    i2 = indent + "  "
    s = (f'{indent}<Grid Name="particles" GridType="Uniform">\n'
         f'{i2}<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>\n'
         f'{i2}<Geometry GeometryType="XYZ">\n')
    s += _item(e.file, "/particles/position", (n, 3), i2 + "  ")
    s += f"{i2}</Geometry>\n"
    for name, kind, dims in (("radius", "Scalar", (n,)), ("velocity", "Vector", (n, 3)),
                             ("angular_velocity", "Vector", (n, 3))):
        s += f'{i2}<Attribute Name="{name}" AttributeType="{kind}" Center="Node">\n'
        s += _item(e.file, f"/particles/{name}", dims, i2 + "  ")
        s += f"{i2}</Attribute>\n"
    return s + f"{indent}</Grid>\n"


def xdmf_text(entries: list[SnapshotEntry], cells, spacing) -> str:
    out = ['<?xml version="1.0" ?>\n', '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n',
           '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">\n', "  <Domain>\n",
           '    <Grid Name="snapshots" GridType="Collection" CollectionType="Temporal">\n']
    ind = " " * 6
    for e in entries:
        out.append(f'{ind}<Grid Name="step_{e.step}" GridType="Collection" CollectionType="Spatial">\n')
        out.append(f'{ind}  <Time Value="{e.time!r}"/>\n')
        if e.fields:
            out.append(_fluid_grid(e, cells, spacing, ind + "  "))
        if e.nparticles:
            out.append(_particle_grid(e, ind + "  "))
        out.append(f"{ind}</Grid>\n")
    out += ["    </Grid>\n", "  </Domain>\n", "</Xdmf>\n"]
    return "".join(out)


def write_xdmf(path: Path, entries: list[SnapshotEntry], cells, spacing) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(xdmf_text(entries, cells, spacing))
