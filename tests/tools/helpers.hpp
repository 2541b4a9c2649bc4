// Small helpers shared by the tools tests.
#pragma once

#include <sutura/tools/tool_world.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace sutura::tools::testing {

inline Pose makePose(const Vec3& p, double angle = 0.0, const Vec3& axis = Vec3::UnitZ()) {
  Pose X;
  X.p_WT = p;
  X.R_WT = Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis.normalized()));
  return X;
}

// Angle (rad) between two rotations.
inline double angleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b);
}

// Three significant digits, for RecordProperty of measured figures.
inline std::string sig3(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3g", v);
  return buffer;
}

// Runs `f` and returns the InputError's where(), failing if nothing is thrown.
template <class F>
std::string inputErrorWhere(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.where();
  }
  ADD_FAILURE() << "expected InputError";
  return {};
}

template <class F>
std::string inputErrorMessage(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected InputError";
  return {};
}

}  // namespace sutura::tools::testing
