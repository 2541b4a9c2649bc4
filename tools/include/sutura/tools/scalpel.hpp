// Scalpel: a handle and a thin blade, both boxes, with an explicit cutting
// edge and tip. All geometry is in the tool frame T, metres.
//
// Frame T (defaults): origin at the heel of the blade where it meets the
// handle; +x along the blade towards the tip; the cutting edge on the -y side
// of the blade, the spine on +y; +z normal to the blade plane. The handle runs
// along -x. Defaults are a #3 handle with a small (#15-like) blade.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/tools/coupling.hpp>

#include <string>

namespace sutura::tools {

struct ScalpelDef {
  // Handle: 120 mm x 8 mm x 2.5 mm steel bar behind the blade.
  Pose X_THandle = {Eigen::Quaterniond::Identity(), Vec3(-60.0e-3, 0.0, 0.0)};
  Vec3 handle_half_extents = Vec3(60.0e-3, 4.0e-3, 1.25e-3);  // m
  // Blade: 20 mm long, 5 mm tall, 0.4 mm thick, centred on the T x axis.
  Pose X_TBlade = {Eigen::Quaterniond::Identity(), Vec3(10.0e-3, 0.0, 0.0)};
  Vec3 blade_half_extents = Vec3(10.0e-3, 2.5e-3, 0.2e-3);  // m
  // Cutting edge, heel A to tip B, along the blade's lower (-y) face in its
  // mid-plane. Must lie inside the blade box (1 nm tolerance).
  Vec3 p_TEdgeA = Vec3(4.0e-3, -2.5e-3, 0.0);   // m
  Vec3 p_TEdgeB = Vec3(20.0e-3, -2.5e-3, 0.0);  // m
  Vec3 p_TTip = Vec3(20.0e-3, -2.5e-3, 0.0);    // m, must lie inside the blade box
  // kg. Spread over the two boxes in proportion to their volume (uniform
  // density); 20 g is a steel #3 handle (~19 g) plus its blade.
  double mass = 0.020;
  // Dynamic mode: k_w = k_v l^2 with l = 20 mm, the grip-to-tip distance.
  CouplingDef coupling = {1000.0, 0.4, 1.0};
};

// @throws InputError("ScalpelDef::<field>", "... got <value>") for non-finite
// or non-positive extents and mass, non-unit or non-finite poses, a degenerate
// edge (A == B within 1 um), and edge or tip points outside the blade.
void validate(const ScalpelDef& def);

}  // namespace sutura::tools
