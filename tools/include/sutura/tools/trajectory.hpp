// Scripted tool motion: keyframes (time, pose) played back with linear
// interpolation of position and spherical-linear interpolation (slerp) of
// rotation. Units: seconds and metres; poses are X_WT (tool frame T in world W).
#pragma once

#include <sutura/core/types.hpp>

#include <vector>

namespace sutura::tools {

struct Keyframe {
  double time = 0.0;  // s
  Pose X_WT;          // pose of the tool frame at `time`
};

// Interpolates between two poses: p = (1 - s) p0 + s p1, R = slerp(R0, R1, s)
// along the shorter arc (q and -q are the same rotation). s = 0 and s = 1
// return X0 and X1 exactly.
// @pre s in [0, 1], both poses finite with unit quaternions.
Pose interpolate(const Pose& X0, const Pose& X1, double s);

// A validated, time-ordered list of keyframes.
class Trajectory {
 public:
  // @throws InputError naming "Trajectory::keys[i].time" / ".X_WT" when a key is
  // non-finite, times do not strictly increase, a quaternion is not unit
  // (|q| - 1 > 1e-6; within that it is renormalised), or the list is empty.
  explicit Trajectory(std::vector<Keyframe> keys);

  // Pose at time t. Before the first key it holds the first pose, after the
  // last it holds the last pose (a tool stays where the script left it); at a
  // key's time it returns that key's pose bit for bit.
  // @throws InputError if t is not finite.
  Pose sample(double t) const;

  double startTime() const { return keys_.front().time; }
  double endTime() const { return keys_.back().time; }
  const std::vector<Keyframe>& keys() const { return keys_; }

 private:
  std::vector<Keyframe> keys_;
};

// Checks a pose given as user input (target, keyframe, initial pose): finite
// position and rotation, unit quaternion within 1e-6. Returns it renormalised.
// @throws InputError(where, ...) otherwise.
Pose checkedPose(const Pose& X_WT, const std::string& where);

}  // namespace sutura::tools
