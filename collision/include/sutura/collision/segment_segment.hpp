// Closest points between two segments (Ericson, Real-Time Collision Detection,
// sec. 5.1.9), including parallel and degenerate (point) segments.
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::collision {

struct SegmentSegmentResult {
  double s = 0.0;  // parameter on segment 1: p_W1 = p_WA1 + s (p_WB1 - p_WA1), in [0, 1]
  double t = 0.0;  // parameter on segment 2
  Vec3 p_W1 = Vec3::Zero();
  Vec3 p_W2 = Vec3::Zero();
  double distance = 0.0;  // m
};

// A segment shorter than kPointSegmentLength is treated as the point at its first
// end. Parallel (or within ~1e-7 rad of parallel) segments take s = 0 first, then
// clamp: one closest pair of many, with the exact distance.
// @pre finite inputs (callers validate; this is an inner kernel).
inline constexpr double kPointSegmentLength = 1e-15;  // m
SegmentSegmentResult closestPointsSegmentSegment(const Vec3& p_WA1, const Vec3& p_WB1,
                                                 const Vec3& p_WA2, const Vec3& p_WB2);

}  // namespace sutura::collision
