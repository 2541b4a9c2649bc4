// Frictional sliding through punctures: threshold, timing, monotonicity, handover.
#include "suture_test_util.hpp"

namespace sutura::suture {
namespace {

using testing::countEvents;
using testing::expectInvariants;

TEST(Sliding, NoSlideUnderTheThresholdThenSlidesWithinOneStep) {
  SutureDef def;
  def.sliding_threshold = 0.5;
  def.tension_rate = 2.0;
  SutureScene sc = straightStitch(def, {0.03});
  const double s0 = sc.state.punctures[0].s;
  std::vector<Event> ev;
  int limit_step = -1;
  for (int k = 0; k < 400; ++k) {
    sc.input.needle_point_W.x() -= 5e-3 * sc.input.dt;  // 5 mm/s away from the hole
    const double s_before = sc.state.punctures[0].s;
    const bool was_at_limit = sc.state.punctures[0].at_friction_limit;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    const double T = sc.state.tension.tension[0];
    if (limit_step < 0) {
      if (T <= def.sliding_threshold) {
        // Friction holds: the coordinate has not moved at all.
        ASSERT_EQ(sc.state.punctures[0].s, s0) << "step " << k << " T = " << T;
        ASSERT_EQ(testing::countEvents(ev, EventKind::kSliding), 0);
      }
      if (sc.state.punctures[0].at_friction_limit) limit_step = k;
    } else if (k == limit_step + 1) {
      ASSERT_TRUE(was_at_limit);
      EXPECT_GT(sc.state.punctures[0].s, s_before) << "must slide the step after the threshold is exceeded";
      EXPECT_LE(sc.state.punctures[0].s - s_before, sc.model.max_sliding_speed * sc.input.dt + 1e-15);
      EXPECT_EQ(countEvents(ev, EventKind::kSliding), 1);
    }
  }
  ASSERT_GE(limit_step, 0);
  // The threshold is crossed after threshold / rate of pulling (0.25 s), to one step.
  EXPECT_NEAR(limit_step * sc.input.dt, def.sliding_threshold / def.tension_rate, 2 * sc.input.dt);
  // Once sliding, the thread catches up with the needle at no more than the maximum
  // sliding speed and then follows it: it has given exactly the needle's over-reach.
  const double travelled = 5e-3 * 400 * sc.input.dt;
  EXPECT_NEAR(sc.state.punctures[0].s - s0, travelled, 1e-12);
  EXPECT_LE(sc.state.needle_overreach, 1e-12);
}

// Let go of (needle_held false), the needle's over-reach is reported and the
// thread holds its node back, but nobody pulls: the pull drops to zero at once, no
// tension, no sliding; held again, the pull builds from zero at its rate.
TEST(Sliding, ANeedleNobodyHoldsIsNotPulled) {
  SutureDef def;
  def.sliding_threshold = 0.5;
  def.tension_rate = 2.0;
  SutureScene sc = straightStitch(def, {0.03});
  const double s0 = sc.state.punctures[0].s;
  std::vector<Event> ev;
  auto pullOneStep = [&] {
    sc.input.needle_point_W.x() -= 5e-3 * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
  };
  for (int k = 0; k < 100; ++k) pullOneStep();
  ASSERT_NEAR(sc.state.pull, 100 * def.tension_rate * sc.input.dt, 1e-12);
  ASSERT_GT(sc.state.tension.tension[0], 0.1);
  sc.input.needle_held = false;
  for (int k = 0; k < 50; ++k) {
    pullOneStep();
    EXPECT_EQ(sc.state.pull, 0.0) << k;
    EXPECT_EQ(sc.state.tension.tension[0], 0.0) << k;
    EXPECT_EQ(sc.state.punctures[0].s, s0) << k;
    EXPECT_GT(sc.state.needle_overreach, 0.0) << k;
  }
  EXPECT_EQ(countEvents(ev, EventKind::kSliding), 0);
  sc.input.needle_held = true;
  pullOneStep();
  EXPECT_NEAR(sc.state.pull, def.tension_rate * sc.input.dt, 1e-15);
}

TEST(Sliding, TensionNonIncreasingAwayFromThePulledEnd) {
  SutureDef def;
  def.sliding_threshold = 0.3;
  SutureScene sc = straightStitch(def, {0.02, 0.04, 0.06});
  std::vector<Event> ev;
  for (int k = 0; k < 700; ++k) {
    sc.input.needle_point_W.x() -= 2e-3 * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    const auto& T = sc.state.tension.tension;
    for (size_t i = 0; i + 1 < T.size(); ++i) {
      ASSERT_GE(T[i] + 1e-9, T[i + 1]) << "step " << k << " span " << i;
      // A hole holds at most the threshold's worth of tension difference (plus, while
      // sliding, a share of the one step's pull increment the holes cannot hold).
      ASSERT_LE(T[i] - T[i + 1], def.sliding_threshold + def.tension_rate * sc.input.dt) << "step " << k;
    }
    ASSERT_GE(T.back(), 0.0);
  }
  // By 1.4 s the pull (2 N/s) passed 3 x 0.3 N: all three holes slip together.
  EXPECT_GT(countEvents(ev, EventKind::kSliding), 0);
  EXPECT_NEAR(sc.state.tension.tension[0], 3 * def.sliding_threshold, 2 * def.tension_rate * sc.input.dt);
}

TEST(Sliding, ConstantSpeedPullGivesMonotoneTension) {
  SutureDef def;
  def.sliding_threshold = 0.05;  // two gripping holes: slides once the pull passes 0.1 N
  SutureScene sc = straightStitch(def, {0.03, 0.06});
  std::vector<Event> ev;
  double previous = sc.state.tension.tension[0];
  ASSERT_GE(previous, 0.0);
  for (int k = 0; k < 100; ++k) {
    sc.input.needle_point_W.x() -= 4e-3 * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
    const double T = sc.state.tension.tension[0];
    ASSERT_TRUE(std::isfinite(T));
    ASSERT_GE(T, 0.0) << "step " << k;
    ASSERT_GE(T, previous) << "step " << k;
    previous = T;
  }
  EXPECT_GT(countEvents(ev, EventKind::kSliding), 0);  // it did reach the threshold and slide
}

TEST(Sliding, HandoverToTheNextNodeIsContinuousInForce) {
  SutureDef def;
  def.sliding_threshold = 0.05;
  SutureScene sc = straightStitch(def, {0.0304});
  std::vector<Event> ev;
  int handovers = 0;
  for (int k = 0; k < 400; ++k) {
    const double T_before = sc.state.tension.tension[0];
    const Vec3 load_before = sc.state.tension.load_W[1];
    ev.clear();
    sc.input.needle_point_W.x() -= 5e-3 * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    if (countEvents(ev, EventKind::kConstraintHandover) > 0) {
      ++handovers;
      // No jump: at most what the pull adds in one step.
      EXPECT_LE(std::abs(sc.state.tension.tension[0] - T_before), def.tension_rate * sc.input.dt + 1e-12);
      EXPECT_LE((sc.state.tension.load_W[1] - load_before).norm(), def.tension_rate * sc.input.dt + 1e-12);
    }
  }
  EXPECT_GE(handovers, 1);  // 5 mm/s for ~0.4 s crosses the node at 31 mm
}

TEST(Sliding, PullRateIsIndependentOfTheStep) {
  // The same 0.2 s of holding the needle beyond reach gives the same tension at any dt.
  double at[2];
  int i = 0;
  for (double dt : {1e-3, 0.25e-3}) {
    SutureDef def;
    def.sliding_threshold = 10.0;  // never slides here
    SutureScene sc = straightStitch(def, {0.03}, dt);
    sc.input.needle_point_W.x() = -1e-3;  // beyond reach from now on
    std::vector<Event> ev;
    const int steps = static_cast<int>(std::lround(0.2 / dt));
    for (int k = 0; k < steps; ++k) step(sc.model, sc.state, sc.input, ev);
    at[i++] = sc.state.tension.tension[0];
  }
  // 2 N/s for 0.2 s; the friction regularisation biases the tension by < 1e-9 relative.
  EXPECT_NEAR(at[0], 0.4, 1e-9);
  EXPECT_NEAR(at[1], 0.4, 1e-9);
}

// The running stitch (four holes, 3 mm of slack in each span) pulled steadily away:
// a slide that only takes up the slack in front of a grip that still holds must not
// freeze the pull. It used to: the pull stopped at one threshold (0.30 N) while the
// needle ran on, 21 mm past the thread's reach after 1.4 s. The pull rises until every
// grip slides (four thresholds), and the thread then keeps up with the needle.
TEST(Sliding, APullCutShortByAHoldingGripRisesUntilThatGripSlides) {
  SutureScene sc = runningStitch();
  const SutureDef def;
  std::vector<double> s0;
  for (const Puncture& p : sc.state.punctures) s0.push_back(p.s);
  std::vector<Event> ev;
  double worst_reach = 0.0;
  for (int k = 0; k < 1400; ++k) {
    sc.input.needle_point_W += Vec3(-20e-3, 0.0, 10e-3) * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    if (k >= 1300) worst_reach = std::max(worst_reach, sc.state.needle_overreach);
  }
  EXPECT_LE(worst_reach, 1e-9);
  EXPECT_NEAR(sc.state.pull, 4 * def.sliding_threshold, def.tension_rate * sc.input.dt);
  for (std::size_t c = 0; c < s0.size(); ++c) EXPECT_GT(sc.state.punctures[c].s, s0[c] + 10e-3) << "hole " << c;
}

}  // namespace
}  // namespace sutura::suture
