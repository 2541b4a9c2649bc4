// Whole steps of the thread: invariants after every step, hanging slack, free thread,
// render data, force feedback and determinism.
#include "suture_test_util.hpp"

#include <cstring>

namespace sutura::suture {
namespace {

using testing::expectInvariants;

// The running stitch with the needle drawn away along a curve while the tissue (the
// holes) drifts and the incision closes a little: taut and slack spans, sliding, handovers.
std::vector<Event> runRunningStitch(SutureScene& sc, int steps, std::vector<double>* tension_trace = nullptr) {
  std::vector<Event> ev;
  const std::vector<Vec3> holes0 = sc.input.puncture_points_W;
  const Vec3 needle0 = sc.input.needle_point_W;
  for (int k = 0; k < steps; ++k) {
    const double t = (k + 1) * sc.input.dt;
    sc.input.needle_point_W = needle0 + Vec3(-20e-3 * t, 5e-3 * std::sin(3.0 * t), 10e-3 * t);
    // The tissue moves rigidly (as a whole) and its lips close: chords never grow, as
    // the engine's distance bound would ensure.
    const Vec3 drift(0.5e-3 * std::sin(2.0 * t), 0.0, 0.3e-3 * std::sin(5.0 * t));
    for (size_t c = 0; c < holes0.size(); ++c) {
      const double closing = 1.0 - 0.1 * std::min(1.0, t);  // lips move 10 % closer
      sc.input.puncture_points_W[c] = Vec3(holes0[c].x(), closing * holes0[c].y(), holes0[c].z()) + drift;
    }
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    if (tension_trace)
      for (double T : sc.state.tension.tension) tension_trace->push_back(T);
  }
  return ev;
}

TEST(ThreadStep, InvariantsHoldEveryStepOfARunningStitch) {
  SutureScene sc = runningStitch();
  expectInvariants(sc.model, sc.state);
  const std::vector<Event> ev = runRunningStitch(sc, 1500);
  EXPECT_EQ(testing::countEvents(ev, EventKind::kInstability), 0);
  EXPECT_GT(testing::countEvents(ev, EventKind::kSliding), 0);
  EXPECT_GT(testing::countEvents(ev, EventKind::kConstraintHandover), 0);
  EXPECT_EQ(sc.state.warning_count, 0);
  EXPECT_LE(sc.state.tension.residual, 2.0 * sc.model.tension_rate * sc.input.dt + 1e-9);
}

TEST(ThreadStep, SlackSpansHangBelowTheirChord) {
  SutureScene sc = runningStitch();
  const auto& st = sc.state;
  int slack = 0;
  for (size_t c = 1; c < st.punctures.size(); ++c) {
    if (st.problem.span_taut[c]) continue;
    ++slack;
    const int a = st.hole_link[c - 1] + 1, b = st.hole_link[c];
    const Vec3 mid = st.x_W.col((a + b) / 2);
    const Vec3 chord_mid = 0.5 * (st.punctures[c - 1].point_W + st.punctures[c].point_W);
    EXPECT_LT(mid.z(), chord_mid.z() - 0.5e-3) << "span " << c;
  }
  EXPECT_EQ(slack, 3);
}

TEST(ThreadStep, FreeThreadFollowsTheNeedleAndHangs) {
  const SutureModel m = makeModel(SutureDef{});
  SutureState st = makeState(m, Vec3::Zero(), Vec3::UnitX());
  SutureInput in;
  std::vector<Event> ev;
  for (int k = 0; k < 2000; ++k) {
    in.needle_point_W = Vec3(0.0, 1e-2 * std::sin(1e-3 * k), 0.0);
    step(m, st, in, ev);
    expectInvariants(m, st);
  }
  EXPECT_EQ((st.x_W.col(0) - in.needle_point_W).norm(), 0.0);
  EXPECT_LT(st.x_W.col(m.link_count).z(), -0.09);  // after 2 s the tail hangs down
  EXPECT_EQ(feedbackForce(st), Vec3::Zero());
}

TEST(ThreadStep, RenderDataAndFeedback) {
  SutureDef def;
  def.sliding_threshold = 5.0;
  SutureScene sc = straightStitch(def, {0.03, 0.06});
  std::vector<Event> ev = testing::pullSteps(sc, Vec3(-1e-2, 0, 0), 200);
  RenderData rd;
  renderData(sc.model, sc.state, rd);
  ASSERT_EQ(rd.polyline_W.cols(), sc.model.nodeCount() + 2);  // nodes and the two holes
  ASSERT_EQ(static_cast<int>(rd.segment_tension.size()), rd.polyline_W.cols() - 1);
  const double T0 = sc.state.tension.tension[0];
  EXPECT_GT(T0, 0.3);
  EXPECT_EQ(rd.segment_tension.front(), T0);
  EXPECT_EQ(rd.segment_tension.back(), 0.0);  // free tail
  // The holes are on the polyline, in order of arc length.
  double length = 0.0;
  for (int i = 1; i < rd.polyline_W.cols(); ++i) length += (rd.polyline_W.col(i) - rd.polyline_W.col(i - 1)).norm();
  EXPECT_LE(length, sc.model.total_length + 1e-12);
  const Vec3 f = feedbackForce(sc.state);
  EXPECT_NEAR(f.norm(), T0, 1e-12);
  EXPECT_GT(f.x(), 0.0);  // pulls the needle back toward the holes
}

TEST(ThreadStep, DeterministicBitForBit) {
  std::vector<double> trace[2];
  Points3 x[2];
  for (int r = 0; r < 2; ++r) {
    SutureScene sc = runningStitch();
    runRunningStitch(sc, 600, &trace[r]);
    x[r] = sc.state.x_W;
  }
  ASSERT_EQ(trace[0].size(), trace[1].size());
  EXPECT_EQ(std::memcmp(trace[0].data(), trace[1].data(), trace[0].size() * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(x[0].data(), x[1].data(), x[0].size() * sizeof(double)), 0);
}

}  // namespace
}  // namespace sutura::suture
