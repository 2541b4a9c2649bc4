// Placement of the suture's non-constraint nodes (paper section V.A: "Non-constraint
// points are moved towards their adjacent constraint point ... specified by FTL [7]").
// Every kernel writes node positions x.col(i) so that consecutive nodes are exactly one
// link length apart: the thread is inextensible by construction, never by correction.
// Frames: all points in world W, metres.
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::suture {

// Brown et al.'s follow-the-leader: node `first` moves to p_lead_W, and each following
// node first+1..last moves onto the line from its (new) predecessor toward its own old
// position, one link length from the predecessor. A chain pulled along its own axis
// translates exactly; a dragged link traces a tractrix to first order in the step.
void followTheLeader(Points3& x_W, int first, int last, const Vec3& p_lead_W, double link_length);

// Turns each link of a free chain (first..last, first fixed) toward `down_W` by the
// fraction `beta` in (0, 1] of the way, keeping lengths: how a free tail comes to hang
// along gravity (beta = 1 - exp(-dt / relax_time) makes it frame-rate independent).
void relaxTowardGravity(Points3& x_W, int first, int last, const Vec3& down_W, double beta, double link_length);

// A taut span: n links on the straight line from p_a toward p_b, x.col(first) = p_a.
// The last node lands on p_b when |p_b - p_a| == n * link_length; if the input asks for
// more than the thread has, it lands short and the shortfall (m) is returned.
double placeStraightSpan(Points3& x_W, int first, int n, const Vec3& p_a_W, const Vec3& p_b_W, double link_length);

// A slack span (|p_b - p_a| < n * link_length, n >= 2) hanging under gravity: the
// discrete catenary of n equal links with equal node weights. Link i (1..n) points along
// v_i = C - (i - 1) g_hat, where C (the first link's tension over the node weight, in
// units of node weights) is the unknown solved by Newton so that the chain closes on p_b
// (3 equations, 3 unknowns). C_W carries the warm start from step to step.
struct CatenaryResult {
  bool converged = false;
  int iterations = 0;
  double closure_error = 0.0;  // m, |x.col(first + n) - p_b| before the final snap
};
CatenaryResult placeHangingSpan(Points3& x_W, int first, int n, const Vec3& p_a_W, const Vec3& p_b_W,
                                double link_length, const Vec3& gravity_W, Vec3& C_W);

}  // namespace sutura::suture
