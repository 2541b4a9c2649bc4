// The contact record collision passes forward to tissue, and the per-pair result
// the exact kernels return. Plain data: no Bullet or FCL type, no pointers.
//
// Conventions (see docs/contact.md for the per-pair depth definitions):
// - Units are metres. Frames follow Drake: p_WQ is point Q in world W.
// - A triangle is a two-sided, zero-thickness convex polygon A, B, C, counter-
//   clockwise seen from outside; its outward normal is n = (B - A) x (C - A) / |...|.
// - normal_W is a unit vector pointing from the triangle toward the shape: moving
//   the shape by depth * normal_W (triangle held fixed) makes them just touch.
// - signed_distance > 0: separated by that gap; < 0: penetrating, depth = -signed_distance.
#pragma once

#include <sutura/core/types.hpp>

#include <cstdint>

namespace sutura::collision {

// Which Voronoi region of the triangle the closest point lies in. Edge k joins
// the vertices named; e.g. kEdgeAB is the edge from A to B.
enum class TriangleRegion : std::uint8_t {
  kFace,
  kEdgeAB,
  kEdgeBC,
  kEdgeCA,
  kVertexA,
  kVertexB,
  kVertexC,
};
const char* toString(TriangleRegion region);

// Side of the triangle the shape is on, relative to its outward normal n: kBack
// when the contact direction points below the plane, kFront otherwise. In-plane
// contacts (edge or vertex regions level with the plane, up to rounding) count as
// front. Separated: decided by the gap vector's height, n . (p_core - p_WT), with a
// rounding-level length tolerance; penetrating: by normal_W . n < -kSideTolerance.
// A needle inside a vessel's lumen touches the wall from the back.
enum class Side : std::uint8_t { kFront, kBack };
const char* toString(Side side);
inline constexpr double kSideTolerance = 1e-12;  // on a unit-vector dot product

// What an exact shape-triangle kernel returns.
struct TriangleContact {
  double signed_distance = 0.0;     // m; > 0 gap, < 0 penetration (depth = -signed_distance)
  Vec3 p_WT = Vec3::Zero();         // witness point on the triangle
  Vec3 p_WS = Vec3::Zero();         // witness point on the shape's surface
  Vec3 normal_W = Vec3::UnitZ();    // unit, from the triangle toward the shape
  Vec3 barycentric = Vec3::Zero();  // of p_WT: p_WT = b0 A + b1 B + b2 C, each in [0, 1], sum 1
  TriangleRegion region = TriangleRegion::kFace;  // region of p_WT
  Side side = Side::kFront;

  double depth() const { return -signed_distance; }
};

// One contact between a tool shape and a tissue triangle, passed forward to tissue.
struct Contact {
  int id = -1;            // index of this contact in the query's output
  // CollisionWorld only (-1 elsewhere): the same value step after step while this
  // (tool feature, triangle) pair stays within the margin, a new one when it
  // starts again; friction and sticking key on it. Follows a cut's remap for
  // triangles the cut left unchanged.
  std::int64_t persistent_id = -1;
  int tool_feature = -1;  // which of the tool's shapes (caller's numbering)
  int triangle = -1;      // index into the mesh's triangle list
  Vec3 barycentric = Vec3::Zero();  // of point_W in that triangle
  Vec3 point_W = Vec3::Zero();        // m, on the triangle
  Vec3 point_shape_W = Vec3::Zero();  // m, on the shape's surface
  Vec3 normal_W = Vec3::UnitZ();      // unit, from the triangle toward the shape
  double depth = 0.0;  // m, penetration depth; negative means a gap of -depth (within the margin)
  TriangleRegion region = TriangleRegion::kFace;
  Side side = Side::kFront;
};

// The Contact record of one kernel result: the one conversion brute force and
// the pipeline share, so their contacts stay field-for-field identical.
Contact makeContact(const TriangleContact& c, int id, int tool_feature, int triangle);

}  // namespace sutura::collision
