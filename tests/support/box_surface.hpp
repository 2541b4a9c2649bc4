// A closed box surface for contact tests (header-only, no module dependency):
// m x m quads per face, two triangles each, centred at c with half extents h,
// counter-clockwise seen from outside. Vertices are shared along edges, so the
// box is one connected component; they are numbered in first-visit order.
#pragma once

#include <sutura/core/types.hpp>

#include <map>
#include <tuple>
#include <utility>
#include <vector>

namespace sutura::test {

struct BoxSurface {
  Points3 x;
  std::vector<Triangle> triangles;
};

inline BoxSurface boxSurface(const Vec3& c, const Vec3& h, int m) {
  BoxSurface s;
  std::map<std::tuple<int, int, int>, int> index;
  std::vector<Vec3> points;
  auto vertex = [&](int i, int j, int k) {
    auto [it, fresh] = index.try_emplace({i, j, k}, static_cast<int>(points.size()));
    if (fresh) points.push_back(c + Vec3((2.0 * i / m - 1) * h.x(), (2.0 * j / m - 1) * h.y(), (2.0 * k / m - 1) * h.z()));
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis) {
    for (int end : {0, m}) {
      const Vec3 outward = (end == 0 ? -1.0 : 1.0) * Vec3::Unit(axis);
      for (int a = 0; a < m; ++a) {
        for (int b = 0; b < m; ++b) {
          auto at = [&](int u, int v) {
            int ijk[3];
            ijk[axis] = end;
            ijk[(axis + 1) % 3] = u;
            ijk[(axis + 2) % 3] = v;
            return vertex(ijk[0], ijk[1], ijk[2]);
          };
          const int q[4] = {at(a, b), at(a + 1, b), at(a + 1, b + 1), at(a, b + 1)};
          for (Triangle t : {Triangle{q[0], q[1], q[2]}, Triangle{q[0], q[2], q[3]}}) {
            const Vec3 n = (points[t[1]] - points[t[0]]).cross(points[t[2]] - points[t[0]]);
            if (n.dot(outward) < 0) std::swap(t[1], t[2]);  // the (u, v) order is not always right-handed
            s.triangles.push_back(t);
          }
        }
      }
    }
  }
  s.x.resize(3, static_cast<Eigen::Index>(points.size()));
  for (std::size_t i = 0; i < points.size(); ++i) s.x.col(static_cast<Eigen::Index>(i)) = points[i];
  return s;
}

}  // namespace sutura::test
