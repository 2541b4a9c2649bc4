// Private: exact ray (segment) entry into a posed box or capsule.
#pragma once

#include <sutura/collision/shapes.hpp>

#include <optional>

namespace sutura::tools::detail {

struct RayEntry {
  double fraction = 0.0;  // t in [0, 1] along p_WFrom + t (p_WTo - p_WFrom)
  Vec3 normal_W = Vec3::Zero();
};

// Entry of the segment into the shape; none if it misses or starts inside.
std::optional<RayEntry> rayEntry(const Vec3& p_WFrom, const Vec3& p_WTo, const collision::Box& box);
std::optional<RayEntry> rayEntry(const Vec3& p_WFrom, const Vec3& p_WTo, const collision::Capsule& capsule);

}  // namespace sutura::tools::detail
