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
// and the stitch goes on to four punctures and a seated knot. (A needle released
// while it presses the tissue is not supported: docs/tools.md.)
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
