// Follow-the-leader and span placement: analytic cases (translation, tractrix,
// catenary) and exact link lengths.
#include <sutura/suture/ftl.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

namespace sutura::suture {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

// Largest |link length - l| of nodes first..last.
double worstLinkError(const Points3& x, int first, int last, double l) {
  double e = 0.0;
  for (int i = first + 1; i <= last; ++i) e = std::max(e, std::abs((x.col(i) - x.col(i - 1)).norm() - l));
  return e;
}

// Several frames, as FCL re-poses each case: the kernels must not care about axes.
std::vector<Mat3> frames() {
  std::vector<Mat3> R;
  R.push_back(Mat3::Identity());
  R.push_back(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix());
  R.push_back(Eigen::AngleAxisd(-2.1, Vec3(-3, 1, 0.5).normalized()).toRotationMatrix());
  return R;
}

TEST(FollowTheLeader, StraightChainPulledAlongItsAxisTranslatesExactly) {
  const double l = 1e-3;
  const int n = 20;
  for (const Mat3& R : frames()) {
    const Vec3 axis = R * Vec3::UnitX(), origin = R * Vec3(0.01, -0.02, 0.03);
    Points3 x(3, n + 1);
    for (int i = 0; i <= n; ++i) x.col(i) = origin + i * l * axis;
    const Points3 before = x;
    const Vec3 shift = -0.37e-3 * axis;  // the leader moves away from the chain
    x.col(0) = origin + shift;
    followTheLeader(x, 1, n, x.col(0), l, l);
    for (int i = 0; i <= n; ++i)
      EXPECT_LE((x.col(i) - (before.col(i) + shift)).norm(), 16 * kEps * 0.05) << "node " << i;
    EXPECT_LE(worstLinkError(x, 0, n, l), 16 * kEps * 0.05);
  }
}

// One link whose leader is dragged along the x-axis from the origin, follower starting
// at (0, l): the exact path is the tractrix, y = l sech(X / l), x = X - l tanh(X / l).
double tractrixError(double h, double X_end, double l) {
  Points3 x(3, 2);
  x.col(0) = Vec3::Zero();
  x.col(1) = Vec3(0.0, l, 0.0);
  const int steps = static_cast<int>(std::lround(X_end / h));
  for (int k = 1; k <= steps; ++k) {
    x.col(0) = Vec3(k * h, 0.0, 0.0);
    followTheLeader(x, 1, 1, x.col(0), l, l);
  }
  const Vec3 exact(X_end - l * std::tanh(X_end / l), l / std::cosh(X_end / l), 0.0);
  return (x.col(1) - exact).norm();
}

TEST(FollowTheLeader, DraggedLinkFollowsTheTractrixToFirstOrder) {
  const double l = 1e-3, X = 3e-3;
  double previous = 0.0;
  for (double h : {1e-4, 5e-5, 2.5e-5, 1.25e-5}) {
    const double err = tractrixError(h, X, l);
    std::printf("tractrix at X = 3 l, h = %.3e: error %.4e = %.4f h\n", h, err, err / h);
    // First order: the global error is a fixed fraction of the step.
    EXPECT_LT(err, 0.25 * h) << "h = " << h;
    if (previous > 0.0) {
      const double order = std::log2(previous / err);
      EXPECT_NEAR(order, 1.0, 0.1) << "h = " << h;
    }
    previous = err;
  }
}

TEST(FollowTheLeader, WithGravityBiasKeepsLinkLengthsAndHangs) {
  const double l = 1e-3;
  const int n = 30;
  Points3 x(3, n + 1);
  for (int i = 0; i <= n; ++i) x.col(i) = Vec3(i * l, 0.0, 0.0);
  const Vec3 down(0, 0, -1);
  for (int k = 0; k < 400; ++k) {
    followTheLeader(x, 1, n, x.col(0), l, l, down, 1.0 - std::exp(-1e-3 / 0.05));
    ASSERT_LE(worstLinkError(x, 0, n, l), 1e-15);
  }
  EXPECT_NEAR(x.col(n).z(), -n * l, 1e-6);  // hangs straight down from node 0
  EXPECT_EQ(x.col(0), Vec3::Zero());
}

TEST(PlaceStraightSpan, LandsOnTheEndWhenTautAndShortWhenAskedTooMuch) {
  const double l = 1e-3;
  Points3 x = Points3::Zero(3, 11);
  const Vec3 a(0.01, 0.02, 0.0), dir = Vec3(1, 1, 1).normalized();
  // Nodes 1..9 between a and b, 0.3 l after a and 0.7 l before b.
  x.col(0) = a;
  const Vec3 b = a + 9 * l * dir;
  EXPECT_LE(placeStraightSpan(x, 1, 9, a, b, 0.3 * l, l, 0.7 * l), 1e-17);
  EXPECT_NEAR((x.col(1) - a).norm(), 0.3 * l, 1e-18);
  EXPECT_NEAR((b - x.col(9)).norm(), 0.7 * l, 1e-17);
  EXPECT_LE(worstLinkError(x, 1, 9, l), 1e-17);
  const double short_by = placeStraightSpan(x, 1, 9, a, a + 11 * l * dir, 0.3 * l, l, 0.7 * l);
  EXPECT_NEAR(short_by, 2 * l, 1e-15);
}

// Continuous catenary with chord rho (horizontal) and length L: L = 2a sinh(rho / 2a),
// sag = a (cosh(rho / 2a) - 1). Solved for a by bisection.
double catenarySag(double rho, double L) {
  double lo = 1e-9, hi = 1e3;
  for (int i = 0; i < 200; ++i) {
    const double a = std::sqrt(lo * hi);
    (2 * a * std::sinh(rho / (2 * a)) > L ? lo : hi) = a;
  }
  const double a = std::sqrt(lo * hi);
  return a * (std::cosh(rho / (2 * a)) - 1.0);
}

TEST(PlaceHangingSpan, MatchesTheCatenaryAndClosesExactly) {
  const Vec3 g(0, 0, -9.81);
  for (double slack_ratio : {0.999, 0.9, 0.5, 0.1}) {
    const int n = 200;
    const double l = 0.1e-3, L = n * l, rho = slack_ratio * L;
    Points3 x = Points3::Zero(3, n + 1);
    const Vec3 a(0, 0, 0), b(rho, 0, 0);
    Vec3 C = Vec3::Zero();
    x.col(0) = a;
    const CatenaryResult r = placeHangingSpan(x, 1, n - 1, a, b, l, l, l, g, C);
    ASSERT_TRUE(r.converged) << "slack ratio " << slack_ratio;
    EXPECT_LE(r.closure_error, 1e-12 * L);
    EXPECT_LE(worstLinkError(x, 0, n - 1, l), 1e-17 * 10);
    EXPECT_NEAR((b - x.col(n - 1)).norm(), l, 1e-12 * L);
    // It hangs: the middle node is the lowest, by the catenary's sag to O(l).
    const double sag = -x.col(n / 2).z();
    EXPECT_NEAR(sag, catenarySag(rho, L), 2 * l) << "slack ratio " << slack_ratio;
    EXPECT_NEAR(x.col(n / 2).x(), 0.5 * rho, 1e-9);  // symmetric
    // A warm start from its own solution converges at once.
    const CatenaryResult again = placeHangingSpan(x, 1, n - 1, a, b, l, l, l, g, C);
    EXPECT_LE(again.iterations, 1);
  }
}

TEST(PlaceHangingSpan, InclinedVerticalAndWeightlessSpans) {
  const double l = 1e-3;
  const int n = 20;
  for (const Mat3& R : frames()) {
    const Vec3 g = R * Vec3(0, 0, -9.81);
    for (const Vec3& chord : {Vec3(10e-3, 0, 5e-3), Vec3(0, 0, -12e-3), Vec3(3e-3, 1e-3, 0), Vec3(0.5e-3, 0, 0)}) {
      for (const Vec3& gravity : {g, Vec3(Vec3::Zero())}) {
        Points3 x(3, n + 1);
        for (int i = 0; i <= n; ++i) x.col(i) = Vec3(0, 1e-4 * std::sin(0.3 * i), 0);
        Vec3 C = Vec3::Zero();
        const Vec3 a = R * Vec3(0.01, 0, 0), b = a + R * chord;
        // Partial first and last links, as when the span runs between two holes.
        x.col(0) = a;
        const CatenaryResult r = placeHangingSpan(x, 1, n - 1, a, b, 0.4 * l, l, 0.25 * l, gravity, C);
        EXPECT_LE(worstLinkError(x, 1, n - 1, l), 1e-16);
        EXPECT_NEAR((x.col(1) - a).norm(), 0.4 * l, 1e-16);
        EXPECT_LE(r.closure_error, 1e-10) << "converged " << r.converged;
        EXPECT_TRUE(x.allFinite());
      }
    }
  }
}

}  // namespace
}  // namespace sutura::suture
