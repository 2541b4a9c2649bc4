// Private input checks and rounding tolerances shared by the contact kernels.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/point_triangle.hpp>
#include <sutura/collision/shapes.hpp>

#include <initializer_list>
#include <string>

namespace sutura::collision::detail {

void checkFinite(const Vec3& p, const char* where);
void checkRadius(double radius, const char* where);
// Finite pose, unit quaternion (to 1e-9), finite half extents >= 0.
void checkBox(const Box& box);
// A posed shape's own checks (centre, ends, radius; the box's pose and extents),
// run before any cull so a bad shape never passes because no triangle was near.
void checkShape(const Sphere& s);
void checkShape(const Capsule& c);
inline void checkShape(const Box& b) { checkBox(b); }
// Finite vertices and |AB x AC| >= 1e-14 |longest edge|^2. Returns the unit normal.
Vec3 checkTriangle(const TriangleGeom& triangle);
// closestPointOnTriangle without its checks, for callers that ran them once for many
// queries: p_WP finite, the triangle passed checkTriangle, n its unit normal.
PointTriangleResult closestPointOnCheckedTriangle(const Vec3& p_WP, const TriangleGeom& triangle, const Vec3& n);

// Absolute rounding tolerance (m) for "is this distance zero?" decisions: 64 ulp of
// the largest coordinate or length involved. At 0.1 m that is ~1.4e-15 m, three
// orders below the contact-accuracy target, so it never decides a real contact.
double roundingTolerance(std::initializer_list<double> magnitudes);
double magnitude(const TriangleGeom& triangle);

// Side from the unnormalised triangle-to-shape gap vector (separated cases): its
// height over the plane decides, with a length tolerance, because the normalised
// direction of a micrometre gap carries 1e-10 of rounding.
Side sideOfGap(const Vec3& gap_W, const Vec3& n_triangle, double tolerance);
// Side from an exact axis direction (penetration cases): kSideTolerance on the dot.
Side sideOf(const Vec3& normal_W, const Vec3& n_triangle);

// The region of a point known to lie on the triangle, from its barycentric
// coordinates: a coordinate below `zero` (1e-12 by default; 1e-15 m on a 1 mm
// edge) counts as zero, so a touching point on an edge reports that edge.
TriangleRegion regionOf(const Vec3& barycentric, double zero = 1e-12);

}  // namespace sutura::collision::detail
