// The paper's surface tension (sections IV.A and V.B): how hard the tissue
// around a tool's contact resists it. Cutting compares it with the fracture
// threshold K, piercing with the piercing threshold.
//
// T is the resultant of the internal forces on the contact nodes from the
// springs that leave the contact set. Springs (and hinges) with every node in
// the set contribute forces that cancel (each is translation invariant), so T
// is also the sum of all internal forces on the set's nodes; at quasi-static
// equilibrium it balances the tool's force on those nodes. Units N; frame W.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/tissue/mass_spring.hpp>

#include <cstdint>
#include <span>
#include <vector>

namespace sutura::tissue {

struct SurfaceTension {
  Vec3 force_W = Vec3::Zero();  // N, internal force on the contact set
  double magnitude = 0.0;       // N, |force_W|: T
  int leaving_springs = 0;      // axial springs with exactly one node in the set
};

// Cost: one pass over the springs and hinges (a membership mask per call).
// `v` may be empty (no damping forces). @throws InputError on a node out of range.
SurfaceTension surfaceTension(const MassSpringModel& model, const Points3& x, const Points3& v,
                              std::span<const int> contact_nodes);

}  // namespace sutura::tissue
