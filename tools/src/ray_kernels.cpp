#include "ray_kernels.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sutura::tools::detail {

std::optional<RayEntry> rayEntry(const Vec3& p_WFrom, const Vec3& p_WTo, const collision::Box& box) {
  // Slab test in the box frame B: the ray enters at the largest of the three
  // near-plane parameters and leaves at the smallest far-plane one.
  const Pose X_BW = box.X_WB.inverse();
  const Vec3 o = X_BW.apply(p_WFrom);
  const Vec3 d = X_BW.rotate(p_WTo - p_WFrom);
  const Vec3& h = box.half_extents;
  double t_enter = -std::numeric_limits<double>::infinity();
  double t_exit = std::numeric_limits<double>::infinity();
  int enter_axis = -1;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0.0) {
      if (std::abs(o[i]) > h[i]) return std::nullopt;  // parallel to and outside this slab
      continue;
    }
    double t0 = (-h[i] - o[i]) / d[i];
    double t1 = (h[i] - o[i]) / d[i];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_enter) {
      t_enter = t0;
      enter_axis = i;
    }
    t_exit = std::min(t_exit, t1);
  }
  // Starting inside (t_enter < 0) is no entry; neither is a ray that ends first.
  if (enter_axis < 0 || t_enter > t_exit || t_enter < 0.0 || t_enter > 1.0) return std::nullopt;
  Vec3 n_B = Vec3::Zero();
  n_B[enter_axis] = d[enter_axis] > 0.0 ? -1.0 : 1.0;
  return RayEntry{t_enter, box.X_WB.rotate(n_B)};
}

namespace {

// Smallest root of |m + t d|^2 = r^2 where the ray enters the sphere.
std::optional<double> sphereEntry(const Vec3& m, const Vec3& d, double r) {
  const double a = d.squaredNorm();
  const double b = m.dot(d);
  const double c = m.squaredNorm() - r * r;
  const double disc = b * b - a * c;
  if (a == 0.0 || disc < 0.0) return std::nullopt;
  return (-b - std::sqrt(disc)) / a;
}

}  // namespace

std::optional<RayEntry> rayEntry(const Vec3& p_WFrom, const Vec3& p_WTo, const collision::Capsule& capsule) {
  const Vec3 d = p_WTo - p_WFrom;
  const Vec3 axis = capsule.p_WB - capsule.p_WA;
  const double L2 = axis.squaredNorm();
  const double r = capsule.radius;
  const Vec3 m = p_WFrom - capsule.p_WA;

  // A ray starting inside the capsule does not enter it.
  const double s0 = L2 > 0.0 ? std::clamp(m.dot(axis) / L2, 0.0, 1.0) : 0.0;
  if ((m - s0 * axis).squaredNorm() < r * r) return std::nullopt;

  // The capsule is the union of a cylinder and two spheres; with the origin
  // outside all three, the first entry into the union is the first of theirs.
  double best = std::numeric_limits<double>::infinity();
  Vec3 best_n = Vec3::Zero();
  if (L2 > 0.0) {
    const Vec3 d_perp = d - (d.dot(axis) / L2) * axis;
    const Vec3 m_perp = m - (m.dot(axis) / L2) * axis;
    if (const auto t = sphereEntry(m_perp, d_perp, r)) {
      const double s = (m + *t * d).dot(axis) / L2;
      if (*t >= 0.0 && s >= 0.0 && s <= 1.0) {
        best = *t;
        best_n = (m_perp + *t * d_perp) / r;
      }
    }
  }
  for (const Vec3& c : {capsule.p_WA, capsule.p_WB}) {
    const Vec3 mc = p_WFrom - c;
    if (const auto t = sphereEntry(mc, d, r); t && *t >= 0.0 && *t < best) {
      best = *t;
      best_n = (mc + *t * d) / r;
    }
  }
  if (!(best <= 1.0)) return std::nullopt;
  return RayEntry{best, best_n.normalized()};
}

}  // namespace sutura::tools::detail
