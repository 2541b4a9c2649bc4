#include <sutura/tissue/mesh.hpp>

// TINYOBJLOADER_USE_DOUBLE comes from the tinyobjloader_double target.
#include <tiny_obj_loader.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <random>
#include <sstream>

namespace sutura::tissue {

std::vector<MeshEdge> buildEdges(const TriangleMesh& mesh) {
  // (v0, v1, triangle, opposite) for every triangle side, then sorted and merged.
  struct Side { int v0, v1, tri, opposite; };
  std::vector<Side> sides;
  sides.reserve(mesh.triangles.size() * 3);
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const int a = tri[k], b = tri[(k + 1) % 3], c = tri[(k + 2) % 3];
      sides.push_back({std::min(a, b), std::max(a, b), t, c});
    }
  }
  std::sort(sides.begin(), sides.end(), [](const Side& x, const Side& y) {
    return x.v0 != y.v0 ? x.v0 < y.v0 : (x.v1 != y.v1 ? x.v1 < y.v1 : x.tri < y.tri);
  });
  std::vector<MeshEdge> edges;
  edges.reserve(sides.size() / 2 + 1);
  for (const Side& s : sides) {
    if (!edges.empty() && edges.back().v0 == s.v0 && edges.back().v1 == s.v1) {
      MeshEdge& e = edges.back();
      if (e.tri1 < 0) {
        e.tri1 = s.tri;
        e.opposite1 = s.opposite;
      } else {
        // Third triangle on one edge: keep the record (validateMesh reports it) but
        // mark it so callers that skip validation cannot mistake it for a manifold edge.
        e.tri1 = -2;
      }
      continue;
    }
    edges.push_back({s.v0, s.v1, s.tri, -1, s.opposite, -1});
  }
  return edges;
}

Points3 vertexNormals(const Points3& vertices, const std::vector<Triangle>& triangles) {
  Points3 normals = Points3::Zero(3, vertices.cols());
  for (const Triangle& t : triangles) {
    // The cross product's length is twice the area: area weighting for free.
    const Vec3 n = (vertices.col(t[1]) - vertices.col(t[0])).cross(vertices.col(t[2]) - vertices.col(t[0]));
    for (int k = 0; k < 3; ++k) normals.col(t[k]) += n;
  }
  for (Eigen::Index i = 0; i < normals.cols(); ++i) {
    const double len = normals.col(i).norm();
    if (len > 0) normals.col(i) /= len;
  }
  return normals;
}

double signedVolume(const TriangleMesh& mesh) {
  double six_v = 0.0;
  for (const Triangle& t : mesh.triangles) {
    six_v += mesh.vertices.col(t[0]).dot(mesh.vertices.col(t[1]).cross(mesh.vertices.col(t[2])));
  }
  return six_v / 6.0;
}

