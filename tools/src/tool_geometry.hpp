// Private: a tool's shapes, features and mass properties in its frame T.
#pragma once

#include <sutura/tools/needle.hpp>
#include <sutura/tools/scalpel.hpp>
#include <sutura/tools/tool_world.hpp>

#include <vector>

namespace sutura::tools::detail {

struct BoxPart {
  ToolPart part = ToolPart::kBlade;
  Pose X_TS;  // box frame S in T
  Vec3 half_extents = Vec3::Zero();
};

struct CapsulePart {
  Vec3 p_TA = Vec3::Zero(), p_TB = Vec3::Zero();
  double radius = 0.0;
};

struct ToolGeometry {
  ToolKind kind = ToolKind::kScalpel;
  std::vector<BoxPart> boxes;        // scalpel: blade, handle
  std::vector<CapsulePart> capsules;  // needle: tail to tip
  MassProperties mass;
  // Principal frame B of the body: origin at the centre of mass, axes along the
  // principal axes of inertia (right-handed). Bullet's body frame is B.
  Pose X_TB;
  Vec3 principal_moments = Vec3::Zero();  // kg m^2, about B's axes
  // Features, in T.
  Vec3 p_TTip = Vec3::Zero();
  Vec3 p_TTail = Vec3::Zero();            // needle only
  Vec3 tip_direction_T = Vec3::Zero();    // needle only
  Vec3 p_TEdgeA = Vec3::Zero(), p_TEdgeB = Vec3::Zero();  // scalpel only
  // Thinnest half dimension (blade half thickness, wire radius): every Bullet
  // threshold of the body is scaled from it.
  double smallest_feature = 0.0;
  // Radius of a sphere about T's origin enclosing the tool.
  double bounding_radius = 0.0;
};

// @pre the def is valid.
ToolGeometry scalpelGeometry(const ScalpelDef& def);
ToolGeometry needleGeometry(const NeedleDef& def);

}  // namespace sutura::tools::detail
