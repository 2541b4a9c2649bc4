// Sphere against one triangle: exact distance, witness points, normal and depth.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

namespace sutura::collision {

// With q the closest point of the triangle to the centre c:
//   signed_distance = |c - q| - radius, normal_W = (c - q) / |c - q|.
// Depth is then the exact minimum translation of the sphere that separates it
// from the (convex, two-sided) triangle. When c lies on the triangle (|c - q| at
// rounding level) the direction is undefined; by convention normal_W = +n (front)
// and depth = radius, which is still a minimum translation.
// @throws InputError on a non-finite centre, a negative or non-finite radius, a
//         non-finite or zero-area triangle. A zero radius is a point query.
TriangleContact sphereTriangle(const Sphere& sphere, const TriangleGeom& triangle);

}  // namespace sutura::collision