namespace {

std::string edgeName(int a, int b) {
  return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

}  // namespace

void validateMesh(const TriangleMesh& mesh, const std::string& source, const MeshCheckOptions& options) {
  const int nv = mesh.vertexCount();
  const std::string pre = source + ": ";
  if (nv < 3) throw InputError(pre + "vertices", "needs at least 3 vertices, has " + std::to_string(nv));
  if (mesh.triangles.empty()) throw InputError(pre + "triangles", "mesh has no triangles");
  for (int i = 0; i < nv; ++i) {
    if (!mesh.vertices.col(i).allFinite()) throw InputError(pre + "vertex " + std::to_string(i), "non-finite coordinate");
  }
  double total_area = 0.0;
  std::vector<double> areas(mesh.triangles.size());
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      if (tri[k] < 0 || tri[k] >= nv) {
        throw InputError(pre + "triangle " + std::to_string(t),
                         "vertex index " + std::to_string(tri[k]) + " out of range [0, " + std::to_string(nv) + ")");
      }
    }
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) {
      throw InputError(pre + "triangle " + std::to_string(t), "repeats a vertex index");
    }
    areas[t] = 0.5 * (mesh.vertices.col(tri[1]) - mesh.vertices.col(tri[0]))
                         .cross(mesh.vertices.col(tri[2]) - mesh.vertices.col(tri[0]))
                         .norm();
    total_area += areas[t];
  }
  const double mean_area = total_area / static_cast<double>(mesh.triangles.size());
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    if (!(areas[t] > options.min_area_fraction * mean_area)) {
      std::ostringstream msg;
      msg << "degenerate (area " << areas[t] << " m^2, mean " << mean_area << " m^2)";
      throw InputError(pre + "triangle " + std::to_string(t), msg.str());
    }
  }

  // Orientation: each directed edge may appear once; a manifold, consistently
  // oriented surface uses every interior edge once in each direction.
  std::map<std::pair<int, int>, int> directed;
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const auto key = std::make_pair(tri[k], tri[(k + 1) % 3]);
      auto [it, inserted] = directed.emplace(key, t);
      if (!inserted) {
        const std::vector<MeshEdge> edges = buildEdges(mesh);
        for (const MeshEdge& e : edges) {
          if (e.tri1 == -2 && ((e.v0 == key.first && e.v1 == key.second) || (e.v1 == key.first && e.v0 == key.second))) {
            throw InputError(pre + edgeName(e.v0, e.v1), "shared by more than two triangles (non-manifold)");
          }
        }
        throw InputError(pre + "triangle " + std::to_string(t),
                         "orientation disagrees with triangle " + std::to_string(it->second) + " across " +
                             edgeName(key.first, key.second));
      }
    }
  }
  const std::vector<MeshEdge> edges = buildEdges(mesh);
  for (const MeshEdge& e : edges) {
    if (e.tri1 == -2) throw InputError(pre + edgeName(e.v0, e.v1), "shared by more than two triangles (non-manifold)");
    if (e.tri1 == -1 && options.require_closed) {
      throw InputError(pre + edgeName(e.v0, e.v1), "boundary edge: the mesh is not closed");
    }
  }

  // Manifold vertices: the triangles around a vertex form one fan (one cycle on a
  // closed mesh). Count the fans by walking the one-ring through shared edges.
  std::vector<std::vector<int>> vertex_tris(nv);
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    for (int k = 0; k < 3; ++k) vertex_tris[mesh.triangles[t][k]].push_back(t);
  }
  for (int v = 0; v < nv; ++v) {
    const std::vector<int>& tris = vertex_tris[v];
    if (tris.empty()) throw InputError(pre + "vertex " + std::to_string(v), "not used by any triangle");
    // Union the triangles that share an edge through v.
    std::vector<int> parent(tris.size());
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&](int x) { while (parent[x] != x) x = parent[x] = parent[parent[x]]; return x; };
    std::map<int, int> first_by_other;  // other vertex of an edge through v -> local triangle
    for (int li = 0; li < static_cast<int>(tris.size()); ++li) {
      const Triangle& tri = mesh.triangles[tris[li]];
      for (int k = 0; k < 3; ++k) {
        const int other = tri[k];
        if (other == v) continue;
        auto [it, inserted] = first_by_other.emplace(other, li);
        if (!inserted) parent[find(li)] = find(it->second);
      }
    }
    int fans = 0;
    for (int li = 0; li < static_cast<int>(tris.size()); ++li) fans += (find(li) == li);
    if (fans != 1) {
      throw InputError(pre + "vertex " + std::to_string(v),
                       "non-manifold: its triangles form " + std::to_string(fans) + " separate fans");
    }
  }

  if (options.require_closed) {
    const double volume = signedVolume(mesh);
    if (!(volume > 0.0)) {
      std::ostringstream msg;
      msg << "normals point inward (signed volume " << volume << " m^3); triangles must be counter-clockwise seen from outside";
      throw InputError(pre + "triangles", msg.str());
    }
  }
}

