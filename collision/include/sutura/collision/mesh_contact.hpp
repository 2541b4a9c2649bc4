// Shape against a triangle mesh: every triangle within a margin, as Contact records.
// Brute force over the triangles with an axis-aligned box cull; a broad phase can
// hand it a candidate list instead.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

#include <vector>

namespace sutura::collision {

struct MeshContactDef {
  int tool_feature = 0;  // copied into every Contact
  double margin = 0.0;   // m; report triangles with signed distance <= margin (>= 0)
};
void validate(const MeshContactDef& def);  // throws InputError naming the field

// p_WV: mesh vertices (one column each, m); triangles: counter-clockwise from outside.
// Contacts come in triangle order; Contact::id is the position in the output.
// @throws InputError "triangle k: ..." for a bad triangle (degenerate, index out
//         of range, non-finite vertex) that reaches the exact kernel, or on a bad shape.
std::vector<Contact> findContacts(const Sphere& shape, const Points3& p_WV,
                                  const std::vector<Triangle>& triangles, const MeshContactDef& def);
std::vector<Contact> findContacts(const Capsule& shape, const Points3& p_WV,
                                  const std::vector<Triangle>& triangles, const MeshContactDef& def);
std::vector<Contact> findContacts(const Box& shape, const Points3& p_WV,
                                  const std::vector<Triangle>& triangles, const MeshContactDef& def);

}  // namespace sutura::collision
