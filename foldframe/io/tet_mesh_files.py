"""Reading and writing tetrahedral meshes in the ``.mesh`` formats (docs/volume_meshes.md).

Two formats share the suffix; :func:`read_mesh` tells them apart by the first word:

- **plain** (Tallinen's and BrainGrowth's meshes, ``../shared/VOLUME.md``): the node count, then
  one ``x y z`` line per node; the tet count, then one ``label n1 n2 n3 n4`` line per tet; the
  face count, then one ``label n1 n2 n3`` line per boundary triangle; node indices 1-based.
  Blank lines and extra spaces are ignored; the face section may be left out (the faces are
  then found from the tets).  :func:`write_mesh` writes this format.
- **MEDIT** (``MeshVersionFormatted`` / ``Vertices`` / ``Tetrahedra`` / ``Triangles`` / ``End``,
  as gmsh, TetGen and meshio write it), read with meshio; its element references are the labels.

A mistake in a file is one :class:`~foldframe.errors.MeshFileError` line naming the file, the
line number and what was expected there.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foldframe.errors import MeshFileError

INDEX = np.int64


@dataclass(frozen=True, eq=False)
class MeshFile:
    """A ``.mesh`` file's content, 0-based, in the file's order (nothing checked but the format).

    nodes : (n_nodes, 3) float64, as written (mm, or normalised units)
    tets : (n_tets, 4) int64, 0-based node indices, in the file's corner order
    tet_labels : (n_tets,) int64, each tet's domain label
    faces : (n_faces, 3) int64, 0-based; (0, 3) when the file has no faces
    face_labels : (n_faces,) int64
    path : the file read
    """

    nodes: np.ndarray
    tets: np.ndarray
    tet_labels: np.ndarray
    faces: np.ndarray
    face_labels: np.ndarray
    path: Path


def read_mesh(path: str | Path) -> MeshFile:
    """Read a plain or MEDIT ``.mesh`` file (see the module docstring); raises :class:`MeshFileError`."""
    path = Path(path)
    if not path.is_file():
        raise MeshFileError(f"{path}: mesh file not found")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MeshFileError(f"{path}: cannot read mesh file ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    records = [(number, line.split()) for number, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not records:
        raise MeshFileError(f"{path}: empty mesh file; expected a node count on the first line")
    if records[0][1][0].lower() == "meshversionformatted":
        return _read_medit(path)
    return _PlainReader(path, records).read()


class _PlainReader:
    """The plain format, section by section, over ``records`` (line number, tokens) of non-blank lines."""

    def __init__(self, path: Path, records: list[tuple[int, list[str]]]) -> None:
        self.path = path
        self.records = records
        self.at = 0

    def read(self) -> MeshFile:
        nodes = self.section("node", 3, float)
        n_nodes = len(nodes)
        tets = self.section("tet", 5, int, n_nodes)
        faces = self.section("face", 4, int, n_nodes) if self.at < len(self.records) else np.zeros((0, 4), INDEX)
        if self.at < len(self.records):
            number, tokens = self.records[self.at]
            raise MeshFileError(f"{self.path}:{number}: expected the end of the file after the faces, "
                                f"found {' '.join(tokens)[:60]!r}")
        return MeshFile(nodes=nodes, tets=np.ascontiguousarray(tets[:, 1:] - 1), tet_labels=tets[:, 0].copy(),
                        faces=np.ascontiguousarray(faces[:, 1:] - 1), face_labels=faces[:, 0].copy(), path=self.path)

    def section(self, what: str, width: int, kind: type, n_nodes: int | None = None) -> np.ndarray:
        """A count line and that many records of ``width`` numbers; node indices checked in 1..n_nodes."""
        number, tokens = self.records[self.at]
        if len(tokens) != 1 or not tokens[0].isdigit():
            raise MeshFileError(f"{self.path}:{number}: expected the number of {what}s (one integer), "
                                f"found {' '.join(tokens)[:60]!r}")
        count = int(tokens[0])
        rows = self.records[self.at + 1: self.at + 1 + count]
        if len(rows) < count:
            last = self.records[-1][0]
            raise MeshFileError(f"{self.path}:{number}: {count} {what}s announced here, but the file ends at line "
                                f"{last} after {len(rows)}")
        self.at += 1 + count
        shape = ("x y z" if what == "node" else
                 "label n1 n2 n3 n4" if what == "tet" else "label n1 n2 n3")
        for row_number, row in rows:
            if len(row) != width:
                raise MeshFileError(f"{self.path}:{row_number}: expected a {what} record '{shape}' ({width} numbers), "
                                    f"found {len(row)}: {' '.join(row)[:60]!r}")
        values = self.numbers(rows, width, kind, f"{what} record '{shape}'")
        if n_nodes is not None and count:
            bad = np.flatnonzero((values[:, 1:] < 1).any(axis=1) | (values[:, 1:] > n_nodes).any(axis=1))
            if bad.size:
                row_number, row = rows[bad[0]]
                raise MeshFileError(f"{self.path}:{row_number}: {what} node indices must lie in 1..{n_nodes} "
                                    f"(1-based), found {' '.join(row[1:])}")
        return values

    def numbers(self, rows: list[tuple[int, list[str]]], width: int, kind: type, record: str) -> np.ndarray:
        """The rows' tokens as a (len(rows), width) array; the first unreadable row named on failure."""
        dtype = np.float64 if kind is float else INDEX
        try:
            return np.array([row for _, row in rows], dtype=dtype).reshape(len(rows), width)
        except (ValueError, OverflowError):
            for row_number, row in rows:
                try:
                    np.array(row, dtype=dtype)
                except (ValueError, OverflowError):
                    raise MeshFileError(f"{self.path}:{row_number}: expected a {record} of "
                                        f"{'numbers' if kind is float else 'integers'}, "
                                        f"found {' '.join(row)[:60]!r}") from None
            raise


