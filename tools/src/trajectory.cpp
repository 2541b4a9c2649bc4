#include <sutura/tools/trajectory.hpp>

#include "validation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sutura::tools {

Pose checkedPose(const Pose& X_WT, const std::string& where) {
  detail::requireFinite(X_WT.p_WT, where + ".p_WT");
  const Eigen::Vector4d q = X_WT.R_WT.coeffs();
  if (!q.allFinite()) {
    throw InputError(where + ".R_WT", "quaternion must be finite, got (" + detail::formatValue(q.x()) + ", " +
                                          detail::formatValue(q.y()) + ", " + detail::formatValue(q.z()) + ", " +
                                          detail::formatValue(q.w()) + ")");
  }
  // Devices hand over quaternions that drift from unit length by rounding; a
  // larger error means the pose was not a rotation at all.
  const double norm = q.norm();
  if (std::abs(norm - 1.0) > 1.0e-6) {
    throw InputError(where + ".R_WT", "quaternion must be unit (within 1e-6), got norm " + detail::formatValue(norm));
  }
  Pose X = X_WT;
  // Renormalise only what rounding cannot explain, so that a pose that is
  // already unit (a key, a slerp result) passes through bit for bit.
  if (std::abs(norm - 1.0) > 8.0 * std::numeric_limits<double>::epsilon()) X.R_WT.normalize();
  return X;
}

Pose interpolate(const Pose& X0, const Pose& X1, double s) {
  // The end points are returned as given so that a trajectory passes through
  // its keys exactly, not to within slerp's rounding.
  if (s <= 0.0) return X0;
  if (s >= 1.0) return X1;
  Pose X;
  X.p_WT = (1.0 - s) * X0.p_WT + s * X1.p_WT;
  X.R_WT = X0.R_WT.slerp(s, X1.R_WT);  // Eigen's slerp takes the shorter arc
  return X;
}

Trajectory::Trajectory(std::vector<Keyframe> keys) : keys_(std::move(keys)) {
  if (keys_.empty()) throw InputError("Trajectory::keys", "needs at least one keyframe, got 0");
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    const std::string where = "Trajectory::keys[" + std::to_string(i) + "]";
    detail::requireFinite(keys_[i].time, where + ".time");
    keys_[i].X_WT = checkedPose(keys_[i].X_WT, where + ".X_WT");
    if (i > 0 && !(keys_[i].time > keys_[i - 1].time)) {
      throw InputError(where + ".time", "times must strictly increase, got " + detail::formatValue(keys_[i].time) +
                                            " after " + detail::formatValue(keys_[i - 1].time));
    }
  }
}

Pose Trajectory::sample(double t) const {
  detail::requireFinite(t, "Trajectory::sample(t)");
  if (t <= keys_.front().time) return keys_.front().X_WT;
  if (t >= keys_.back().time) return keys_.back().X_WT;
  // First key strictly after t; the segment is [i - 1, i].
  const auto after = std::upper_bound(keys_.begin(), keys_.end(), t,
                                      [](double time, const Keyframe& key) { return time < key.time; });
  const Keyframe& k1 = *after;
  const Keyframe& k0 = *(after - 1);
  if (t == k0.time) return k0.X_WT;
  const double s = (t - k0.time) / (k1.time - k0.time);
  return interpolate(k0.X_WT, k1.X_WT, s);
}

}  // namespace sutura::tools
