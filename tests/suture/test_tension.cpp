// Algorithm 1: tensions, hole reactions and the knot's reaction against statics.
#include "suture_test_util.hpp"

#include <sutura/suture/tension.hpp>

namespace sutura::suture {
namespace {

using testing::expectInvariants;
using testing::pullSteps;

// Pulls the needle away along `away` until the user's pull reaches T.
void pullTo(SutureScene& sc, const Vec3& away, double T) {
  std::vector<Event> ev;
  for (int k = 0; k < 100000 && sc.state.pull < T; ++k) {
    sc.input.needle_point_W += 1e-5 * away;
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
  }
  ASSERT_GE(sc.state.pull, T);
}

TEST(TensionKernel, StraightThreadFrictionlessKnotSeated) {
  // Needle, three holes on a line, knot at the third: every span carries the pull.
  TensionProblem p;
  const Vec3 e = Vec3(1, -2, 0.5).normalized();
  p.span_direction_W = {e, e, e};
  p.span_taut = {1, 1, 1};
  p.external_force_W = {-1.7 * e, Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
  p.hole_tangent_W = {Vec3::Zero(), e, e, e};
  p.sliding_threshold = {0, 0, 0, 0};
  p.knot_seated = true;
  TensionSolution s;
  TensionWorkspace ws;
  solveTension(p, s, ws);
  for (double T : s.tension) EXPECT_NEAR(T, 1.7, 1e-12);
  EXPECT_NEAR(s.knot_bearing, 1.7, 1e-12);
  EXPECT_LE(s.load_W[1].norm(), 1e-12);
  EXPECT_LE(s.load_W[2].norm(), 1e-12);
  EXPECT_LE((s.load_W[3] + 1.7 * e).norm(), 1e-12);  // the knot drags its hole toward the needle
  EXPECT_LE((s.load_W[0] - 1.7 * e).norm(), 1e-12);  // the needle is pulled toward the holes
  EXPECT_LE(s.residual, 1e-12);
}

TEST(TensionKernel, FrictionSharesTheLoadAndSaturates) {
  // Two gripping holes, free tail: below 2 tau they share the pull equally (least-norm);
  // above, both grip at tau and the rest is left unbalanced (the thread accelerates).
  const Vec3 e = Vec3::UnitX();
  TensionProblem p;
  p.span_direction_W = {e, e};
  p.span_taut = {1, 1};
  p.hole_tangent_W = {Vec3::Zero(), e, e};
  p.sliding_threshold = {0, 0.5, 0.5};
  TensionSolution s;
  TensionWorkspace ws;
  p.external_force_W = {-0.6 * e, Vec3::Zero(), Vec3::Zero()};
  solveTension(p, s, ws);
  EXPECT_NEAR(s.tension[0], 0.6, 1e-6);
  EXPECT_NEAR(s.tension[1], 0.3, 1e-6);
  EXPECT_NEAR(s.friction[1], 0.3, 1e-6);
  EXPECT_NEAR(s.friction[2], 0.3, 1e-6);
  EXPECT_FALSE(s.at_friction_limit[1]);
  EXPECT_LE(s.residual, 1e-6);
  p.external_force_W = {-1.4 * e, Vec3::Zero(), Vec3::Zero()};
  solveTension(p, s, ws);
  EXPECT_TRUE(s.at_friction_limit[1] && s.at_friction_limit[2]);
  EXPECT_NEAR(s.friction[1], 0.5, 1e-12);
  EXPECT_NEAR(s.friction[2], 0.5, 1e-12);
  EXPECT_GE(s.tension[0], s.tension[1]);
  EXPECT_GT(s.residual, 0.1);  // 0.4 N the holes cannot hold
}

// The solve starts from the last one's holes at their limit; a hole that should grip
// below its limit now is let go again. Pulls going up and down through the holes'
// thresholds: each answer is a fresh workspace's (the bounded problem has one answer),
// which and how many holes are at their limit exactly, the forces to 1e-6 N: the split
// of the grip among holes is set only by the 1e-5 regularisation rows, through normal
// equations of condition ~1e10, so two paths to it agree to ~1e-7 N, not to 1e-16.
TEST(TensionKernel, AWarmStartFromLastStepsSlidingHolesGivesTheColdAnswer) {
  const Vec3 e = Vec3::UnitX();
  TensionProblem p;
  p.span_direction_W = {e, Vec3(1, 0.2, 0).normalized(), e};
  p.span_taut = {1, 1, 1};
  p.hole_tangent_W = {Vec3::Zero(), e, e, e};
  p.sliding_threshold = {0, 0.5, 0.3, 0.4};
  TensionSolution warm, cold;
  TensionWorkspace ws;
  for (double pull : {0.2, 1.6, 0.5, 1.1, 0.1, 2.0, 0.9, 0.0, 1.3}) {
    p.external_force_W = {-pull * e, Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
    solveTension(p, warm, ws);
    TensionWorkspace fresh;
    solveTension(p, cold, fresh);
    EXPECT_TRUE(warm.converged && cold.converged) << pull;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(warm.tension[k], cold.tension[k], 1e-6) << pull;
    for (int c = 1; c < 4; ++c) {
      EXPECT_NEAR(warm.friction[c], cold.friction[c], 1e-6) << pull;
      EXPECT_EQ(warm.at_friction_limit[c], cold.at_friction_limit[c]) << pull << " hole " << c;
      EXPECT_LE(warm.friction[c], p.sliding_threshold[c] + 1e-12);
    }
    EXPECT_NEAR(warm.residual, cold.residual, 1e-6) << pull;
  }
}

TEST(Tension, StraightThroughThreeHolesKnotSeatedFrictionless) {
  SutureDef def;
  def.sliding_threshold = 0.0;
  def.tension_rate = 2.0;  // 2 mN per 1 ms step: the pull lands within 0.2 % of T
  const SutureModel probe = makeModel(def);
  SutureScene sc = straightStitch(def, {0.03, 0.06, probe.knot_seat_arc - 1e-6});
  const double T = 1.0;
  pullTo(sc, -Vec3::UnitX(), T);
  ASSERT_TRUE(sc.state.knot_seated);
  const TensionSolution& s = sc.state.tension;
  const double P = sc.state.pull;  // within one rate * dt of T
  EXPECT_NEAR(P, T, 0.01 * T);
  for (double Tk : s.tension) EXPECT_NEAR(Tk, P, 0.01 * P);
  EXPECT_LT(s.load_W[1].norm(), 0.01 * P);
  EXPECT_LT(s.load_W[2].norm(), 0.01 * P);
  EXPECT_NEAR(s.load_W[3].norm(), P, 0.01 * P);
  EXPECT_NEAR(s.load_W[3].x(), -P, 0.01 * P);  // toward the needle
  EXPECT_NEAR(feedbackForce(sc.state).x(), P, 0.01 * P);
  EXPECT_LE(s.residual, 1e-9);
}

TEST(Tension, NinetyDegreeBendGivesRootTwoReaction) {
  SutureDef def;
  def.link_count = 200;  // 0.5 mm links: the bend's discretisation is below 0.5 %
  def.sliding_threshold = 0.0;
  def.tension_rate = 2.0;  // 2 mN per 1 ms step: the pull lands within 0.2 % of T
  SutureModel model = makeModel(def);
  const double s1 = 0.04, s2 = model.knot_seat_arc - 1e-6;
  SutureScene sc{model, makeState(model, Vec3(0, s1, 0), -Vec3::UnitY()), {}};
  addPuncture(sc.model, sc.state, Vec3::Zero(), s1);
  addPuncture(sc.model, sc.state, Vec3(s2 - s1, 0, 0), s2);
  sc.input.dt = 1e-3;
  sc.input.needle_point_W = Vec3(0, s1, 0);
  sc.input.puncture_points_W = {sc.state.punctures[0].point_W, sc.state.punctures[1].point_W};
  const double T = 1.0;
  pullTo(sc, Vec3::UnitY(), T);
  ASSERT_TRUE(sc.state.knot_seated);
  const TensionSolution& s = sc.state.tension;
  const double P = sc.state.pull;
  EXPECT_NEAR(s.tension[0], P, 0.01 * P);
  EXPECT_NEAR(s.tension[1], P, 0.01 * P);
  EXPECT_NEAR(s.load_W[1].norm(), std::sqrt(2.0) * P, 0.01 * std::sqrt(2.0) * P);
  // The corner is pulled toward the needle (+y) and toward the knot's hole (+x).
  EXPECT_GT(s.load_W[1].normalized().dot(Vec3(1, 1, 0).normalized()), 0.9999);
  EXPECT_NEAR(s.load_W[2].norm(), P, 0.01 * P);
}

TEST(Tension, SlackSpanCarriesNothing) {
  SutureDef def;
  SutureScene sc = straightStitch(def, {0.03, 0.06});
  // Bring the second hole 5 mm closer: span 1 goes slack and hangs.
  sc.input.puncture_points_W[1] = Vec3(0.055, 0, 0);
  std::vector<Event> ev;
  for (int k = 0; k < 50; ++k) {
    sc.input.needle_point_W.x() -= 1e-5;
    step(sc.model, sc.state, sc.input, ev);
  }
  EXPECT_EQ(sc.state.problem.span_taut[1], 0);
  EXPECT_EQ(sc.state.tension.tension[1], 0.0);
  EXPECT_GT(sc.state.tension.tension[0], 0.0);
  const int mid = (sc.state.hole_link[0] + sc.state.hole_link[1]) / 2;
  EXPECT_LT(sc.state.x_W.col(mid).z(), -1e-3);  // hangs under gravity (-z)
}

}  // namespace
}  // namespace sutura::suture