def _read_medit(path: Path) -> MeshFile:
    """A MEDIT ``.mesh`` file through meshio (its tets' and triangles' references are the labels)."""
    import meshio

    try:
        mesh = meshio.read(path, file_format="medit")
    except Exception as exc:  # meshio's own errors: one line
        raise MeshFileError(f"{path}: cannot read MEDIT mesh ({type(exc).__name__}: {exc})".splitlines()[0]) from None

    def cells(kind: str, width: int) -> tuple[np.ndarray, np.ndarray]:
        blocks = [(i, c.data) for i, c in enumerate(mesh.cells) if c.type == kind]
        if not blocks:
            return np.zeros((0, width), INDEX), np.zeros(0, INDEX)
        refs = mesh.cell_data.get("medit:ref")
        data = np.concatenate([b for _, b in blocks]).astype(INDEX)
        labels = (np.concatenate([refs[i] for i, _ in blocks]).astype(INDEX) if refs is not None
                  else np.zeros(len(data), INDEX))
        return data, labels

    tets, tet_labels = cells("tetra", 4)
    faces, face_labels = cells("triangle", 3)
    if not len(tets):
        raise MeshFileError(f"{path}: MEDIT mesh has no Tetrahedra section")
    return MeshFile(nodes=np.ascontiguousarray(mesh.points, dtype=np.float64), tets=tets, tet_labels=tet_labels,
                    faces=faces, face_labels=face_labels, path=path)


def write_mesh(path: str | Path, nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray | None = None, *,
               tet_labels: np.ndarray | None = None, face_labels: np.ndarray | None = None) -> Path:
    """Write a plain ``.mesh`` file (1-based; coordinates to 17 significant digits, so they read back exactly).

    nodes : (n_nodes, 3) float64; tets : (n_tets, 4) 0-based; faces : (n_faces, 3) 0-based, or None
    for no face section (a reader finds them from the tets); labels : (n_tets,) / (n_faces,) int,
    default 0.  Returns ``path``.
    """
    path = Path(path)
    nodes = np.asarray(nodes, dtype=np.float64)
    tets = np.asarray(tets, dtype=INDEX)
    tet_labels = np.zeros(len(tets), INDEX) if tet_labels is None else np.asarray(tet_labels, dtype=INDEX)
    with path.open("w") as out:
        out.write(f"{len(nodes)}\n")
        np.savetxt(out, nodes, fmt="%.17g")
        out.write(f"{len(tets)}\n")
        np.savetxt(out, np.column_stack([tet_labels, tets + 1]), fmt="%d")
        if faces is not None:
            faces = np.asarray(faces, dtype=INDEX)
            face_labels = np.zeros(len(faces), INDEX) if face_labels is None else np.asarray(face_labels, dtype=INDEX)
            out.write(f"{len(faces)}\n")
            np.savetxt(out, np.column_stack([face_labels, faces + 1]), fmt="%d")
    return path
