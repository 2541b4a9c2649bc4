// Private: grouping triangles into spatially compact patches for the broad phase.
#pragma once

#include <sutura/core/types.hpp>

#include <vector>

namespace sutura::collision::detail {

// Splits `subset` (triangle ids) at the median centroid along the longest axis of the
// centroids' box, recursively, until every group has at most max_per_group triangles
// (so groups hold between max/2 and max, save for tiny inputs). Ties are broken by
// triangle id, so the grouping is deterministic. Groups come in depth-first order,
// which keeps neighbouring groups close in the list.
std::vector<std::vector<int>> clusterTriangles(const Points3& p_WV, const std::vector<Triangle>& triangles,
                                               const std::vector<int>& subset, int max_per_group);

}  // namespace sutura::collision::detail
