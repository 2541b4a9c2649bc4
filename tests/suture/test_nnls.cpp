// Lawson-Hanson NNLS against brute force over all active sets, and its KKT conditions.
#include <sutura/suture/nnls.hpp>

#include <Eigen/QR>
#include <gtest/gtest.h>

#include <random>

namespace sutura::suture {
namespace {

// Exact minimiser by enumerating every passive set (n <= 8).
double bruteForceObjective(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const int n = static_cast<int>(A.cols());
  double best = b.squaredNorm();
  for (int mask = 1; mask < (1 << n); ++mask) {
    std::vector<int> cols;
    for (int j = 0; j < n; ++j)
      if (mask & (1 << j)) cols.push_back(j);
    Eigen::MatrixXd Ap(A.rows(), cols.size());
    for (size_t q = 0; q < cols.size(); ++q) Ap.col(q) = A.col(cols[q]);
    const Eigen::VectorXd z = Ap.colPivHouseholderQr().solve(b);
    if ((z.array() >= 0.0).all()) best = std::min(best, (Ap * z - b).squaredNorm());
  }
  return best;
}

// A standard-normal A (rows x cols) and b, drawn row by row: b's entry, then A's row.
void randomProblem(std::mt19937& rng, std::normal_distribution<double>& g, int rows, int cols, Eigen::MatrixXd& A,
                   Eigen::VectorXd& b) {
  A.resize(rows, cols);
  b.resize(rows);
  for (int i = 0; i < rows; ++i) {
    b[i] = g(rng);
    for (int j = 0; j < cols; ++j) A(i, j) = g(rng);
  }
}

TEST(Nnls, MatchesBruteForceAndSatisfiesKkt) {
  std::mt19937 rng(2024);
  std::normal_distribution<double> g;
  NnlsWorkspace ws;
  for (int trial = 0; trial < 300; ++trial) {
    const int rows = 3 + trial % 6, cols = 1 + trial % 6;
    Eigen::MatrixXd A;
    Eigen::VectorXd b, x;
    randomProblem(rng, g, rows, cols, A, b);
    const NnlsResult r = solveNnls(A, b, x, ws);
    ASSERT_TRUE(r.converged) << "trial " << trial;
    EXPECT_TRUE((x.array() >= 0.0).all());
    const Eigen::VectorXd w = A.transpose() * (b - A * x);
    for (int j = 0; j < cols; ++j) {
      if (x[j] > 0.0) EXPECT_NEAR(w[j], 0.0, 1e-9) << "trial " << trial;
      else EXPECT_LE(w[j], 1e-9) << "trial " << trial;
    }
    EXPECT_NEAR((A * x - b).squaredNorm(), bruteForceObjective(A, b), 1e-9) << "trial " << trial;
    EXPECT_NEAR(r.residual, (A * x - b).norm(), 1e-12);
  }
}

// A guess of the positive set (right, wrong, empty or everything) changes the path,
// not the answer: every guess gives the cold solve's x, and the right guess takes no
// added column at all.
TEST(Nnls, AnyGuessOfThePositiveSetGivesTheColdAnswer) {
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  NnlsWorkspace ws;
  for (int trial = 0; trial < 200; ++trial) {
    const int rows = 4 + trial % 5, cols = 1 + trial % 4;
    Eigen::MatrixXd A;
    Eigen::VectorXd b, cold, warm;
    randomProblem(rng, g, rows, cols, A, b);
    ASSERT_TRUE(solveNnls(A, b, cold, ws).converged);
    std::vector<char> right(cols);
    for (int j = 0; j < cols; ++j) right[j] = cold[j] > 0.0;
    const NnlsResult r = solveNnls(A, b, warm, ws, 1e-12, -1, right);
    EXPECT_EQ(r.iterations, 0) << "trial " << trial;
    EXPECT_LE((warm - cold).norm(), 1e-12 * std::max(1.0, cold.norm())) << "trial " << trial;
    for (int mask = 0; mask < (1 << cols); ++mask) {
      std::vector<char> guess(cols);
      for (int j = 0; j < cols; ++j) guess[j] = (mask >> j) & 1;
      ASSERT_TRUE(solveNnls(A, b, warm, ws, 1e-12, -1, guess).converged);
      EXPECT_TRUE((warm.array() >= 0.0).all());
      EXPECT_LE((warm - cold).norm(), 1e-9 * std::max(1.0, cold.norm())) << "trial " << trial << " mask " << mask;
    }
  }
}

TEST(Nnls, ConsistentSystemIsSolvedExactlyAndNegativeTargetGivesZero) {
  NnlsWorkspace ws;
  Eigen::MatrixXd A(3, 2);
  A << 1, 0, 0, 1, 1, 1;
  Eigen::VectorXd x_true(2);
  x_true << 2.0, 0.5;
  Eigen::VectorXd x;
  NnlsResult r = solveNnls(A, A * x_true, x, ws);
  EXPECT_LE((x - x_true).norm(), 1e-14);
  EXPECT_LE(r.residual, 1e-14);
  r = solveNnls(A, -(A * x_true), x, ws);  // every unconstrained answer is negative
  EXPECT_EQ(x, Eigen::VectorXd::Zero(2));
  EXPECT_NEAR(r.residual, (A * x_true).norm(), 1e-14);
}

TEST(Nnls, EmptyProblem) {
  NnlsWorkspace ws;
  Eigen::MatrixXd A(3, 0);
  Eigen::VectorXd b = Eigen::VectorXd::Ones(3), x;
  const NnlsResult r = solveNnls(A, b, x, ws);
  EXPECT_TRUE(r.converged);
  EXPECT_EQ(x.size(), 0);
  EXPECT_NEAR(r.residual, std::sqrt(3.0), 1e-15);
}

}  // namespace
}  // namespace sutura::suture
