// Lawson & Hanson, "Solving Least Squares Problems" (1974), chapter 23, algorithm NNLS.
// The passive-set subproblems are solved through the normal equations of the small Gram
// matrix by Cholesky: the suture's columns are unit directions scaled O(1), so the Gram
// matrix is well conditioned and a dense QR per subproblem would only cost time.
#include <sutura/suture/nnls.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace sutura::suture {
namespace {

// z_P = argmin ||A_P z - b||: Cholesky of gram(P,P). Returns false if not positive definite.
bool solvePassive(NnlsWorkspace& ws, int np) {
  auto& L = ws.chol;
  for (int i = 0; i < np; ++i) {
    const int pi = ws.passive[i];
    for (int j = 0; j <= i; ++j) {
      const int pj = ws.passive[j];
      double s = ws.gram(pi, pj);
      for (int k = 0; k < j; ++k) s -= L(i, k) * L(j, k);
      if (i == j) {
        if (s <= 0.0) return false;
        L(i, i) = std::sqrt(s);
      } else {
        L(i, j) = s / L(j, j);
      }
    }
  }
  for (int i = 0; i < np; ++i) {  // forward: L y = (A^T b)_P
    double s = ws.atb[ws.passive[i]];
    for (int k = 0; k < i; ++k) s -= L(i, k) * ws.rhs[k];
    ws.rhs[i] = s / L(i, i);
  }
  for (int i = np - 1; i >= 0; --i) {  // back: L^T z = y
    double s = ws.rhs[i];
    for (int k = i + 1; k < np; ++k) s -= L(k, i) * ws.rhs[k];
    ws.rhs[i] = s / L(i, i);
  }
  ws.z.setZero();
  for (int i = 0; i < np; ++i) ws.z[ws.passive[i]] = ws.rhs[i];
  return true;
}

}  // namespace

NnlsResult solveNnls(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, Eigen::VectorXd& x,
                     NnlsWorkspace& ws, double tolerance, int max_iterations, const std::vector<char>& guess) {
  const int n = static_cast<int>(A.cols());
  NnlsResult result;
  x.setZero(n);
  if (n == 0) {
    result.converged = true;
    result.residual = b.norm();
    return result;
  }
  if (max_iterations < 0) max_iterations = 3 * n + 10;
  // Hand loops: for these few-by-few matrices Eigen's blocked GEMM costs more than it saves.
  const int rows = static_cast<int>(A.rows());
  ws.gram.resize(n, n);
  ws.atb.resize(n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j <= i; ++j) {
      double s = 0.0;
      for (int r = 0; r < rows; ++r) s += A(r, i) * A(r, j);
      ws.gram(i, j) = ws.gram(j, i) = s;
    }
    double s = 0.0;
    for (int r = 0; r < rows; ++r) s += A(r, i) * b[r];
    ws.atb[i] = s;
  }
  ws.w.resize(n);
  ws.z.resize(n);
  ws.chol.resize(n, n);
  ws.rhs.resize(n);
  ws.passive.resize(n);
  ws.in_passive.setConstant(n, false);
  int np = 0;
  const double tol = tolerance * std::max(1.0, ws.atb.norm());
  if (static_cast<int>(guess.size()) == n) {
    // Warm start: Lawson-Hanson's invariant (x the least-squares solution on the
    // passive set, positive there) from the guessed set, shrunk until it holds.
    for (int j = 0; j < n; ++j)
      if (guess[j]) ws.passive[np++] = j;
    while (np > 0) {
      if (!solvePassive(ws, np)) {
        np = 0;  // rank-deficient guess: start cold
        break;
      }
      int keep = 0;
      for (int i = 0; i < np; ++i)
        if (ws.z[ws.passive[i]] > 0.0) ws.passive[keep++] = ws.passive[i];
      if (keep == np) break;
      np = keep;
    }
    for (int i = 0; i < np; ++i) {
      ws.in_passive[ws.passive[i]] = true;
      x[ws.passive[i]] = ws.z[ws.passive[i]];
    }
  }

  while (true) {
    // Dual w = A^T b - A^T A x: the steepest-descent direction of the objective.
    for (int i = 0; i < n; ++i) {
      double s = ws.atb[i];
      for (int j = 0; j < n; ++j) s -= ws.gram(i, j) * x[j];
      ws.w[i] = s;
    }
    int best = -1;
    double best_w = tol;
    for (int j = 0; j < n; ++j)
      if (!ws.in_passive[j] && ws.w[j] > best_w) {
        best_w = ws.w[j];
        best = j;
      }
    if (best < 0) {  // KKT: every active variable has w <= tol
      result.converged = true;
      break;
    }
    if (result.iterations >= max_iterations) break;
    ++result.iterations;
    ws.in_passive[best] = true;
    ws.passive[np++] = best;

    // Inner loop: step back toward x until the passive least-squares solution is feasible.
    while (true) {
      if (!solvePassive(ws, np)) {
        // A rank-deficient passive set: drop the newest column and stop adding it.
        ws.in_passive[ws.passive[--np]] = false;
        result.converged = false;
        goto done;
      }
      double alpha = std::numeric_limits<double>::infinity();
      for (int i = 0; i < np; ++i) {
        const int j = ws.passive[i];
        if (ws.z[j] <= 0.0) alpha = std::min(alpha, x[j] / (x[j] - ws.z[j]));
      }
      if (!std::isfinite(alpha)) {  // z feasible: accept it
        for (int i = 0; i < np; ++i) x[ws.passive[i]] = ws.z[ws.passive[i]];
        break;
      }
      for (int i = 0; i < np; ++i) {
        const int j = ws.passive[i];
        x[j] += alpha * (ws.z[j] - x[j]);
      }
      // Variables driven to the bound leave the passive set.
      int keep = 0;
      for (int i = 0; i < np; ++i) {
        const int j = ws.passive[i];
        if (x[j] <= 1e-15 * std::max(1.0, std::abs(ws.z[j]))) {
          x[j] = 0.0;
          ws.in_passive[j] = false;
        } else {
          ws.passive[keep++] = j;
        }
      }
      np = keep;
    }
  }
done:
  // Directly, not through the Gram matrix, which would cancel a small residual away.
  double r2 = 0.0;
  for (int r = 0; r < rows; ++r) {
    double s = -b[r];
    for (int j = 0; j < n; ++j) s += A(r, j) * x[j];
    r2 += s * s;
  }
  result.residual = std::sqrt(r2);
  return result;
}

}  // namespace sutura::suture
