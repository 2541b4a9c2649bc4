// Box against one triangle: separating axes for overlap, exact feature-pair
// distance when apart, exact penetration depth and normal when overlapping.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

namespace sutura::collision {

// Separated: signed_distance = exact distance, the minimum over the box-vertex /
//   triangle, triangle-vertex / box and box-edge / triangle-edge pairs.
// Overlapping or touching: depth = the smallest overlap over the axes n, the
//   three box axes, the nine box-edge x triangle-edge crosses (and n x e_k, which
//   cannot be smaller but costs nothing): for two convex polytopes the minimum over
//   the Minkowski difference's facet normals is the exact minimum translation.
//   Ties prefer the earlier axis, +n first. Witness points are the touching pair
//   after translating the box by depth * normal_W, shifted back.
// Zero half extents are allowed (a plate, a segment or a point).
// @throws InputError on a non-finite pose, a rotation quaternion whose norm is off
//         1 by more than 1e-9, negative or non-finite half extents, or a non-finite
//         or zero-area triangle.
TriangleContact boxTriangle(const Box& box, const TriangleGeom& triangle);

}  // namespace sutura::collision
