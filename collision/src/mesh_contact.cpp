#include <sutura/collision/mesh_contact.hpp>

#include <sutura/collision/box_triangle.hpp>
#include <sutura/collision/broad_phase.hpp>
#include <sutura/collision/capsule_triangle.hpp>
#include <sutura/collision/sphere_triangle.hpp>

#include "checks.hpp"

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

namespace sutura::collision {

namespace {

// Shapes are checked before the cull, so a bad shape never passes silently
// because no triangle was near it.
using detail::checkShape;

TriangleContact kernel(const Sphere& s, const TriangleGeom& t) { return sphereTriangle(s, t); }
TriangleContact kernel(const Capsule& c, const TriangleGeom& t) { return capsuleTriangle(c, t); }
TriangleContact kernel(const Box& b, const TriangleGeom& t) { return boxTriangle(b, t); }

template <class Shape>
std::vector<Contact> findContactsImpl(const Shape& shape, const Points3& p_WV,
                                      const std::vector<Triangle>& triangles, const MeshContactDef& def) {
  validate(def);
  checkShape(shape);
  Aabb box = boundsOf(shape);
  box.lo.array() -= def.margin;
  box.hi.array() += def.margin;

  std::vector<Contact> contacts;
  const int nv = static_cast<int>(p_WV.cols());
  for (int k = 0; k < static_cast<int>(triangles.size()); ++k) {
    const Triangle& t = triangles[k];
    for (int i : t) {
      if (i < 0 || i >= nv) {
        throw InputError("triangle " + std::to_string(k),
                         "vertex index " + std::to_string(i) + " out of range [0, " + std::to_string(nv) + ")");
      }
    }
    const TriangleGeom geom{p_WV.col(t[0]), p_WV.col(t[1]), p_WV.col(t[2])};
    const Vec3 lo = geom.p_WA.cwiseMin(geom.p_WB).cwiseMin(geom.p_WC);
    const Vec3 hi = geom.p_WA.cwiseMax(geom.p_WB).cwiseMax(geom.p_WC);
    // Non-finite vertices fail these comparisons and fall through to the kernel's check.
    if ((lo.array() > box.hi.array()).any() || (hi.array() < box.lo.array()).any()) continue;
    TriangleContact c;
    try {
      c = kernel(shape, geom);
    } catch (const InputError& e) {
      if (e.where().rfind("TriangleGeom", 0) == 0) throw InputError("triangle " + std::to_string(k), e.what());
      throw;
    }
    if (c.signed_distance > def.margin) continue;
    contacts.push_back(makeContact(c, static_cast<int>(contacts.size()), def.tool_feature, k));
  }
  return contacts;
}

}  // namespace

void validate(const MeshContactDef& def) {
  if (!std::isfinite(def.margin) || def.margin < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.margin;
    throw InputError("MeshContactDef::margin", s.str());
  }
}

std::vector<Contact> findContacts(const Sphere& shape, const Points3& p_WV, const std::vector<Triangle>& triangles,
                                  const MeshContactDef& def) {
  return findContactsImpl(shape, p_WV, triangles, def);
}
std::vector<Contact> findContacts(const Capsule& shape, const Points3& p_WV, const std::vector<Triangle>& triangles,
                                  const MeshContactDef& def) {
  return findContactsImpl(shape, p_WV, triangles, def);
}
std::vector<Contact> findContacts(const Box& shape, const Points3& p_WV, const std::vector<Triangle>& triangles,
                                  const MeshContactDef& def) {
  return findContactsImpl(shape, p_WV, triangles, def);
}

}  // namespace sutura::collision
