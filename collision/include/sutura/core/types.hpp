// Small shared types at the bottom of the module ladder: every module may include this.
// Conventions: SI units (metres, kilograms, seconds, newtons); geometry is millimetre
// sized but always expressed in metres. Triangles are counter-clockwise seen from
// outside, so normals point out of the tissue. Frame-explicit names follow Drake:
// p_WQ is point Q in world W, X_WT is the pose of frame T in W.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace sutura {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Points3 = Eigen::Matrix3Xd;  // one column per point
using Triangle = std::array<int, 3>;

// A rigid pose X_WT: p_WT is the origin of T in W, R_WT its orientation.
struct Pose {
  Eigen::Quaterniond R_WT = Eigen::Quaterniond::Identity();
  Vec3 p_WT = Vec3::Zero();

  Vec3 apply(const Vec3& p_TQ) const { return R_WT * p_TQ + p_WT; }
  Vec3 rotate(const Vec3& v_T) const { return R_WT * v_T; }
  Pose inverse() const {
    Pose X;
    X.R_WT = R_WT.conjugate();
    X.p_WT = -(X.R_WT * p_WT);
    return X;
  }
  Pose operator*(const Pose& X_TU) const {
    Pose X;
    X.R_WT = R_WT * X_TU.R_WT;
    X.p_WT = apply(X_TU.p_WT);
    return X;
  }
  bool isFinite() const { return p_WT.allFinite() && R_WT.coeffs().allFinite(); }
};

// Bad user input: a scene field, a def struct member or a mesh element. `where` names
// it (a JSON pointer such as "/tissue/material/youngs_modulus", a def member such as
// "TissueDef::time_step", or "triangle 17"); what() carries "where: message"
// (just the message when where is empty: the whole document is at fault).
class InputError : public std::runtime_error {
 public:
  InputError(std::string where, const std::string& message)
      : std::runtime_error(where.empty() ? message : where + ": " + message), where_(std::move(where)) {}
  const std::string& where() const { return where_; }

 private:
  std::string where_;
};

// What happened during a step, passed forward as plain data.
enum class EventKind : std::uint8_t {
  kInstability,       // non-finite state or runaway motion; the step was rolled back
  kSolverNotConverged,  // implicit solve stopped at its iteration limit
  kRegionCreated,     // localization region grown around a load or contact
  kRegionReleased,    // localization region released after settling
  kRegionRebuilt,     // region re-ordered / refactored
  kSurfaceTension,    // an interaction entered its surface-tension phase
  kFracture,          // tension exceeded K: incision made
  kFriction,          // blade moving inside its own cut
  kExit,              // tool left the tissue
  kPiercing,          // needle tip exceeded the piercing threshold
  kSliding,           // suture started sliding through a puncture
  kConstraintHandover,  // a puncture's constraint passed to the next suture node
  kKnotSeated,        // the knot reached a puncture
  kTopologyChanged,   // mesh edited; a remap table was produced
  kToolReleased,      // the hand let go of a tool: it moves freely
  kToolGrasped,       // the hand took a tool (again) where it was
  kPeriodTwo,         // the simulated tissue alternates step to step (a period-2 cycle, not motion)
};

const char* toString(EventKind kind);

struct Event {
  double time = 0.0;  // s, simulated
  EventKind kind = EventKind::kInstability;
  int where = -1;     // vertex, triangle, region or puncture id, by kind (-1: none)
  Vec3 point_W = Vec3::Zero();  // m
  Vec3 force_W = Vec3::Zero();  // N
  std::string detail;           // human-readable, e.g. which check failed
};

}  // namespace sutura
