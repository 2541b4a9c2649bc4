// Closed triangle surface meshes: the tissue's rest geometry.
#pragma once

#include <sutura/core/types.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace sutura::tissue {

// Vertices in metres, one column each; triangles counter-clockwise seen from
// outside (outward normals).
struct TriangleMesh {
  Points3 vertices;
  std::vector<Triangle> triangles;

  int vertexCount() const { return static_cast<int>(vertices.cols()); }
  int triangleCount() const { return static_cast<int>(triangles.size()); }
};

// An undirected edge with the (one or two) triangles that share it.
struct MeshEdge {
  int v0 = -1, v1 = -1;        // v0 < v1
  int tri0 = -1, tri1 = -1;    // tri1 == -1 on a boundary edge
  int opposite0 = -1, opposite1 = -1;  // the vertex of tri0 / tri1 not on the edge
};

// Edges sorted by (v0, v1): deterministic.
std::vector<MeshEdge> buildEdges(const TriangleMesh& mesh);

// Area-weighted vertex normals (unit, outward).
Points3 vertexNormals(const Points3& vertices, const std::vector<Triangle>& triangles);

// Signed enclosed volume (positive for a closed mesh with outward normals), m^3.
double signedVolume(const TriangleMesh& mesh);

struct MeshCheckOptions {
  bool require_closed = true;
  // A triangle whose area is below this fraction of the mean is degenerate.
  double min_area_fraction = 1e-6;
};

// Throws InputError naming the first bad element ("vertex 12", "triangle 40",
// "edge (3, 9)") if the mesh has non-finite vertices, out-of-range or repeated
// indices, degenerate triangles, an edge in more than two triangles, a
// non-manifold vertex, inconsistent orientation, a boundary edge (when closed
// is required) or inward normals. `source` prefixes the message (a file name).
void validateMesh(const TriangleMesh& mesh, const std::string& source = "mesh",
                  const MeshCheckOptions& options = {});

// `count` distinct free (unpinned) vertices drawn with `seed`: a partial
// Fisher-Yates over the free vertices in index order with std::mt19937_64,
// whose output the standard fixes, so every platform draws the same vertices
// (the implementation-defined std distributions are avoided). Throws
// InputError if fewer than `count` vertices are free.
// An axial prestretch (the vessel mounted stretched, as in vivo): points move
// along the mesh's longest bounding-box axis away from the box's centre by the
// factor `lambda`. The mesh itself stays the stress-free rest shape; the state
// and the pins start at the stretched points, so the wall carries the tension
// a cut releases (docs/cutting.md).
struct AxialStretch {
  Vec3 axis = Vec3::UnitZ();
  double centre = 0.0;  // m, along the axis
  double lambda = 1.0;
  Vec3 apply(const Vec3& p) const { return p + (lambda - 1.0) * (p.dot(axis) - centre) * axis; }
  Points3 apply(const Points3& p) const;
};
// @throws InputError("prestretch", ...) unless 0.5 <= lambda <= 1.5 (finite).
AxialStretch axialStretch(const TriangleMesh& mesh, double lambda);

std::vector<int> drawFreeVertices(int count, std::uint64_t seed, const std::vector<std::uint8_t>& pinned);

// Reads a triangle OBJ (through tinyobjloader); faces with more than three
// corners are rejected rather than silently fan-triangulated.
TriangleMesh loadObj(const std::string& path);
// Writes v / f records with 17 significant digits (round-trips doubles).
void saveObj(const std::string& path, const Points3& vertices, const std::vector<Triangle>& triangles);

}  // namespace sutura::tissue
