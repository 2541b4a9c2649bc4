#include <sutura/tissue/vessel.hpp>

#include <cmath>
#include <numbers>

namespace sutura::tissue {

TriangleMesh makeVessel(const VesselDef& def) {
  validate(def);
  const int n = def.around, rings = def.rings;
  TriangleMesh mesh;
  mesh.vertices.resize(3, n * rings + 2);
  const double dz = def.length / (rings - 1);
  for (int r = 0; r < rings; ++r) {
    // Staggering every other ring by half a step turns each quad into two
    // near-isosceles triangles instead of two right triangles.
    const double phase = (r % 2) * 0.5;
    for (int k = 0; k < n; ++k) {
      const double angle = 2.0 * std::numbers::pi * (k + phase) / n;
      mesh.vertices.col(r * n + k) = Vec3(def.radius * std::cos(angle), def.radius * std::sin(angle), r * dz);
    }
  }
  const int apex0 = n * rings, apex1 = n * rings + 1;
  mesh.vertices.col(apex0) = Vec3(0, 0, 0);
  mesh.vertices.col(apex1) = Vec3(0, 0, def.length);

  auto id = [n](int ring, int k) { return ring * n + ((k % n) + n) % n; };
  mesh.triangles.reserve(2 * n * (rings - 1) + 2 * n);
  for (int r = 0; r + 1 < rings; ++r) {
    for (int k = 0; k < n; ++k) {
      // Counter-clockwise seen from outside: (angle increases, z increases) is
      // the outward-facing orientation for a tube around +z.
      if (r % 2 == 0) {
        // Ring r+1 is shifted by +half a step: vertex (r+1, k) sits between (r, k) and (r, k+1).
        mesh.triangles.push_back({id(r, k), id(r, k + 1), id(r + 1, k)});
        mesh.triangles.push_back({id(r, k + 1), id(r + 1, k + 1), id(r + 1, k)});
      } else {
        // Ring r is shifted: vertex (r, k) sits between (r+1, k) and (r+1, k+1).
        mesh.triangles.push_back({id(r, k), id(r + 1, k + 1), id(r + 1, k)});
        mesh.triangles.push_back({id(r, k), id(r, k + 1), id(r + 1, k + 1)});
      }
    }
  }
  // Flat caps: fans to the apexes, facing -z at z = 0 and +z at z = length.
  for (int k = 0; k < n; ++k) {
    mesh.triangles.push_back({apex0, id(0, k + 1), id(0, k)});
    mesh.triangles.push_back({apex1, id(rings - 1, k), id(rings - 1, k + 1)});
  }
  return mesh;
}

}  // namespace sutura::tissue
