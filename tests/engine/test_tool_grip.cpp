// Grasp, release and regrasp through the World (a tool's "grip" list, or
// World::releaseTool / graspTool): the suture scene's needle let go on its way to
// the wall is taken again where it is, and the stitch completes.
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace sutura {
namespace {

const std::string kScene = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture.json";

int count(const std::vector<Event>& events, EventKind kind) {
  return static_cast<int>(std::count_if(events.begin(), events.end(), [&](const Event& e) { return e.kind == kind; }));
}

// Released at 5 ms, on its way to the wall, and grasped again at 20 ms: free, the
// needle keeps the hand's motion as a rigid body would (turning about its own centre
// of mass instead of the hand's pivot); taken again where it is, it does not jump,
// and the stitch goes on to four punctures and a seated knot.
TEST(ToolGrip, NeedleReleasedInFlightIsRegraspedAndTheStitchCompletes) {
  SceneDef scene = loadSceneFile(kScene);
  scene.tools[0].grip = {{0.005, false}, {0.020, true}};
  scene.duration = 3.3;
  World world(scene);
  std::vector<Event> events;
  double worst_step = 0.0, held_step = 0.0;
  Vec3 last = world.suture().thread_W.col(0);
  const auto steps = static_cast<int>(std::llround(scene.duration / scene.time_step));
  for (int k = 0; k < steps; ++k) {
    ASSERT_TRUE(world.step()) << "halted at step " << k;
    const Vec3 p = world.suture().thread_W.col(0);  // the needle's tail, where the thread leaves it
    const double t = world.time();
    if (t > 1.5e-3 && t <= 0.005 + 1e-9) held_step = std::max(held_step, (p - last).norm());
    if (t > 0.005 + 1e-9 && t < 0.03) worst_step = std::max(worst_step, (p - last).norm());
    if (std::abs(t - 0.010) < 0.5e-3) {
      EXPECT_FALSE(world.toolGrasped(0));
      EXPECT_EQ(world.forces().tool_device_force_W, Vec3::Zero());  // nothing through the hand
    }
    last = p;
    for (Event& e : world.takeEvents()) events.push_back(std::move(e));
  }
  EXPECT_EQ(count(events, EventKind::kToolReleased), 1);
  EXPECT_EQ(count(events, EventKind::kToolGrasped), 1);
  EXPECT_EQ(count(events, EventKind::kInstability), 0);
  EXPECT_TRUE(world.toolGrasped(0));
  // No jump at the release or the regrasp: the tail moves per step about as it did in
  // the hand (13.7 um at 2.4 rad/s about a centre 5.7 mm away).
  EXPECT_GT(held_step, 5e-6);
  EXPECT_LT(worst_step, 1.2 * held_step);
  EXPECT_EQ(count(events, EventKind::kPiercing), 4);
  EXPECT_EQ(count(events, EventKind::kKnotSeated), 1);
}

// Released at 0.40 s with its shaft through both walls of end A, the needle is
// carried by its two holes (massless, stuck in them: tissue::carriedMotion). As a
// free 17 mg body stepped against the tissue's lagged forces it was thrown about
// (1.4 mm in its first free step, out of the tissue within 0.1 s). Carried, the
// wall it pressed springs back and the needle rides with it, each step's motion
// smaller than the last (about 0.75x), settled within 50 ms; no friction acts along
// the shaft; regrasped at 0.50 s the stitch completes.
TEST(ToolGrip, NeedleReleasedInTheTissueIsCarriedByItsHolesAndTheStitchCompletes) {
  SceneDef scene = loadSceneFile(kScene);
  scene.tools[0].grip = {{0.40, false}, {0.50, true}};
  World world(scene);
  std::vector<Event> events;
  Vec3 last = world.suture().thread_W.col(0);
  double previous = 0.0, first = 0.0, settled = 0.0;
  int released_steps = 0;
  const auto steps = static_cast<int>(std::llround(scene.duration / scene.time_step));
  for (int k = 0; k < steps; ++k) {
    ASSERT_TRUE(world.step()) << "halted at step " << k;
    const SutureReadout r = world.suture();
    const Vec3 p = r.thread_W.col(0);  // the needle's tail
    const double t = world.time(), moved = (p - last).norm();
    if (t > 0.40 + 1e-9 && t < 0.50 + 1e-9) {
      ++released_steps;
      EXPECT_TRUE(r.needle_carried) << t;
      EXPECT_EQ(r.needle_punctures, 2) << t;
      EXPECT_EQ(r.friction_on_needle_W, Vec3::Zero()) << t;
      // The holes' non-rigid spring-back once the shaft's drag along them goes:
      // 7.5 um measured on the transected ends (11.5 um on the capped ends; 5.8 um
      // there while the explicit friction alternated step to step and its drag
      // averaged out).
      EXPECT_LT(r.carried_residual, 15e-6) << t;
      if (released_steps == 1) first = moved;
      if (released_steps > 1 && previous > 1e-6) {
        EXPECT_LE(moved, previous) << t;  // decaying, no oscillation
      }
      if (t > 0.45) settled = std::max(settled, moved);
      previous = moved;
    } else {
      EXPECT_FALSE(r.needle_carried) << t;
    }
    last = p;
    for (Event& e : world.takeEvents()) events.push_back(std::move(e));
  }
  EXPECT_EQ(released_steps, 100);
  EXPECT_LT(first, 0.4e-3);
  EXPECT_LT(settled, 1e-6);
  EXPECT_EQ(count(events, EventKind::kInstability), 0);
  EXPECT_EQ(count(events, EventKind::kPiercing), 4);
  EXPECT_EQ(count(events, EventKind::kKnotSeated), 1);
}

// Released at 2.0 s, its tail leaving end B's last hole (the next step) with the
// thread taut through the holes and the pull at 0.15 N: nobody pulls any more, so the thread carries no tension,
// and it holds the needle back within its reach (the needle is brought back along
// the span each step it falls beyond). The wall the pull loaded springs back and the
// let-go needle falls onto end B's free wall and bounces on it: 0.53 mm in its
// largest step on the transected ends (0.18 mm on the capped ends the scene had
// before, whose caps held the wall round); as a free body under the last pull it was
// flung about at up to 13 mm a step. Regrasped at 2.2 s, the pull builds again from
// zero and the stitch completes.
TEST(ToolGrip, NeedleReleasedOnATautThreadIsHeldByItAndNotPulled) {
  SceneDef scene = loadSceneFile(kScene);
  scene.tools[0].grip = {{2.0, false}, {2.2, true}};
  World world(scene);
  std::vector<Event> events;
  Vec3 last = world.suture().thread_W.col(0);
  double worst = 0.0, tension_before = 0.0;
  const auto steps = static_cast<int>(std::llround(scene.duration / scene.time_step));
  for (int k = 0; k < steps; ++k) {
    const SutureReadout before = world.suture();
    ASSERT_TRUE(world.step()) << "halted at step " << k;
    const SutureReadout r = world.suture();
    const Vec3 p = r.thread_W.col(0);
    const double t = world.time();
    if (std::abs(t - 2.0) < 0.5e-3) tension_before = before.thread_on_needle_W.norm();
    if (t > 2.0 + 1e-9 && t < 2.2 - 1e-9) {
      EXPECT_EQ(r.needle_punctures, 0) << t;
      EXPECT_EQ(r.thread_on_needle_W, Vec3::Zero()) << t;
      worst = std::max(worst, (p - last).norm());
    }
    last = p;
    for (Event& e : world.takeEvents()) events.push_back(std::move(e));
  }
  EXPECT_GT(tension_before, 0.1);
  EXPECT_LT(worst, 0.6e-3);
  EXPECT_EQ(count(events, EventKind::kInstability), 0);
  EXPECT_EQ(count(events, EventKind::kPiercing), 4);
  EXPECT_EQ(count(events, EventKind::kKnotSeated), 1);
}

TEST(ToolGrip, BadGripListsNameTheField) {
  auto where = [](const std::string& grip) {
    const std::string json = R"({"tissue": {}, "tools": [{"kind": "needle", "keyframes": [{"time": 0, "position": [0, 0, 0.02]}], "grip": )" + grip + "}]}";
    try {
      World world = World::fromSceneJson(json);
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(where(R"([{"time": 0.1, "action": "release"}, {"time": 0.2, "action": "grasp"}])"), "accepted");
  EXPECT_EQ(where(R"([{"time": 0.1, "action": "grasp"}])"), "/tools/0/grip/0/action");
  EXPECT_EQ(where(R"([{"time": 0.1, "action": "release"}, {"time": 0.2, "action": "release"}])"), "/tools/0/grip/1/action");
  EXPECT_EQ(where(R"([{"time": 0.2, "action": "release"}, {"time": 0.2, "action": "grasp"}])"), "/tools/0/grip/1/time");
  EXPECT_EQ(where(R"([{"time": -1, "action": "release"}])"), "/tools/0/grip/0/time");
  EXPECT_EQ(where(R"([{"action": "release"}])"), "/tools/0/grip/0/time");
  EXPECT_EQ(where(R"([{"time": 0.1, "action": "drop"}])"), "/tools/0/grip/0/action");
  EXPECT_EQ(where(R"([{"time": 0.1, "action": "release", "force": 1}])"), "/tools/0/grip/0/force");
  EXPECT_EQ(where(R"({"time": 0.1})"), "/tools/0/grip");
  World world = World::fromSceneFile(kScene);
  EXPECT_THROW(world.releaseTool(1), InputError);
  EXPECT_THROW(world.graspTool(-1), InputError);
}

}  // namespace
}  // namespace sutura
