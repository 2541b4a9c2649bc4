#include "detail_patches.hpp"

#include <algorithm>

namespace sutura::collision::detail {

namespace {

void split(const std::vector<Vec3>& centroid, std::vector<int>::iterator first, std::vector<int>::iterator last,
           int max_per_group, std::vector<std::vector<int>>& out) {
  const auto n = last - first;
  if (n <= max_per_group) {
    if (n > 0) out.emplace_back(first, last);
    return;
  }
  Vec3 lo = centroid[*first], hi = lo;
  for (auto it = first; it != last; ++it) {
    lo = lo.cwiseMin(centroid[*it]);
    hi = hi.cwiseMax(centroid[*it]);
  }
  int axis;
  (hi - lo).maxCoeff(&axis);
  const auto mid = first + n / 2;
  std::nth_element(first, mid, last, [&](int a, int b) {
    const double ca = centroid[a][axis], cb = centroid[b][axis];
    return ca != cb ? ca < cb : a < b;
  });
  split(centroid, first, mid, max_per_group, out);
  split(centroid, mid, last, max_per_group, out);
}

}  // namespace

std::vector<std::vector<int>> clusterTriangles(const Points3& p_WV, const std::vector<Triangle>& triangles,
                                               const std::vector<int>& subset, int max_per_group) {
  std::vector<Vec3> centroid(triangles.size(), Vec3::Zero());
  for (int t : subset) {
    centroid[t] = (p_WV.col(triangles[t][0]) + p_WV.col(triangles[t][1]) + p_WV.col(triangles[t][2])) / 3.0;
  }
  std::vector<int> ids = subset;
  std::vector<std::vector<int>> out;
  split(centroid, ids.begin(), ids.end(), max_per_group, out);
  return out;
}

}  // namespace sutura::collision::detail
