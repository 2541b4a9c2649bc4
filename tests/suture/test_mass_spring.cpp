// Where mass-spring sutures fail, measured: explicit critical steps (uniform and
// non-uniform) against 2 / sqrt(lambda_max(M^-1 K)), blow-up at real stiffness and a
// real-time step, and the implicit thread's stretch that rigid links do not have.
#include "suture_test_util.hpp"

#include <sutura/suture/mass_spring.hpp>

#include <cstdio>

namespace sutura::suture {
namespace {

struct Measured {
  double predicted, measured, L_min, L_mean;
};

Measured criticalStep(bool non_uniform) {
  MassSpringDef def;
  def.non_uniform = non_uniform;
  const MassSpringThread m = makeMassSpring(def);
  const MassSpringState s = restState(m, Vec3::Zero(), Vec3::UnitX());
  const double lambda = maxEigenMinvK(m, s);
  Measured r;
  r.predicted = 2.0 / std::sqrt(lambda);
  r.measured = measureCriticalStep(m, s, 0.5 * r.predicted, 1.5 * r.predicted);
  r.L_min = *std::min_element(m.rest_length.begin(), m.rest_length.end());
  r.L_mean = def.total_length / def.segment_count;
  return r;
}

TEST(MassSpring, SameLengthAndMassAsTheRigidThread) {
  MassSpringDef def;
  def.non_uniform = true;
  const MassSpringThread m = makeMassSpring(def);
  double L = 0.0, M = 0.0, lo = 1e9, hi = 0.0;
  for (double l : m.rest_length) {
    L += l;
    lo = std::min(lo, l);
    hi = std::max(hi, l);
  }
  for (double mi : m.mass) M += mi;
  EXPECT_NEAR(L, def.total_length, 1e-15);
  EXPECT_NEAR(M, def.linear_density * def.total_length, 1e-18);
  const double mean = def.total_length / def.segment_count;
  EXPECT_GE(lo, 0.2 * mean * 0.9);  // [0.2, 2] x mean before the rescale to total length
  EXPECT_LE(hi, 2.0 * mean * 1.1);
}

TEST(MassSpring, ExplicitCriticalStepMatchesThePowerIterationEstimate) {
  const Measured u = criticalStep(false), n = criticalStep(true);
  std::printf("uniform:     predicted %.6e s measured %.6e s\n", u.predicted, u.measured);
  std::printf("non-uniform: predicted %.6e s measured %.6e s\n", n.predicted, n.measured);
  std::printf("ratio non-uniform/uniform %.4f; L_min/L_mean %.4f\n", n.measured / u.measured, n.L_min / n.L_mean);
  EXPECT_NEAR(u.measured / u.predicted, 1.0, 0.01);
  EXPECT_NEAR(n.measured / n.predicted, 1.0, 0.01);
  // Non-uniform segments are less stable. For lumped masses the highest mode sits on the
  // shortest spring and its two (heavier) end masses, so the ratio scales like
  // sqrt(L_min (L_min + L_neighbour)) / L_mean rather than L_min / L_mean: docs/suture.md.
  EXPECT_LT(n.measured, 0.8 * u.measured);
  // At 4-0 stiffness the explicit step is microseconds: far below a 1 ms real-time step.
  EXPECT_LT(u.measured, 1e-5);
}

TEST(MassSpring, ExplicitFailsAtARealTimeStepAndIsDetected) {
  MassSpringDef def;
  def.gravity = Vec3(0, 0, -9.81);
  const MassSpringThread m = makeMassSpring(def);
  MassSpringState s = restState(m, Vec3::Zero(), Vec3::UnitX());
  const MassSpringReport r = simulate(m, s, MassSpringIntegrator::kExplicit, 1e-3, 1000, Vec3(1.0, 0, 0));
  EXPECT_FALSE(r.stable);
  EXPECT_LT(r.steps_taken, 50);
  EXPECT_FALSE(r.detail.empty());
  EXPECT_TRUE(s.x_W.allFinite());
  EXPECT_TRUE(s.v_W.allFinite());
  std::printf("explicit at 1 ms: %s after %d steps\n", r.detail.c_str(), r.steps_taken);
}

TEST(MassSpring, ImplicitIsStableButStretchesByTLOverEA) {
  MassSpringDef def;
  const MassSpringThread m = makeMassSpring(def);
  MassSpringState s = restState(m, Vec3::Zero(), Vec3::UnitX());
  const double T = 1.0;
  const MassSpringReport r = simulate(m, s, MassSpringIntegrator::kImplicit, 1e-3, 3000, Vec3(T, 0, 0));
  ASSERT_TRUE(r.stable) << r.detail;
  const double stretch = chainLength(s) - def.total_length;
  const double expected = T * def.total_length / def.axial_stiffness;
  std::printf("implicit at 1 ms: stretch %.6e m, T L / EA = %.6e m\n", stretch, expected);
  EXPECT_NEAR(stretch, expected, 0.01 * expected);

  // The rigid-link thread pulled with the same tension keeps its length exactly.
  SutureDef sd;
  sd.sliding_threshold = 0.0;
  sd.tension_rate = 20.0;
  const SutureModel probe = makeModel(sd);
  SutureScene sc = straightStitch(sd, {0.03, probe.knot_seat_arc - 1e-6});
  std::vector<Event> ev;
  while (sc.state.pull < T) {
    sc.input.needle_point_W.x() -= 1e-5;
    step(sc.model, sc.state, sc.input, ev);
  }
  ASSERT_TRUE(sc.state.knot_seated);
  RenderData rd;  // the thread's polyline, holes included
  renderData(sc.model, sc.state, rd);
  double L = 0.0;
  for (int i = 1; i < rd.polyline_W.cols(); ++i) L += (rd.polyline_W.col(i) - rd.polyline_W.col(i - 1)).norm();
  std::printf("rigid links pulled with %.3f N: length - L = %.3e m\n", sc.state.tension.tension[0], L - sc.model.total_length);
  EXPECT_NEAR(L, sc.model.total_length, 1e-15 * sc.model.link_count);
  EXPECT_GE(sc.state.tension.tension[0], T);
}

}  // namespace
}  // namespace sutura::suture
