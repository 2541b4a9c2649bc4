// SutureDef: the user-facing description of a suture thread, validated once when the
// SutureModel is made. Units are SI (metres, newtons, seconds); geometry is millimetre
// sized but always given in metres. See docs/suture.md for the model.
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::suture {

// Defaults describe a 4-0 monofilament (USP 4-0 is 0.150-0.199 mm in diameter), 100 mm
// long, discretised into 100 rigid links of 1 mm.
struct SutureDef {
  int link_count = 100;
  // Give either the link length or the total length (the other one 0). If both are
  // given they must agree: link_count * link_length == total_length.
  double link_length = 0.0;   // m
  double total_length = 0.1;  // m
  double thread_radius = 0.085e-3;  // m
  // Diameter of the knot tied at the thread's tail (the end away from the needle). It
  // must be thicker than the thread, or it would slip through the thread's own hole.
  double knot_size = 0.6e-3;  // m
  // Tension difference across a puncture that static friction can hold (N). Zero means
  // a frictionless puncture.
  double sliding_threshold = 0.3;  // N
  // Rate at which the user's pull raises the tension while the thread holds the needle
  // back (N/s): the force depends on how long the user pulls, not on the frame rate.
  double tension_rate = 2.0;  // N/s
  Vec3 gravity = Vec3(0.0, 0.0, -9.81);  // m/s^2, world frame
  // Time constant with which a free (unconstrained) tail turns to hang along gravity.
  double tail_relax_time = 0.05;  // s
  // Fastest the thread slides through a puncture once friction gives (m/s): the
  // massless thread would otherwise catch up with the needle in one step; a suture is
  // drawn through tissue by hand at tens of mm/s.
  double max_sliding_speed = 0.05;  // m/s
  // Thread-tissue contact (docs/suture.md): the engine detects the thread's links
  // against the tissue each step and keeps the free nodes out of it. Off, the thread
  // passes through tissue freely (the thread alone never uses it).
  bool tissue_contact = true;
};

// Throws InputError naming the offending member ("SutureDef::link_count: ...").
void validate(const SutureDef& def);

}  // namespace sutura::suture
