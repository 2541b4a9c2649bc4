// Capsule against one triangle: exact distance, witness points, normal and depth.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

namespace sutura::collision {

// Separated core (segment S does not meet the triangle T): signed_distance =
//   dist(S, T) - radius along the unique closest-pair direction.
// Core meets the triangle: depth = radius + d(S, T), where d(S, T) is the exact
//   penetration depth of the segment into the triangle: the smallest overlap along
//   the candidate axes n, e_k x s, n x e_k, n x s (the facet normals of the
//   Minkowski difference of two flat polytopes, so the minimum is exact).
//   Ties prefer +n, so a capsule lying in the triangle's plane reports front.
// A segment shorter than kPointSegmentLength (1e-15 m) is a sphere at p_WA.
// @throws InputError on non-finite ends, negative or non-finite radius, or a
//         non-finite or zero-area triangle.
TriangleContact capsuleTriangle(const Capsule& capsule, const TriangleGeom& triangle);

}  // namespace sutura::collision
