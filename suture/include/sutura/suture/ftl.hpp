// Placement of the suture's non-constraint nodes (paper section V.A: "Non-constraint
// points are moved towards their adjacent constraint point ... specified by FTL [7]").
// Every kernel builds a chain point by point, each one a given arc length from the one
// before along a unit direction, so the thread's arc lengths are exact by construction,
// never by correction. A chain here is: a start point P (a constraint point or node),
// then nodes x.col(first) .. x.col(first + count - 1); the first node is `first_length`
// from P, the others `link_length` apart. Frames: world W, metres.
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::suture {

// Brown et al.'s follow-the-leader. Each node moves onto the line from its (new)
// predecessor toward its own old position, at its arc length from the predecessor. A
// chain pulled along its own axis translates exactly; a dragged link traces a tractrix
// to first order in the step.
// With beta > 0 each new link direction is also turned toward `down_W` by that fraction
// of the way: how a free tail comes to hang along gravity. beta = 1 - exp(-dt / tau)
// makes the hanging independent of the step; beta = 0 is plain FTL.
void followTheLeader(Points3& x_W, int first, int count, const Vec3& p_start_W, double first_length,
                     double link_length, const Vec3& down_W = Vec3::Zero(), double beta = 0.0);

// A taut span: the chain on the straight line from p_a toward p_b. It ends on p_b
// (after `last_length` more) when |p_b - p_a| equals the chain's length; if asked for
// more it ends short, and the shortfall (m) is returned.
double placeStraightSpan(Points3& x_W, int first, int count, const Vec3& p_a_W, const Vec3& p_b_W,
                         double first_length, double link_length, double last_length);

// A slack span (|p_b - p_a| < its thread) hanging under gravity: the discrete catenary.
// Segment i (0..count) points along v_i = C - W_i g_hat, W_i the weight of the nodes
// before it (each node weighs the mean of its two segments, in units of one link), and C
// (the first segment's tension over one link's weight) is solved by Newton so that the
// chain closes on p_b: three equations, three unknowns. C_W is the warm start.
struct CatenaryResult {
  bool converged = false;
  int iterations = 0;
  double closure_error = 0.0;  // m, where the chain ends relative to p_b
};
CatenaryResult placeHangingSpan(Points3& x_W, int first, int count, const Vec3& p_a_W, const Vec3& p_b_W,
                                double first_length, double link_length, double last_length, const Vec3& gravity_W,
                                Vec3& C_W);

}  // namespace sutura::suture
