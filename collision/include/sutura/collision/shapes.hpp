// Rigid primitive shapes as plain geometry, posed in the world frame.
// Units: metres. These are what tools hand to collision and what the
// contact kernels take; no Bullet or FCL type appears here.
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::collision {

// Needle tip, probe ball.
struct Sphere {
  Vec3 p_WC = Vec3::Zero();  // centre
  double radius = 0.0;
};

// Needle shaft segment, thread link: all points within `radius` of segment [p_WA, p_WB].
struct Capsule {
  Vec3 p_WA = Vec3::Zero();
  Vec3 p_WB = Vec3::Zero();
  double radius = 0.0;
};

// Scalpel blade: a box with half extents along its own axes, posed by X_WB.
struct Box {
  Pose X_WB;
  Vec3 half_extents = Vec3::Zero();
};

// A triangle as three world points, counter-clockwise seen from outside.
struct TriangleGeom {
  Vec3 p_WA, p_WB, p_WC;
};

// The cutting edge, heel A to tip B, in W.
struct EdgeSegment {
  Vec3 p_WA = Vec3::Zero();
  Vec3 p_WB = Vec3::Zero();
};

// A blade as the tissue sees it (the cutting code takes this, never a tool
// type): the cutting edge at the start and end of the step, in W.
struct BladeView {
  EdgeSegment start;
  EdgeSegment end;
  Vec3 normal_W = Vec3::UnitZ();  // blade-plane normal at the end of the step
  Vec3 p_WTip = Vec3::Zero();     // at the end of the step
};

}  // namespace sutura::collision
