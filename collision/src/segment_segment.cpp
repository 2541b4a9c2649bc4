#include <sutura/collision/segment_segment.hpp>

#include <algorithm>

namespace sutura::collision {

namespace {
double clamp01(double x) { return std::clamp(x, 0.0, 1.0); }
}  // namespace

SegmentSegmentResult closestPointsSegmentSegment(const Vec3& p_WA1, const Vec3& p_WB1,
                                                 const Vec3& p_WA2, const Vec3& p_WB2) {
  const Vec3 d1 = p_WB1 - p_WA1;
  const Vec3 d2 = p_WB2 - p_WA2;
  const Vec3 r = p_WA1 - p_WA2;
  const double a = d1.squaredNorm();
  const double e = d2.squaredNorm();
  const double f = d2.dot(r);
  constexpr double kPoint2 = kPointSegmentLength * kPointSegmentLength;

  double s = 0.0;
  double t = 0.0;
  if (a <= kPoint2 && e <= kPoint2) {
    // Both points.
  } else if (a <= kPoint2) {
    t = clamp01(f / e);
  } else {
    const double c = d1.dot(r);
    if (e <= kPoint2) {
      s = clamp01(-c / a);
    } else {
      const double b = d1.dot(d2);
      const double denom = a * e - b * b;  // = a e sin^2(angle)
      // Below ~1e-7 rad the unclamped s carries a relative error eps / angle^2
      // of order one, so treat the pair as parallel and start from s = 0.
      if (denom > 1e-14 * a * e) s = clamp01((b * f - c * e) / denom);
      t = (b * s + f) / e;
      if (t < 0.0) {
        t = 0.0;
        s = clamp01(-c / a);
      } else if (t > 1.0) {
        t = 1.0;
        s = clamp01((b - c) / a);
      }
    }
  }
  SegmentSegmentResult result;
  result.s = s;
  result.t = t;
  result.p_W1 = p_WA1 + s * d1;
  result.p_W2 = p_WA2 + t * d2;
  result.distance = (result.p_W1 - result.p_W2).norm();
  return result;
}

}  // namespace sutura::collision
