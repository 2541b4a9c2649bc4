// Keyframe playback: exact at keys, linear in position, slerp in rotation.
#include <sutura/tools/trajectory.hpp>

#include "helpers.hpp"

#include <numbers>

namespace sutura::tools {
namespace {

using testing::makePose;

constexpr double kPi = std::numbers::pi;

TEST(Trajectory, ExactAtKeysBitForBit) {
  const std::vector<Keyframe> keys = {
      {0.0, makePose(Vec3(1e-3, 2e-3, 3e-3), 0.1, Vec3(1, 2, 3))},
      {0.013, makePose(Vec3(-4e-3, 5e-3, 0.5e-3), 1.3, Vec3(0, 1, 1))},
      {0.05, makePose(Vec3(7e-3, -1e-3, 2e-3), -2.0, Vec3(1, 0, -1))},
  };
  const Trajectory traj(keys);
  for (const Keyframe& k : traj.keys()) {
    const Pose X = traj.sample(k.time);
    EXPECT_EQ(X.p_WT, k.X_WT.p_WT);
    EXPECT_EQ(X.R_WT.coeffs(), k.X_WT.R_WT.coeffs());
  }
  // Held before the first and after the last key.
  EXPECT_EQ(traj.sample(-1.0).p_WT, keys.front().X_WT.p_WT);
  EXPECT_EQ(traj.sample(10.0).p_WT, keys.back().X_WT.p_WT);
}

TEST(Trajectory, LinearPositionAndSlerpMidpoint) {
  // 90 degrees about z between the keys: the midpoint is 45 degrees about z.
  const Trajectory traj({{0.0, makePose(Vec3(0, 0, 0), 0.0)}, {0.02, makePose(Vec3(4e-3, -2e-3, 6e-3), kPi / 2)}});
  const Pose mid = traj.sample(0.01);
  EXPECT_NEAR((mid.p_WT - Vec3(2e-3, -1e-3, 3e-3)).norm(), 0.0, 1e-18);
  const Eigen::Quaterniond expected(Eigen::AngleAxisd(kPi / 4, Vec3::UnitZ()));
  EXPECT_LT(testing::angleBetween(mid.R_WT, expected), 1e-15);

  // A quarter of the way: position linear, angle a quarter (slerp is uniform in angle).
  const Pose quarter = traj.sample(0.005);
  EXPECT_NEAR((quarter.p_WT - Vec3(1e-3, -0.5e-3, 1.5e-3)).norm(), 0.0, 1e-18);
  EXPECT_LT(testing::angleBetween(quarter.R_WT, Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 8, Vec3::UnitZ()))), 1e-15);
}

TEST(Trajectory, SlerpTakesTheShorterArc) {
  // 350 degrees one way is 10 degrees the other; and -q is the same rotation as q.
  const Pose X0 = makePose(Vec3::Zero(), 0.0, Vec3::UnitX());
  Pose X1 = makePose(Vec3::Zero(), -10.0 * kPi / 180.0, Vec3::UnitX());
  X1.R_WT.coeffs() = -X1.R_WT.coeffs();
  const Pose mid = interpolate(X0, X1, 0.5);
  EXPECT_LT(testing::angleBetween(mid.R_WT, Eigen::Quaterniond(Eigen::AngleAxisd(-5.0 * kPi / 180.0, Vec3::UnitX()))),
            1e-14);
}

TEST(Trajectory, MidpointsOfEverySegment) {
  std::vector<Keyframe> keys;
  for (int i = 0; i < 6; ++i) {
    keys.push_back({0.01 * i * i, makePose(Vec3(1e-3 * i, 0.5e-3 * i * i, -2e-3 * i), 0.3 * i, Vec3(1, 1, 0))});
  }
  const Trajectory traj(keys);
  for (int i = 0; i + 1 < 6; ++i) {
    const double t = 0.5 * (keys[i].time + keys[i + 1].time);
    const Pose X = traj.sample(t);
    EXPECT_NEAR((X.p_WT - 0.5 * (keys[i].X_WT.p_WT + keys[i + 1].X_WT.p_WT)).norm(), 0.0, 1e-17);
    // Equal angular distance to both neighbours, half the gap between them.
    const double gap = testing::angleBetween(keys[i].X_WT.R_WT, keys[i + 1].X_WT.R_WT);
    EXPECT_NEAR(testing::angleBetween(X.R_WT, keys[i].X_WT.R_WT), 0.5 * gap, 1e-14);
    EXPECT_NEAR(testing::angleBetween(X.R_WT, keys[i + 1].X_WT.R_WT), 0.5 * gap, 1e-14);
  }
}

TEST(Trajectory, RejectsBadKeys) {
  using testing::inputErrorWhere;
  EXPECT_EQ(inputErrorWhere([] { Trajectory t({}); }), "Trajectory::keys");
  EXPECT_EQ(inputErrorWhere([] { Trajectory t({{0.0, Pose{}}, {0.0, Pose{}}}); }), "Trajectory::keys[1].time");
  EXPECT_EQ(inputErrorWhere([] { Trajectory t({{0.0, Pose{}}, {std::nan(""), Pose{}}}); }), "Trajectory::keys[1].time");
  Pose bad;
  bad.p_WT.y() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(inputErrorWhere([&] { Trajectory t({{0.0, bad}}); }), "Trajectory::keys[0].X_WT.p_WT");
  Pose scaled;
  scaled.R_WT.coeffs() *= 1.01;
  EXPECT_EQ(inputErrorWhere([&] { Trajectory t({{0.0, scaled}}); }), "Trajectory::keys[0].X_WT.R_WT");
  const Trajectory ok({{0.0, Pose{}}});
  EXPECT_EQ(inputErrorWhere([&] { ok.sample(std::nan("")); }), "Trajectory::sample(t)");
}

}  // namespace
}  // namespace sutura::tools
