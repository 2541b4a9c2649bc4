// The tail knot: it never passes a puncture, seats once, and then the pull loads tissue.
#include "suture_test_util.hpp"

namespace sutura::suture {
namespace {

using testing::countEvents;
using testing::expectInvariants;

TEST(Knot, SeatsOnceNeverPassesAndThenLoadsTheTissue) {
  SutureDef def;
  def.sliding_threshold = 0.05;
  SutureScene sc = straightStitch(def, {0.02, 0.05});
  std::vector<Event> ev;
  double s_last_prev = sc.state.punctures.back().s;
  int seated_step = -1;
  for (int k = 0; k < 2500; ++k) {
    sc.input.needle_point_W.x() -= 40e-3 * sc.input.dt;  // 40 mm/s: 100 mm in 2.5 s
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    const double s_last = sc.state.punctures.back().s;
    ASSERT_LE(s_last, sc.model.knot_seat_arc) << "step " << k;
    ASSERT_GE(s_last, s_last_prev);
    s_last_prev = s_last;
    if (seated_step < 0 && sc.state.knot_seated) seated_step = k;
  }
  ASSERT_GE(seated_step, 0);
  EXPECT_EQ(countEvents(ev, EventKind::kKnotSeated), 1);
  EXPECT_EQ(sc.state.punctures.back().s, sc.model.knot_seat_arc);
  // After seating the thread cannot move, so the user's pull keeps rising at the rate
  // and the knot's hole carries the reaction: the last span's tension, toward the needle.
  const TensionSolution& s = sc.state.tension;
  EXPECT_GT(sc.state.pull, 1.0);
  EXPECT_NEAR(s.knot_bearing, s.tension.back(), 1e-9);
  EXPECT_NEAR(s.load_W.back().x(), -s.tension.back(), 1e-9);
  // Friction in the other hole is indeterminate behind a seated knot (least-norm: the
  // knot takes it); whatever it holds is within the threshold.
  EXPECT_GE(s.tension.front(), s.tension.back() - 1e-12);
  EXPECT_LE(s.tension.front() - s.tension.back(), def.sliding_threshold + 1e-9);
}

TEST(Knot, CannotPassEvenWithAHugeStep) {
  SutureDef def;
  def.sliding_threshold = 0.0;
  SutureScene sc = straightStitch(def, {0.03});
  sc.input.dt = 0.1;
  std::vector<Event> ev;
  for (int k = 0; k < 20; ++k) {
    sc.input.needle_point_W.x() -= 0.2;  // far more thread than there is, every step
    step(sc.model, sc.state, sc.input, ev);
    expectInvariants(sc.model, sc.state);
    ASSERT_LE(sc.state.punctures.back().s, sc.model.knot_seat_arc);
    // Sliding is capped at max_sliding_speed, even for a 0.1 s step.
    ASSERT_LE(sc.state.punctures.back().s, 0.03 + (k + 1) * sc.model.max_sliding_speed * sc.input.dt + 1e-12);
  }
  EXPECT_TRUE(sc.state.knot_seated);
  EXPECT_GT(sc.state.needle_overreach, 0.1);  // the thread holds the needle back
  EXPECT_EQ(countEvents(ev, EventKind::kKnotSeated), 1);
}

}  // namespace
}  // namespace sutura::suture
