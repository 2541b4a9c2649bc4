// Contact response: penalty forces on the tissue from plain collision::Contact
// records (collision/contact.hpp). Tissue knows no tool type: a tool feature is
// only the integer the caller put in Contact::tool_feature.
//
// Law, per tool feature g (all contacts with the same tool_feature):
//   d_g  = max over its contacts of depth (m, > 0 penetrating),
//   w_c  = depth_c / sum of the positive depths of g   (contact weight),
//   F_c  = w_c (k_c d_g + c_c u_c), clamped to >= 0   (no adhesion),
// with u_c = normal_W . v(point) the speed of the triangle point toward the
// shape. The tissue receives -F_c normal_W at point_W, spread over the
// triangle's vertices with its barycentric weights. The feature's total is
// k_c d_g (plus damping): a point seen by several triangles (an edge or vertex
// of the mesh, or a flat patch under a sphere) is counted once, and the force
// is continuous as the shape slides across triangle edges and vertices.
// Limits: the force does not grow with the contact's extent (a blade edge lying
// along the wall pushes like a point of the same depth); friction is not modelled.
//
// How the forces enter the solve (see docs/contact.md, "Contact response"):
// they are lagged, computed from the positions at the start of the step and
// added to f_ext, so the implicit solve sees them as a dead load for that step.
// Units SI; frame W.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/core/types.hpp>
#include <sutura/tissue/integrator.hpp>

#include <span>
#include <string>
#include <vector>

namespace sutura::tissue {

enum class ContactMode {
  kLagged,    // forces from the start of the step, a dead load in the solve (any model)
  kImplicit,  // ContactSpring terms inside the implicit solve (surface model; docs/contact.md)
};
const char* toString(ContactMode mode);
ContactMode contactModeFromString(const std::string& name, const std::string& where);

struct ContactResponseDef {
  ContactMode mode = ContactMode::kLagged;
  // N/m, penalty stiffness k_c on the feature's deepest penetration. The lagged
  // penalty is a fixed-point iteration whose ratio is about k_c over the wall's
  // local stiffness under the contact (~20 N/m at mid-span of the default
  // vessel, more with the step's damping). Too soft and a thin shape sinks past
  // its own half thickness (0.2 mm for the needle wire and the blade), where the
  // minimum translation flips sideways or through the two-sided wall. 30 N/m
  // keeps a 1 ms implicit step stable and settled (tests/engine/test_tools_contact.cpp).
  double stiffness = 30.0;
  // N s/m, damping c_c on the triangle point's normal speed toward the shape.
  double damping = 0.0;
};
// @throws InputError("<where>.stiffness", ...) for non-finite or non-positive
// stiffness, non-finite or negative damping.
void validate(const ContactResponseDef& def, const std::string& where = "ContactResponseDef");

// The force one contact puts on the tissue.
struct ContactForce {
  int contact = -1;       // index into the contacts given
  int tool_feature = -1;  // copied from the contact
  Vec3 force_W = Vec3::Zero();  // N, on the tissue, at point_W; -force_W acts on the tool
  Vec3 point_W = Vec3::Zero();  // m, on the triangle
  // N/m, d(force on the tool)/d(tool displacement) = -k_c w_c n n^T, given as the
  // positive K of tools::ExternalLoad::stiffness_W (k_c w_c n n^T).
  Mat3 stiffness_W = Mat3::Zero();
  // N s/m, d(force on the tool)/d(tool velocity), as tools::ExternalLoad::damping_W
  // (zero for contacts; a needle's friction in its punctures carries one).
  Mat3 damping_W = Mat3::Zero();
};

struct ContactResponse {
  std::vector<ContactForce> forces;  // one per contact that pushes (F_c > 0)
  Vec3 reaction_W = Vec3::Zero();    // N, total force on the tissue: the tools receive -reaction_W
};

// Adds the contact forces to f (3 x n, the tissue's f_ext or a scratch array)
// and returns them. `v` (3 x n, m/s) is used only when damping > 0; it may be
// empty otherwise. Contacts with depth <= 0 (a gap within the margin) push nothing.
// @throws InputError on a triangle index out of range or a vertex index out of f's range.
ContactResponse applyContacts(const ContactResponseDef& def, std::span<const collision::Contact> contacts,
                              const std::vector<Triangle>& triangles, const Points3& v, Points3& f);

// The same law as applyContacts in implicit form: contact c becomes a
// ContactSpring of stiffness k_c w_c whose gap is d_g + n_c . (p_c(x) - p_c(x0)),
// with x0 the positions the contacts were found at. At x0 its force is
// applyContacts' (without damping); as the tissue moves within the step the
// force follows, and the solve sees the stiffness k_c w_c n n^T.
// Replaces `out`. @throws InputError as applyContacts.
void contactSprings(const ContactResponseDef& def, std::span<const collision::Contact> contacts,
                    const std::vector<Triangle>& triangles, const Points3& x0, std::vector<ContactSpring>& out);

// The forces the springs exert at x (after the solve), for readouts and the
// tools' reaction; `contact` indexes the springs, which contactSprings makes
// one per pushing contact in order (ContactForce::contact is the spring's index).
ContactResponse springForces(std::span<const ContactSpring> springs, std::span<const int> tool_feature,
                             const Points3& x);

}  // namespace sutura::tissue
