// The end-to-end suture scene (assets/scenes/suture.json, Fig 8 and Fig 9): a curved
// needle driven about its centre pierces the two ends of a transected vessel
// (assets/transected_ends.obj, made by `sutura transect` with the Cutting issue's
// incision), the thread follows through the four punctures, the knot seats and
// pulling draws the ends together until their cut rims press face to face.
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

namespace sutura {
namespace {

const std::string kScene = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture.json";

struct Sample {
  double t = 0.0;
  double feedback = 0.0;     // |F| on the needle, N
  double tip_tension = 0.0;  // N
  double thread = 0.0;       // first span's tension, N
  int punctures = 0, needle_punctures = 0, thread_punctures = 0;
  bool knot_seated = false;
  double gap = 0.0;  // m, along z between the bites on the two ends
  double rim_gap = 0.0;  // m, along z between the facing cut rims (mean of each rim's vertices)
  double travel_a = 0.0, travel_b = 0.0;  // m, the sliding clamps of ends A and B
  int contact_pairs = 0;  // tissue-tissue pairs pushing this step, of every kind
  int rim_pairs = 0;      // of those, rim vertices against the other end's cut face
  double contact_imbalance = 0.0;  // |net tissue-contact force| / its normal force
  Vec3 third_law = Vec3::Zero();  // thread on tissue + thread on needle
  double residual = 0.0;
};

struct SceneRun {
  std::vector<Sample> samples;
  std::vector<Event> events;
  double knot_margin = 1.0;  // m, smallest knot_seat_arc - arc of any thread puncture
  bool arcs_ordered = true;
};

// The stitch's bite on each end: the vertices nearest where the needle's circle
// crosses the walls (y = +-1.5 mm at z = 7 mm on A and z = 18 mm on B).
int nearest(const Points3& x, const Vec3& p) {
  int best = 0;
  for (int i = 1; i < x.cols(); ++i)
    if ((x.col(i) - p).squaredNorm() < (x.col(best) - p).squaredNorm()) best = i;
  return best;
}

SceneRun runScene(double duration, const std::string& path = kScene) {
  SceneDef scene = loadSceneFile(path);
  scene.duration = duration;
  World world(scene);
  SceneRun run;
  const Points3& x0 = *world.renderData().positions;
  const int a0 = nearest(x0, Vec3(0, 1.5e-3, 7e-3)), a1 = nearest(x0, Vec3(0, -1.5e-3, 7e-3));
  const int b0 = nearest(x0, Vec3(0, 1.5e-3, 18e-3)), b1 = nearest(x0, Vec3(0, -1.5e-3, 18e-3));
  // The cut rims: end A's at z = 10 mm, end B's at 15 mm.
  std::vector<int> rim_a, rim_b;
  for (int i = 0; i < x0.cols(); ++i) {
    if (std::abs(x0(2, i) - 10e-3) < 1e-9) rim_a.push_back(i);
    if (std::abs(x0(2, i) - 15e-3) < 1e-9) rim_b.push_back(i);
  }
  EXPECT_EQ(rim_a.size(), 16u);
  EXPECT_EQ(rim_b.size(), 16u);
  auto mean_z = [](const Points3& x, const std::vector<int>& rim) {
    double z = 0.0;
    for (int i : rim) z += x(2, i);
    return z / static_cast<double>(rim.size());
  };
  const auto steps = static_cast<int>(std::llround(duration / scene.time_step));
  for (int k = 0; k < steps; ++k) {
    EXPECT_TRUE(world.step()) << "halted at step " << k;
    const SutureReadout r = world.suture();
    Sample s;
    s.t = world.time();
    s.feedback = r.feedback_W.norm();
    s.tip_tension = r.tip_tension;
    s.thread = r.thread_on_needle_W.norm();
    s.punctures = r.tissue_punctures;
    s.needle_punctures = r.needle_punctures;
    s.thread_punctures = static_cast<int>(r.thread_arcs.size());
    s.knot_seated = r.knot_seated;
    const Points3& x = *world.renderData().positions;
    s.gap = 0.5 * (x(2, b0) + x(2, b1) - x(2, a0) - x(2, a1));
    s.rim_gap = mean_z(x, rim_b) - mean_z(x, rim_a);
    const std::vector<ClampReadout> clamps = world.clamps();
    if (clamps.size() == 2) {
      s.travel_a = clamps[0].travel;
      s.travel_b = clamps[1].travel;
    }
    const TissueContactReadout tc = world.tissueContact();
    s.contact_pairs = tc.pushing + tc.edge_pushing + tc.rim_pushing;
    s.rim_pairs = tc.rim_pushing;
    if (tc.normal_force > 0.0) s.contact_imbalance = (tc.on_vertices_W + tc.on_triangles_W).norm() / tc.normal_force;
    s.third_law = r.thread_on_tissue_W + r.thread_on_needle_W;
    s.residual = r.tension_residual;
    run.samples.push_back(s);
    for (double arc : r.thread_arcs) run.knot_margin = std::min(run.knot_margin, r.knot_seat_arc - arc);
    run.arcs_ordered = run.arcs_ordered && std::is_sorted(r.thread_arcs.begin(), r.thread_arcs.end());
    for (Event& e : world.takeEvents()) run.events.push_back(std::move(e));
  }
  return run;
}

const SceneRun& fullRun() {
  static const SceneRun run = runScene(loadSceneFile(kScene).duration);
  return run;
}

constexpr double kThreshold = 0.2;   // piercing.threshold in the scene, N
constexpr double kSliding = 0.05;    // suture.sliding_threshold, N

std::vector<int> piercingSteps(const SceneRun& run) {
  std::vector<int> k;
  for (std::size_t i = 1; i < run.samples.size(); ++i)
    if (run.samples[i].punctures > run.samples[i - 1].punctures) k.push_back(static_cast<int>(i));
  return k;
}

int count(const SceneRun& run, EventKind kind) {
  return static_cast<int>(std::count_if(run.events.begin(), run.events.end(), [&](const Event& e) { return e.kind == kind; }));
}

// Each piercing within one step's force increment above the threshold.
void expectPiercingsWithinOneStep(const SceneRun& run, const char* model) {
  const std::vector<int> k = piercingSteps(run);
  ASSERT_EQ(k.size(), 4u);
  for (int i : k) {
    const double increment = run.samples[i].tip_tension - run.samples[i - 1].tip_tension;
    std::printf("%s: piercing at t = %.3f s, T = %.4f N (increment %.4f N)\n", model, run.samples[i].t,
                run.samples[i].tip_tension, increment);
    EXPECT_GT(run.samples[i].tip_tension, kThreshold);
    EXPECT_LE(run.samples[i].tip_tension - kThreshold, increment);
  }
}

std::size_t seatStep(const SceneRun& run) {
  std::size_t seat = 0;
  while (seat < run.samples.size() && !run.samples[seat].knot_seated) ++seat;
  return seat;
}

// Fig 9's end on sliding clamps: the clamps still until the knot seats, the force
// never falling after it, the cut rims closing from > 4.9 mm to touching and
// staying pressed face to face (not through each other: the contact's depth
// bound), the clamps' travel closing the gap, and the pull rising against the
// contact.
void expectTheEndsClose(const SceneRun& run, const char* model) {
  const std::size_t seat = seatStep(run);
  ASSERT_LT(seat + 100, run.samples.size());
  for (std::size_t i = 0; i < seat; ++i) {
    ASSERT_EQ(run.samples[i].travel_a, 0.0) << "t = " << run.samples[i].t;
    ASSERT_EQ(run.samples[i].travel_b, 0.0) << "t = " << run.samples[i].t;
  }
  for (std::size_t i = seat + 2; i < run.samples.size(); ++i)
    EXPECT_GE(run.samples[i].feedback, run.samples[i - 1].feedback - 1e-9) << "t = " << run.samples[i].t;
  std::size_t touch = seat;
  while (touch < run.samples.size() && run.samples[touch].contact_pairs == 0) ++touch;
  ASSERT_LT(touch + 100, run.samples.size()) << "the ends never touched";
  EXPECT_GT(run.samples[seat].rim_gap, 4.9e-3);
  EXPECT_LT(run.samples[touch].rim_gap, 0.2e-3);
  for (std::size_t i = touch; i < run.samples.size(); ++i) {
    EXPECT_GT(run.samples[i].contact_pairs, 0) << "t = " << run.samples[i].t;
    // Face to face: the rims do not pass one inside the other.
    EXPECT_GT(run.samples[i].rim_pairs, 0) << "t = " << run.samples[i].t;
    EXPECT_GT(run.samples[i].rim_gap, -0.3e-3) << "t = " << run.samples[i].t;
    // Equal and opposite, every kind of pair included.
    EXPECT_LT(run.samples[i].contact_imbalance, 1e-12) << "t = " << run.samples[i].t;
  }
  const Sample& last = run.samples.back();
  std::printf("%s: knot seated at %.3f s, rims touch at %.3f s, clamp travel %.3f mm, final force %.4f N\n", model,
              run.samples[seat].t, run.samples[touch].t, 1e3 * (last.travel_a - last.travel_b), last.feedback);
  EXPECT_GT(last.travel_a - last.travel_b, 4.8e-3);
  // The rims bear the pull: it rises against them (by 0.084 N on the surface model,
  // 0.134 N on the hybrid by 4.8 s; the rise is fragile, docs/suture.md: once the
  // needle stops it steps up only where the tissue's settling opened no slack).
  EXPECT_GT(last.feedback, run.samples[touch].feedback + 0.05);
}

// Four punctures (in and out through each end's wall), each pierced once, each handed
// to the thread once the tail passed it, and the knot seated.
TEST(SutureScene, PiercesFourTimesHandsEachToTheThreadAndSeatsTheKnot) {
  const SceneRun& run = fullRun();
  EXPECT_EQ(count(run, EventKind::kPiercing), 4);
  EXPECT_EQ(piercingSteps(run).size(), 4u);
  EXPECT_EQ(count(run, EventKind::kExit), 4);
  EXPECT_EQ(count(run, EventKind::kKnotSeated), 1);
  int handed = 0;
  for (const Event& e : run.events)
    handed += e.kind == EventKind::kConstraintHandover && e.detail.find("from the needle to the thread") != std::string::npos;
  EXPECT_EQ(handed, 4);
  EXPECT_EQ(run.samples.back().thread_punctures, 4);
  EXPECT_EQ(run.samples.back().needle_punctures, 0);
  EXPECT_TRUE(run.samples.back().knot_seated);
}

// Fig 9, first and second peaks: the tip's tension crosses the threshold on the step the
// puncture appears, by no more than that step's increment. The first peak of the
// feedback force (nothing else acts yet) equals it likewise.
TEST(SutureScene, PeaksEqualThePiercingThresholdWithinOneStep) {
  const SceneRun& run = fullRun();
  const std::vector<int> k = piercingSteps(run);
  ASSERT_EQ(k.size(), 4u);
  for (int i : k) {
    const Sample& at = run.samples[i];
    const Sample& before = run.samples[i - 1];
    EXPECT_GT(at.tip_tension, kThreshold) << "piercing " << i;
    EXPECT_LE(before.tip_tension, kThreshold);
    const double increment = at.tip_tension - before.tip_tension;
    EXPECT_GT(increment, 0.0);
    EXPECT_LE(at.tip_tension - kThreshold, increment) << "at t = " << at.t;
  }
  // The first piercing: the feedback is the contact force alone.
  const Sample& peak = run.samples[k[0]];
  const double df = peak.feedback - run.samples[k[0] - 1].feedback;
  EXPECT_NEAR(peak.feedback, kThreshold, std::max(df, 0.0) + 0.01 * kThreshold);
  for (int i = 0; i < k[0]; ++i) EXPECT_LE(run.samples[i].feedback, peak.feedback + 1e-12);
  // Second end (the third puncture is B's first): its peak likewise.
  EXPECT_GT(run.samples[k[2]].tip_tension, kThreshold);
}

// Fig 9, sliding: the thread's tension while it slides through one puncture holds at
// the sliding threshold (within 10%), and at four thresholds through four.
TEST(SutureScene, SlidingPlateauAtTheSlidingThreshold) {
  const SceneRun& run = fullRun();
  std::vector<double> one, four;
  for (std::size_t i = 1; i < run.samples.size(); ++i) {
    const Sample& s = run.samples[i];
    if (s.knot_seated || s.thread <= 0.0) continue;
    if (s.thread_punctures == 1 && run.samples[i - 1].thread_punctures == 1) one.push_back(s.thread);
    if (s.thread_punctures == 4 && run.samples[i - 1].thread_punctures == 4) four.push_back(s.thread);
  }
  ASSERT_GT(one.size(), 20u);
  ASSERT_GT(four.size(), 100u);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  EXPECT_NEAR(median(one), kSliding, 0.1 * kSliding);
  EXPECT_NEAR(median(four), 4 * kSliding, 0.1 * 4 * kSliding);
}

// Fig 9, the end: the ends ride sliding clamps held by friction (0.25 N) that the
// stitch's forces never overcome; once the knot is seated the pull draws end B along
// its clamp until its cut rim meets A's (tissue-tissue contact, rim face to rim face),
// and the force rises monotonically all the way, then keeps rising against the
// contact.
TEST(SutureScene, FinalRiseIsMonotoneAsTheEndsCloseUntilTheyTouch) {
  const SceneRun& run = fullRun();
  expectTheEndsClose(run, "surface");
  // The bites on the two ends closed with the rims.
  EXPECT_LT(run.samples.back().gap, run.samples[seatStep(run)].gap - 4.5e-3);
}

// Newton's third law between thread and tissue: the massless thread's loads on the
// tissue and on the needle cancel, up to Algorithm 1's own reported imbalance.
TEST(SutureScene, ThreadLoadsOnTissueAndNeedleCancel) {
  const SceneRun& run = fullRun();
  double worst = 0.0;
  for (const Sample& s : run.samples) {
    EXPECT_LE(s.third_law.norm(), 2.0 * s.residual + 1e-9) << "t = " << s.t;
    worst = std::max(worst, s.third_law.norm());
  }
  EXPECT_LT(worst, 1e-3);
}

// The knot never passes a puncture, and the punctures stay in arc order.
TEST(SutureScene, KnotNeverPassesAPuncture) {
  const SceneRun& run = fullRun();
  EXPECT_GE(run.knot_margin, 0.0);
  EXPECT_TRUE(run.arcs_ordered);
}

// No period-2 cycle anywhere in the stitch (World's period_two watch): with the
// hole friction explicit, the holes were thrown about by ~25 um every step for
// 40-90 ms each time the shaft slid through an end (four events); with the first
// span's pull turning a step late, end B's free rim swung across the chord by
// 1.2 mm a step for 37 ms once the needle's tail left its last hole.
TEST(SutureScene, TheHolesDoNotChatterWhileTheShaftSlides) {
  const SceneRun& run = fullRun();
  EXPECT_EQ(count(run, EventKind::kPeriodTwo), 0);
  EXPECT_EQ(count(run, EventKind::kSolverNotConverged), 0);
}

// assets/scenes/suture_lr.json: the same stitch on the LR body, regions of 2.5 mm
// around the needle's contacts and held at every puncture. The stitch is the
// same: four piercings within one step of the threshold, each handed to the
// thread, the knot seated, thread loads cancelling.
TEST(SutureScene, OnTheLRBodyWithRegionsAtThePuncturesTheStitchIsTheSame) {
  const std::string path = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture_lr.json";
  const SceneRun run = runScene(loadSceneFile(path).duration, path);
  EXPECT_EQ(count(run, EventKind::kPiercing), 4);
  EXPECT_EQ(count(run, EventKind::kKnotSeated), 1);
  expectPiercingsWithinOneStep(run, "LR");
  EXPECT_EQ(run.samples.back().thread_punctures, 4);
  EXPECT_TRUE(run.samples.back().knot_seated);
  EXPECT_EQ(count(run, EventKind::kPeriodTwo), 0);
  for (const Sample& s : run.samples) EXPECT_LT(s.third_law.norm(), 1e-9) << "t = " << s.t;
}

// assets/scenes/suture_hybrid.json: the whole stitch on the hybrid body, 3 mm
// regions at the needle's contacts and the punctures, the centerline calibrated
// when the world is built (on one end alone, as a cantilever), the ends on
// sliding clamps. Four piercings within one step of the threshold, the clamps
// still until the knot seats, then end B slides, the rims meet and stay
// pressed face to face, and the force never falls, to 4.8 s as on the surface
// model.
TEST(SutureScene, OnTheHybridBodyTheWholeStitchClosesTheEnds) {
  const std::string path = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture_hybrid.json";
  const SceneRun run = runScene(loadSceneFile(path).duration, path);
  EXPECT_EQ(count(run, EventKind::kPiercing), 4);
  EXPECT_EQ(count(run, EventKind::kKnotSeated), 1);
  EXPECT_EQ(count(run, EventKind::kSolverNotConverged), 0);
  EXPECT_EQ(count(run, EventKind::kPeriodTwo), 0);
  expectPiercingsWithinOneStep(run, "hybrid");
  expectTheEndsClose(run, "hybrid");
  for (const Sample& s : run.samples) EXPECT_LE(s.third_law.norm(), 2.0 * s.residual + 1e-9) << "t = " << s.t;
}

// Thread-tissue contact is on by default and reported through World::suture();
// "tissue_contact": false turns it off (no detection, nothing reported). Both runs
// make the first two punctures in the first second.
TEST(SutureScene, ThreadTissueContactIsReportedAndCanBeTurnedOff) {
  const std::string path = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture_lr.json";
  auto run = [&](bool contact) {
    SceneDef scene = loadSceneFile(path);
    scene.suture->tissue_contact = contact;
    World world(scene);
    int steps_with_contacts = 0, most = 0;
    for (int k = 0; k < 1000; ++k) {
      EXPECT_TRUE(world.step());
      const SutureReadout r = world.suture();
      steps_with_contacts += r.thread_contacts > 0;
      most = std::max(most, r.thread_contacts);
      EXPECT_GE(r.thread_contacts, r.thread_taut_contacts);
      EXPECT_GE(r.thread_max_penetration, 0.0);
    }
    const SutureReadout r = world.suture();
    std::printf("tissue_contact %s: %d of 1000 steps with thread contacts (at most %d), %d taut-crossing steps, "
                "%d unresolved, %d punctures\n", contact ? "on" : "off", steps_with_contacts, most,
                r.thread_taut_contact_steps, r.thread_unresolved_contact_steps, r.tissue_punctures);
    EXPECT_EQ(r.tissue_punctures, 2);
    return std::array<int, 3>{steps_with_contacts, r.thread_taut_contact_steps, r.thread_unresolved_contact_steps};
  };
  const std::array<int, 3> on = run(true), off = run(false);
  EXPECT_GT(on[0], 0);
  EXPECT_EQ(off[0], 0);
  EXPECT_EQ(off[1], 0);
  EXPECT_EQ(off[2], 0);
  try {
    parseScene(R"({"tissue": {}, "tools": [{"kind": "needle", "keyframes": [{"time": 0, "position": [0, 0.01, 0.03]}]}],
                   "suture": {"tissue_contact": 1}})");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "/suture/tissue_contact");
  }
}

// Bad suture input names the field; a scene without the blocks builds no suture stage.
TEST(SutureScene, BadInputNamesTheField) {
  const std::string needle =
      R"("tools": [{"kind": "needle", "keyframes": [{"time": 0, "position": [0, 0.01, 0.03]}]}])";
  auto where = [&](const std::string& extra, const std::string& tools) {
    try {
      parseScene("{\"tissue\": {}, " + tools + extra + "}");
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(where(R"(, "piercing": {"threshold": -0.1})", needle), "/piercing/threshold");
  EXPECT_EQ(where(R"(, "piercing": {"friction_speed": 0})", needle), "/piercing/friction_speed");
  EXPECT_EQ(where(R"(, "suture": {"link_count": 0})", needle), "/suture/link_count");
  EXPECT_EQ(where(R"(, "suture": {"knot_size": 1.0})", needle), "/suture/knot_size");
  EXPECT_EQ(where(R"(, "suture": {"sliding_thresold": 1.0})", needle), "/suture/sliding_thresold");
  EXPECT_EQ(where(R"("suture": {})", ""), "/suture");
  EXPECT_EQ(where(R"(, "suture": {})", needle), "accepted");
  // A needle path that never meets tissue: the stage runs and nothing is pierced.
  SceneDef scene = parseScene("{\"tissue\": {\"mesh\": {\"vessel\": {\"rings\": 6, \"length\": 0.01}}}, " + needle +
                              R"(, "suture": {}, "duration": 0.01})");
  World world(scene);
  for (int k = 0; k < 10; ++k) ASSERT_TRUE(world.step());
  EXPECT_TRUE(world.suture().active);
  EXPECT_EQ(world.suture().tissue_punctures, 0);
  EXPECT_TRUE(world.suture().thread_W.allFinite());
  SceneDef plain = parseScene("{\"tissue\": {\"mesh\": {\"vessel\": {\"rings\": 6, \"length\": 0.01}}}, " + needle + "}");
  EXPECT_FALSE(World(plain).suture().active);
}

}  // namespace
}  // namespace sutura
