// Suture tension (the paper's Algorithm 1, derived in docs/suture.md): force balance at
// every constraint node, with one non-negative tension per taut span, solved as a
// bound-constrained least-squares problem by Lawson-Hanson NNLS.
//
// Numbering: constraint node 0 is the needle's tail, node c = 1..m is puncture c in
// order of arc length from the needle. Span k = 0..m-1 joins node k (its head, needle
// side) and node k+1 (its tail side). Forces are on the thread unless said otherwise;
// N, world frame W.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/suture/nnls.hpp>

#include <vector>

namespace sutura::suture {

struct TensionProblem {
  // Per span k: unit direction e_k from its head node toward its tail node, and whether
  // it is taut (a slack span carries no tension and gets no unknown).
  std::vector<Vec3> span_direction_W;
  std::vector<char> span_taut;
  // Per node c = 0..m: known external force on the thread at the node. At the needle it
  // is the user's pull (plus any force the caller adds); at a puncture, anything known
  // beyond the hole's own reaction (usually zero).
  std::vector<Vec3> external_force_W;
  // Per node c >= 1 (entry 0 unused): unit tangent d_c of the thread through the hole,
  // pointing toward the tail, and the largest tension difference static friction holds
  // there (the sliding threshold, N).
  std::vector<Vec3> hole_tangent_W;
  std::vector<double> sliding_threshold;
  bool knot_seated = false;  // the knot bears on the last puncture (node m)
};

struct TensionSolution {
  std::vector<double> tension;           // per span, N (0 when slack)
  std::vector<Vec3> force_on_head_W;     // per span: force it applies on its head node, +T e
  std::vector<Vec3> force_on_tail_W;     // per span: force it applies on its tail node, -T e
  std::vector<double> friction;          // per node: tangential grip of the hole on the thread, N
  std::vector<char> at_friction_limit;   // per node: friction is at the sliding threshold
  double knot_bearing = 0.0;             // N, the knot's push on the last puncture
  // Per node: the force the thread applies on whatever holds the node (the needle at
  // c = 0, the tissue at a puncture). These are the loads for the engine's attachments.
  std::vector<Vec3> load_W;
  double residual = 0.0;  // N, ||A x - b|| of the balance rows: force left unbalanced
  int iterations = 0;     // NNLS iterations summed over the friction-limit passes
  bool converged = true;
};

struct TensionWorkspace {
  Eigen::MatrixXd A;
  Eigen::VectorXd b, x;
  std::vector<int> column_kind, column_index;  // 0: span tension, 1: hole friction, 2: knot
  std::vector<char> fixed;                     // friction column held at its limit
  std::vector<int> free_cols;
  std::vector<double> limit;
  Eigen::MatrixXd A_free;
  Eigen::VectorXd b_free, full;
  NnlsWorkspace nnls;
  // Warm start: which columns came out positive, per pass, and from the last solve (by
  // column kind and index) which were positive and which holes were held at their
  // limit, as the starting guesses.
  std::vector<char> guess, positive;
  std::vector<int> last_kind, last_index;
  std::vector<char> last_positive, last_fixed;  // last_fixed: held at its limit
  std::vector<char> at_limit_before;            // this solve's columns, from last_fixed
  Eigen::VectorXd r_full;                       // b - A x, for the release check
};

// @pre sizes: span arrays m, node arrays m + 1; unit directions.
void solveTension(const TensionProblem& problem, TensionSolution& solution, TensionWorkspace& ws);

}  // namespace sutura::suture
