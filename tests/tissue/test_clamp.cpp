// The sliding clamp's one degree of freedom (tissue/clamp.hpp) against closed forms:
// the backward-Euler recurrence, its static limit, Coulomb friction's hold and slip.
#include <sutura/tissue/clamp.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace sutura::tissue {
namespace {

SlidingClamp clampWith(double mass, double damping, double stiffness, double friction, Vec3 axis = Vec3::UnitZ()) {
  SlidingClampDef d;
  d.axis = axis;
  d.mass = mass;
  d.damping = damping;
  d.stiffness = stiffness;
  d.friction = friction;
  validate(d, "clamp");
  return makeSlidingClamp(d, {0, 1, 2});
}

// Under a constant pull F the spring-damper clamp settles at u = F / k, and every step
// is backward Euler's: (m + h c + h^2 k) v1 = m v0 + h (F - k u0).
TEST(SlidingClamp, SettlesAtPullOverStiffnessByBackwardEuler) {
  SlidingClamp c = clampWith(0.005, 2.0, 200.0, 0.0);
  const double h = 1e-3, F = 0.3;
  for (int k = 0; k < 2000; ++k) {
    const double u0 = c.travel, v0 = c.speed;
    const Vec3 d = stepSlidingClamp(c, Vec3(0, 0, F), h);
    const double v1 = (0.005 * v0 + h * (F - 200.0 * u0)) / (0.005 + h * 2.0 + h * h * 200.0);
    ASSERT_NEAR(c.speed, v1, 1e-15);
    ASSERT_NEAR(c.travel, u0 + h * v1, 1e-15);
    ASSERT_NEAR(d.z(), h * v1, 1e-15);
    ASSERT_EQ(d.x(), 0.0);
  }
  EXPECT_NEAR(c.travel, F / 200.0, 1e-9 * F / 200.0);
  EXPECT_NEAR(c.speed, 0.0, 1e-9);
}

// Only the pull's part along the axis moves it; the axis is normalised.
TEST(SlidingClamp, MovesAlongItsAxisOnly) {
  SlidingClamp c = clampWith(0.005, 1.0, 100.0, 0.0, Vec3(0, 0, 3));
  for (int k = 0; k < 3000; ++k) stepSlidingClamp(c, Vec3(5.0, -7.0, 0.2), 1e-3);
  EXPECT_NEAR(c.travel, 0.2 / 100.0, 1e-10);
  EXPECT_DOUBLE_EQ(c.def.axis.norm(), 1.0);
}

// Coulomb friction: a pull up to F_f never moves the clamp, not by a round-off; a
// larger pull moves it at (F - F_f) / c once the mass's transient has gone (m / c).
TEST(SlidingClamp, FrictionHoldsUpToItsForceThenSlidesAtTheExcessOverDamping) {
  SlidingClamp c = clampWith(0.005, 20.0, 0.0, 0.25);
  for (double F : {0.0, 0.1, -0.2, 0.25, -0.25}) {
    for (int k = 0; k < 100; ++k) stepSlidingClamp(c, Vec3(0, 0, F), 1e-3);
    EXPECT_EQ(c.travel, 0.0) << "F = " << F;
    EXPECT_EQ(c.speed, 0.0) << "F = " << F;
  }
  for (int k = 0; k < 200; ++k) stepSlidingClamp(c, Vec3(0, 0, -0.35), 1e-3);
  EXPECT_NEAR(c.speed, -0.1 / 20.0, 1e-9);
  // Released, it stops within the step: the friction takes the momentum m v = 2.5e-5 N s
  // against h F_f = 2.5e-4 N s.
  stepSlidingClamp(c, Vec3::Zero(), 1e-3);
  EXPECT_EQ(c.speed, 0.0);
}

// The explicit coupling's rule (tissue/clamp.hpp): a clamp on a stiffness k_t it does
// not see inside the step (a pull -k_t u lagged by one step) is stable for
// h^2 k_t < 4 m + 2 h c (the recurrence's trace against 1 + its determinant) and
// grows without bound above it.
TEST(SlidingClamp, LaggedTissueStiffnessLimitMatchesTheRule) {
  const double h = 1e-3, m = 0.005, c = 2.0;
  const double limit = (4.0 * m + 2.0 * h * c) / (h * h);
  auto grows = [&](double kt) {
    SlidingClamp s = clampWith(m, c, 0.0, 0.0);
    s.travel = 1e-6;
    for (int k = 0; k < 4000; ++k) {
      stepSlidingClamp(s, Vec3(0, 0, -kt * s.travel), h);
      if (std::abs(s.travel) > 1e-3) return true;
    }
    EXPECT_LT(std::abs(s.travel), 1e-6) << "k_t = " << kt;
    return false;
  };
  EXPECT_FALSE(grows(0.95 * limit));
  EXPECT_TRUE(grows(1.05 * limit));
}

TEST(SlidingClamp, BadInputNamesTheField) {
  auto where = [](SlidingClampDef d) {
    try {
      validate(d, "/tissue/pins/0/slide");
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("accepted");
  };
  SlidingClampDef d;
  EXPECT_EQ(where(d), "accepted");
  d.axis = Vec3::Zero();
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/axis");
  d = {};
  d.axis.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/axis");
  d = {};
  d.mass = 0.0;
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/mass");
  d = {};
  d.damping = -1.0;
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/damping");
  d = {};
  d.stiffness = std::numeric_limits<double>::infinity();
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/stiffness");
  d = {};
  d.friction = -0.1;
  EXPECT_EQ(where(d), "/tissue/pins/0/slide/friction");
  SlidingClamp c = makeSlidingClamp(SlidingClampDef{}, {0});
  EXPECT_THROW(stepSlidingClamp(c, Vec3(0, 0, std::nan("")), 1e-3), InputError);
  EXPECT_THROW(stepSlidingClamp(c, Vec3::Zero(), 0.0), InputError);
}

}  // namespace
}  // namespace sutura::tissue
