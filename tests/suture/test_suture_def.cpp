// SutureDef validation: every bad field is rejected with an InputError naming it.
#include <sutura/suture/thread.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

namespace sutura::suture {
namespace {

// Expects an InputError whose where() is `field` and whose message mentions `text`.
template <class F>
void expectInputError(F&& f, const std::string& field, const std::string& text) {
  try {
    f();
    FAIL() << "expected InputError for " << field;
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), field) << e.what();
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

TEST(SutureDef, DefaultsAreValidAndGiveOneMillimetreLinks) {
  const SutureModel m = makeModel(SutureDef{});
  EXPECT_EQ(m.link_count, 100);
  EXPECT_DOUBLE_EQ(m.link_length, 1e-3);
  EXPECT_DOUBLE_EQ(m.total_length, 0.1);
  EXPECT_DOUBLE_EQ(m.knot_seat_arc, 0.1 - 0.3e-3);
}

TEST(SutureDef, LinkLengthAloneDefinesTheThread) {
  SutureDef d;
  d.total_length = 0.0;
  d.link_length = 0.5e-3;
  d.link_count = 40;
  const SutureModel m = makeModel(d);
  EXPECT_DOUBLE_EQ(m.total_length, 0.02);
}

TEST(SutureDef, ZeroOrNegativeLinkCount) {
  for (int n : {0, -3}) {
    SutureDef d;
    d.link_count = n;
    expectInputError([&] { makeModel(d); }, "SutureDef::link_count", "must be positive");
  }
}

TEST(SutureDef, ZeroOrNegativeLength) {
  SutureDef d;
  d.link_length = -1e-3;
  expectInputError([&] { makeModel(d); }, "SutureDef::link_length", "must be positive");
  d = SutureDef{};
  d.total_length = -0.1;
  expectInputError([&] { makeModel(d); }, "SutureDef::total_length", "must be positive");
  d = SutureDef{};
  d.total_length = 0.0;
  d.link_length = 0.0;
  expectInputError([&] { makeModel(d); }, "SutureDef::link_length", "both are 0");
}

TEST(SutureDef, InconsistentLinkAndTotalLength) {
  SutureDef d;
  d.link_length = 2e-3;  // 100 x 2 mm is not 0.1 m
  expectInputError([&] { makeModel(d); }, "SutureDef::total_length", "give only one");
}

TEST(SutureDef, KnotLargerThanTheThread) {
  SutureDef d;
  d.knot_size = 0.1;  // as long as the whole thread
  expectInputError([&] { makeModel(d); }, "SutureDef::knot_size", "larger than the thread");
  d.knot_size = 0.5;
  expectInputError([&] { makeModel(d); }, "SutureDef::knot_size", "larger than the thread");
}

TEST(SutureDef, KnotNoThickerThanTheThreadWouldSlipThrough) {
  SutureDef d;
  d.knot_size = 2.0 * d.thread_radius;
  expectInputError([&] { makeModel(d); }, "SutureDef::knot_size", "slips through");
}

TEST(SutureDef, NonFiniteValues) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  SutureDef d;
  d.total_length = inf;
  expectInputError([&] { makeModel(d); }, "SutureDef::total_length", "finite");
  d = SutureDef{};
  d.thread_radius = nan;
  expectInputError([&] { makeModel(d); }, "SutureDef::thread_radius", "finite");
  d = SutureDef{};
  d.sliding_threshold = nan;
  expectInputError([&] { makeModel(d); }, "SutureDef::sliding_threshold", "finite");
  d = SutureDef{};
  d.tension_rate = inf;
  expectInputError([&] { makeModel(d); }, "SutureDef::tension_rate", "finite");
  d = SutureDef{};
  d.gravity.y() = nan;
  expectInputError([&] { makeModel(d); }, "SutureDef::gravity", "finite");
}

TEST(SutureDef, OtherRanges) {
  SutureDef d;
  d.thread_radius = 0.0;
  expectInputError([&] { makeModel(d); }, "SutureDef::thread_radius", "positive");
  d = SutureDef{};
  d.sliding_threshold = -0.1;
  expectInputError([&] { makeModel(d); }, "SutureDef::sliding_threshold", ">= 0");
  d = SutureDef{};
  d.tension_rate = 0.0;
  expectInputError([&] { makeModel(d); }, "SutureDef::tension_rate", "positive");
  d = SutureDef{};
  d.tail_relax_time = -1.0;
  expectInputError([&] { makeModel(d); }, "SutureDef::tail_relax_time", "positive");
}

TEST(SutureInputChecks, BadPuncturesAndSteps) {
  const SutureModel m = makeModel(SutureDef{});
  SutureState st = makeState(m, Vec3::Zero(), Vec3::UnitX());
  expectInputError([&] { addPuncture(m, st, Vec3::Zero(), -1e-3); }, "addPuncture::s", "must be in");
  expectInputError([&] { addPuncture(m, st, Vec3::Zero(), m.knot_seat_arc); }, "addPuncture::s", "must be in");
  addPuncture(m, st, Vec3(0.01, 0, 0), 0.01);
  expectInputError([&] { addPuncture(m, st, Vec3(0.012, 0, 0), 0.012); }, "addPuncture::s", "within");
  SutureInput in;
  in.dt = 0.0;
  std::vector<Event> ev;
  expectInputError([&] { step(m, st, in, ev); }, "SutureInput::dt", "positive");
  in.dt = 1e-3;
  in.puncture_points_W = {Vec3::Zero(), Vec3::Zero()};
  expectInputError([&] { step(m, st, in, ev); }, "SutureInput::puncture_points_W", "1 punctures");
  in.puncture_points_W = {Vec3(std::nan(""), 0, 0)};
  expectInputError([&] { step(m, st, in, ev); }, "SutureInput::puncture_points_W", "not finite");
}

}  // namespace
}  // namespace sutura::suture
