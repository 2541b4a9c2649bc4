#include <sutura/tissue/contact_response.hpp>

#include <algorithm>
#include <cmath>
#include <map>

namespace sutura::tissue {

void validate(const ContactResponseDef& def, const std::string& where) {
  if (!std::isfinite(def.stiffness) || !(def.stiffness > 0))
    throw InputError(where + ".stiffness", "must be finite and > 0, got " + std::to_string(def.stiffness) + " N/m");
  if (!std::isfinite(def.damping) || def.damping < 0)
    throw InputError(where + ".damping", "must be finite and >= 0, got " + std::to_string(def.damping) + " N s/m");
}

const char* toString(ContactMode mode) { return mode == ContactMode::kImplicit ? "implicit" : "lagged"; }

ContactMode contactModeFromString(const std::string& name, const std::string& where) {
  if (name == "lagged") return ContactMode::kLagged;
  if (name == "implicit") return ContactMode::kImplicit;
  throw InputError(where, "unknown contact mode \"" + name + "\" (lagged, implicit)");
}

namespace {

struct Group {
  double deepest = 0.0, depth_sum = 0.0;
};

// Per feature: deepest penetration and the sum of positive depths. A map keeps
// the order deterministic; features are few (a handful of shapes per tool).
std::map<int, Group> groupByFeature(std::span<const collision::Contact> contacts) {
  std::map<int, Group> groups;
  for (const collision::Contact& c : contacts) {
    if (!(c.depth > 0.0)) continue;
    Group& g = groups[c.tool_feature];
    g.deepest = std::max(g.deepest, c.depth);
    g.depth_sum += c.depth;
  }
  return groups;
}

const Triangle& checkedTriangle(std::span<const collision::Contact> contacts, std::size_t k,
                                const std::vector<Triangle>& triangles, Eigen::Index node_count) {
  const collision::Contact& c = contacts[k];
  if (c.triangle < 0 || c.triangle >= static_cast<int>(triangles.size()))
    throw InputError("contacts[" + std::to_string(k) + "].triangle", "out of range: " + std::to_string(c.triangle));
  const Triangle& t = triangles[c.triangle];
  for (int i : t) {
    if (i < 0 || i >= node_count) throw InputError("triangle " + std::to_string(c.triangle), "vertex " + std::to_string(i) + " out of range");
  }
  return t;
}

}  // namespace

void contactSprings(const ContactResponseDef& def, std::span<const collision::Contact> contacts,
                    const std::vector<Triangle>& triangles, const Points3& x0, std::vector<ContactSpring>& out) {
  out.clear();
  const std::map<int, Group> groups = groupByFeature(contacts);
  for (std::size_t k = 0; k < contacts.size(); ++k) {
    const collision::Contact& c = contacts[k];
    if (!(c.depth > 0.0)) continue;
    const Triangle& t = checkedTriangle(contacts, k, triangles, x0.cols());
    const Group& g = groups.at(c.tool_feature);
    ContactSpring sp;
    sp.nodes = {t[0], t[1], t[2], -1};  // a triangle point: the fourth slot unused
    sp.weights = {c.barycentric[0], c.barycentric[1], c.barycentric[2]};
    sp.normal_W = c.normal_W;
    sp.stiffness = def.stiffness * c.depth / g.depth_sum;
    const Vec3 p0 = c.barycentric[0] * x0.col(t[0]) + c.barycentric[1] * x0.col(t[1]) + c.barycentric[2] * x0.col(t[2]);
    sp.offset = g.deepest - c.normal_W.dot(p0);
    out.push_back(sp);
  }
}

ContactResponse springForces(std::span<const ContactSpring> springs, std::span<const int> tool_feature,
                             const Points3& x) {
  if (tool_feature.size() != springs.size()) throw InputError("springForces.tool_feature", "needs one entry per spring");
  ContactResponse out;
  for (std::size_t k = 0; k < springs.size(); ++k) {
    const ContactSpring& sp = springs[k];
    // What the solve applied (the active set is frozen for the step), so the
    // readout balances the tissue exactly; a contact separating within the
    // step may read slightly negative.
    const double magnitude = sp.force(x);
    ContactForce cf;
    cf.contact = static_cast<int>(k);
    cf.tool_feature = tool_feature[k];
    cf.force_W = -magnitude * sp.normal_W;
    cf.point_W = sp.point(x);
    cf.stiffness_W = sp.stiffness * (sp.normal_W * sp.normal_W.transpose());
    out.reaction_W += cf.force_W;
    out.forces.push_back(cf);
  }
  return out;
}

ContactResponse applyContacts(const ContactResponseDef& def, std::span<const collision::Contact> contacts,
                              const std::vector<Triangle>& triangles, const Points3& v, Points3& f) {
  ContactResponse out;
  std::map<int, Group> groups = groupByFeature(contacts);
  const bool damped = def.damping > 0.0;
  for (std::size_t k = 0; k < contacts.size(); ++k) {
    const collision::Contact& c = contacts[k];
    if (!(c.depth > 0.0)) continue;
    const Triangle& t = checkedTriangle(contacts, k, triangles, f.cols());
    const Group& g = groups[c.tool_feature];
    const double weight = c.depth / g.depth_sum;
    double magnitude = c.depth > 0 ? def.stiffness * g.deepest : 0.0;
    if (damped) {
      if (v.cols() != f.cols()) throw InputError("applyContacts.v", "velocities needed for damping, wrong size");
      const Vec3 v_point = c.barycentric[0] * v.col(t[0]) + c.barycentric[1] * v.col(t[1]) + c.barycentric[2] * v.col(t[2]);
      magnitude += def.damping * c.normal_W.dot(v_point);
    }
    magnitude = std::max(0.0, weight * magnitude);  // a penalty pushes, never pulls
    if (magnitude == 0.0) continue;
    ContactForce cf;
    cf.contact = static_cast<int>(k);
    cf.tool_feature = c.tool_feature;
    cf.force_W = -magnitude * c.normal_W;  // the triangle is pushed away from the shape
    cf.point_W = c.point_W;
    cf.stiffness_W = (def.stiffness * weight) * (c.normal_W * c.normal_W.transpose());
    for (int j = 0; j < 3; ++j) f.col(t[j]) += c.barycentric[j] * cf.force_W;
    out.reaction_W += cf.force_W;
    out.forces.push_back(cf);
  }
  return out;
}

}  // namespace sutura::tissue
