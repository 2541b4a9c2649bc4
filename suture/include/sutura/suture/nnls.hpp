// Lawson-Hanson active-set non-negative least squares: min ||A x - b||_2 s.t. x >= 0.
// Eigen has no NNLS; the suture's tension problems are tiny (a few rows and columns per
// puncture), so a dense active-set method with a reusable workspace is the simple and
// exact choice (it terminates with the KKT conditions satisfied to `tolerance`).
#pragma once

#include <Eigen/Core>

#include <vector>

namespace sutura::suture {

struct NnlsResult {
  int iterations = 0;      // outer (add-a-variable) iterations
  bool converged = false;  // false only if the iteration limit was hit
  double residual = 0.0;   // ||A x - b||_2 at the returned x
};

// Scratch reused between calls so that a step makes no heap allocation once sized.
struct NnlsWorkspace {
  Eigen::MatrixXd gram;     // A^T A
  Eigen::VectorXd atb;      // A^T b
  Eigen::VectorXd w;        // dual: A^T (b - A x)
  Eigen::VectorXd z;        // least-squares solution on the passive set
  Eigen::MatrixXd chol;     // Cholesky factor of gram restricted to the passive set
  Eigen::VectorXd rhs;
  Eigen::VectorXi passive;  // list of passive (free, x > 0) column indices
  Eigen::Matrix<bool, Eigen::Dynamic, 1> in_passive;
};

// Solves in place: x is resized to A.cols(). `tolerance` is relative to ||A^T b||.
// `guess`, if not empty (one flag per column), names the columns expected to be
// positive (a previous solution's): the solve starts from the least-squares solution
// on them, dropping the ones it makes non-positive until the rest are positive, and
// goes on from there. With full column rank the answer is unique, so a guess changes
// the path (and the cost: usually one factorisation instead of one per column), not
// the result beyond round-off.
// @pre A.rows() == b.size(); A has full column rank on every passive set it visits
//      (the suture's columns are distinct unit directions, so it does); guess empty or
//      of size A.cols().
NnlsResult solveNnls(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, Eigen::VectorXd& x,
                     NnlsWorkspace& ws, double tolerance = 1e-12, int max_iterations = -1,
                     const std::vector<char>& guess = {});

}  // namespace sutura::suture