std::vector<int> drawFreeVertices(int count, std::uint64_t seed, const std::vector<std::uint8_t>& pinned) {
  std::vector<int> free;
  for (int i = 0; i < static_cast<int>(pinned.size()); ++i) {
    if (!pinned[i]) free.push_back(i);
  }
  if (count < 0 || count > static_cast<int>(free.size())) {
    throw InputError("count", "asks for " + std::to_string(count) + " vertices but only " + std::to_string(free.size()) +
                                  " are free");
  }
  std::mt19937_64 rng(seed);
  std::vector<int> chosen;
  for (int k = 0; k < count; ++k) {
    const std::size_t pick = k + static_cast<std::size_t>(rng() % (free.size() - k));  // 64-bit modulo: bias < 1e-15
    std::swap(free[k], free[pick]);
    chosen.push_back(free[k]);
  }
  return chosen;
}

TriangleMesh loadObj(const std::string& path) {
  tinyobj::ObjReaderConfig config;
  config.triangulate = false;  // a quad in a tissue mesh is an authoring error, not something to guess about
  config.vertex_color = false;
  tinyobj::ObjReader reader;
  if (!reader.ParseFromFile(path, config)) {
    throw InputError(path, "cannot read OBJ: " + (reader.Error().empty() ? std::string("unknown error") : reader.Error()));
  }
  const tinyobj::attrib_t& attrib = reader.GetAttrib();
  TriangleMesh mesh;
  const std::size_t nv = attrib.vertices.size() / 3;
  mesh.vertices.resize(3, static_cast<Eigen::Index>(nv));
  for (std::size_t i = 0; i < nv; ++i) {
    mesh.vertices.col(static_cast<Eigen::Index>(i)) =
        Vec3(attrib.vertices[3 * i], attrib.vertices[3 * i + 1], attrib.vertices[3 * i + 2]);
  }
  for (const tinyobj::shape_t& shape : reader.GetShapes()) {
    std::size_t offset = 0;
    for (std::size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f) {
      const int corners = shape.mesh.num_face_vertices[f];
      if (corners != 3) {
        throw InputError(path + ": face " + std::to_string(mesh.triangles.size()),
                         "has " + std::to_string(corners) + " corners; only triangles are accepted");
      }
      mesh.triangles.push_back({shape.mesh.indices[offset].vertex_index, shape.mesh.indices[offset + 1].vertex_index,
                                shape.mesh.indices[offset + 2].vertex_index});
      offset += 3;
    }
  }
  return mesh;
}

void saveObj(const std::string& path, const Points3& vertices, const std::vector<Triangle>& triangles) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (!file) throw InputError(path, "cannot open for writing");
  std::fprintf(file, "# sutura mesh, metres, %d vertices, %d triangles\n", static_cast<int>(vertices.cols()),
               static_cast<int>(triangles.size()));
  for (Eigen::Index i = 0; i < vertices.cols(); ++i) {
    std::fprintf(file, "v %.17g %.17g %.17g\n", vertices(0, i), vertices(1, i), vertices(2, i));
  }
  for (const Triangle& t : triangles) std::fprintf(file, "f %d %d %d\n", t[0] + 1, t[1] + 1, t[2] + 1);
  if (std::fclose(file) != 0) throw InputError(path, "write failed");
}

Points3 AxialStretch::apply(const Points3& p) const {
  Points3 out = p;
  for (Eigen::Index i = 0; i < p.cols(); ++i) out.col(i) = apply(Vec3(p.col(i)));
  return out;
}

AxialStretch axialStretch(const TriangleMesh& mesh, double lambda) {
  if (!std::isfinite(lambda) || lambda < 0.5 || lambda > 1.5)
    throw InputError("prestretch", "axial stretch factor must be in [0.5, 1.5] (1: none), got " + std::to_string(lambda));
  AxialStretch s;
  s.lambda = lambda;
  if (mesh.vertices.cols() == 0) return s;
  const Vec3 lo = mesh.vertices.rowwise().minCoeff(), hi = mesh.vertices.rowwise().maxCoeff();
  Eigen::Index axis = 0;
  (hi - lo).maxCoeff(&axis);
  s.axis = Vec3::Unit(axis);
  s.centre = 0.5 * (lo[axis] + hi[axis]);
  return s;
}

}  // namespace sutura::tissue
