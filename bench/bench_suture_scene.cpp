// Suture costs in context (Suture issue, "Benchmark"), with ratios to a baseline timed
// in the same run, because this shared machine's speed drifts by up to 1.8x between
// runs:
//   * thread:   FTL + tension + sliding, 100 links, 4 punctures (suture::runningStitch,
//               the needle pulled at 20 mm/s), one suture::step per sample;
//   * scene:    assets/scenes/suture.json stepped from start to end, per step the
//               whole World::step (tools, collision, contact, suture, tissue contact,
//               solve, piercing) and each named stage, as the scene is configured
//               (surface model, implicit Euler, implicit contact);
//   * thread-tissue detection: the suture scene run with a 100-link thread (0.5 mm
//               links), every step's tissue positions and thread nodes recorded
//               (links within piercing.hole_radius of a hole left out, as the engine
//               does), then one ThreadCollision::query per recorded step, timed alone;
//               the scenes' own Profile stage `thread_collision` (every detection the
//               thread's contact response makes in a step) is in the stage rows;
//   * baseline: a fixed dense 64 x 64 LDLT solve, the same work every run.
// Each measurement is repeated `runs` times (default 3) in one process; the table
// gives the median over runs of each run's median (and p99), and that over the
// same run's baseline median.
// Run: bench_suture_scene [runs]
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/thread_contact.hpp>
#include <sutura/engine/world.hpp>
#include <sutura/suture/scenes.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace {

using namespace sutura;
using Clock = std::chrono::steady_clock;

double us(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::micro>(b - a).count(); }

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

double baselineMedian() {
  Eigen::MatrixXd a = Eigen::MatrixXd::Random(64, 64);
  a = a * a.transpose() + 64.0 * Eigen::MatrixXd::Identity(64, 64);
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(64);
  std::vector<double> t;
  double sink = 0.0;
  for (int k = 0; k < 2000; ++k) {
    const auto t0 = Clock::now();
    const Eigen::VectorXd x = a.ldlt().solve(b);
    sink += x[0];
    t.push_back(us(t0, Clock::now()));
  }
  if (sink == 42.0) std::puts("");  // keeps the solve
  return quantile(t, 0.5);
}

std::vector<double> threadSteps() {
  const suture::SutureScene pristine = suture::runningStitch();
  suture::SutureScene sc = pristine;
  std::vector<Event> events;
  events.reserve(64);
  std::vector<double> t;
  const Vec3 velocity(-20e-3, 0.0, 10e-3);
  for (int k = 0; k < 6000; ++k) {
    if (k % 1500 == 1499) {  // restore so the thread never runs out (as bench_suture.cpp)
      sc.state = pristine.state;
      sc.input = pristine.input;
    }
    events.clear();
    sc.input.needle_point_W += velocity * sc.input.dt;
    const auto t0 = Clock::now();
    suture::step(sc.model, sc.state, sc.input, events);
    t.push_back(us(t0, Clock::now()));
  }
  return t;
}

struct SceneTimes {
  std::vector<double> total;
  std::map<std::string, std::vector<double>> stages;
};

SceneTimes sceneSteps(const char* name) {
  SceneDef scene = loadSceneFile(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/" + name);
  World world(scene);
  SceneTimes out;
  const auto steps = static_cast<int>(scene.duration / scene.time_step + 0.5);
  for (int k = 0; k < steps && world.step(); ++k) {
    const Profile& p = world.lastProfile();
    out.total.push_back(p.total_us);
    for (const auto& s : p.stages) out.stages[s.name].push_back(s.microseconds);
    (void)world.takeEvents();
  }
  return out;
}

// The suture scene with a 100-link thread, recorded step by step for the detection
// timing: the tissue positions, the thread's nodes (the render polyline without its
// hole points) and the exclusion mask.
struct ThreadSnapshots {
  std::vector<Triangle> triangles;
  std::vector<Points3> tissue, nodes;
  std::vector<std::vector<std::uint8_t>> masks;
  double radius = 0.0;
};

ThreadSnapshots recordHundredLinkScene() {
  SceneDef scene = loadSceneFile(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/suture.json");
  scene.suture->link_count = 100;  // 0.5 mm links as shipped: a 50 mm thread
  World world(scene);
  ThreadSnapshots out;
  out.radius = scene.suture->thread_radius;
  out.triangles = *world.renderData().triangles;
  const double l = scene.suture->link_length, hole_radius = scene.piercing->hole_radius;
  const auto steps = static_cast<int>(scene.duration / scene.time_step + 0.5);
  for (int k = 0; k < steps && world.step(); ++k) {
    (void)world.takeEvents();
    const SutureReadout r = world.suture();
    // renderData puts hole c after the nodes at arc <= s_c: drop those columns.
    Points3 x(3, 101);
    std::vector<Vec3> holes;
    int col = 0, node = 0;
    for (int c = 0; c <= static_cast<int>(r.thread_arcs.size()); ++c) {
      const double s_end = c < static_cast<int>(r.thread_arcs.size()) ? r.thread_arcs[c] : 1e9;
      while (node <= 100 && node * l <= s_end) x.col(node++) = r.thread_W.col(col++);
      if (c < static_cast<int>(r.thread_arcs.size())) holes.push_back(r.thread_W.col(col++));
    }
    std::vector<std::uint8_t> mask(100, 0);
    for (int i = 0; i < 100; ++i) {
      const Vec3 a = x.col(i), d = Vec3(x.col(i + 1)) - a;
      for (const Vec3& q : holes) {
        const double t = std::clamp((q - a).dot(d) / std::max(d.squaredNorm(), 1e-300), 0.0, 1.0);
        if ((a + t * d - q).norm() <= hole_radius) mask[i] = 1;
      }
    }
    out.tissue.push_back(*world.renderData().positions);
    out.nodes.push_back(std::move(x));
    out.masks.push_back(std::move(mask));
  }
  return out;
}

struct DetectionTimes {
  std::vector<double> us;
  double contacts_per_step = 0.0;
  double steps_with_contact = 0.0;  // fraction
  double pairs = 0.0, candidates = 0.0, kernels = 0.0;  // per step: (chunk, patch) pairs, link-triangle box hits, kernels run
};

DetectionTimes threadDetection(const ThreadSnapshots& snap) {
  collision::CollisionWorld world(snap.tissue.front(), snap.triangles);
  collision::ThreadCollision tc;
  collision::ThreadContactOutput out;
  DetectionTimes d;
  long contacts = 0, with = 0;
  for (std::size_t k = 0; k < snap.tissue.size(); ++k) {
    world.refit(snap.tissue[k]);  // the engine's collision stage has done this by then
    const auto t0 = Clock::now();
    tc.query(world, snap.tissue[k], snap.triangles, {snap.nodes[k], snap.radius, snap.masks[k]}, out);
    d.us.push_back(us(t0, Clock::now()));
    contacts += static_cast<long>(out.contacts.size());
    d.pairs += out.profile.pairs;
    d.candidates += out.profile.cull_candidates;
    d.kernels += out.profile.kernel_calls;
    with += !out.contacts.empty();
  }
  d.contacts_per_step = static_cast<double>(contacts) / static_cast<double>(snap.tissue.size());
  d.steps_with_contact = static_cast<double>(with) / static_cast<double>(snap.tissue.size());
  d.pairs /= static_cast<double>(snap.tissue.size());
  d.candidates /= static_cast<double>(snap.tissue.size());
  d.kernels /= static_cast<double>(snap.tissue.size());
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  std::vector<double> base, thread_med, thread_p99, scene_med, scene_p99, lr_med, lr_p99, lr_solve, hy_med, hy_p99, hy_solve;
  std::map<std::string, std::vector<double>> stage_med, stage_p99;
  std::vector<double> detect_med, detect_p99;
  const ThreadSnapshots snapshots = recordHundredLinkScene();
  double contacts_per_step = 0.0, steps_with_contact = 0.0;
  DetectionTimes counts;
  for (int r = 0; r < runs; ++r) {
    base.push_back(baselineMedian());
    const std::vector<double> th = threadSteps();
    thread_med.push_back(quantile(th, 0.5));
    thread_p99.push_back(quantile(th, 0.99));
    const SceneTimes sc = sceneSteps("suture.json");
    // The same scene on the LR body, fixed regions held at the punctures.
    const SceneTimes lr = sceneSteps("suture_lr.json");
    lr_med.push_back(quantile(lr.total, 0.5));
    lr_p99.push_back(quantile(lr.total, 0.99));
    lr_solve.push_back(quantile(lr.stages.at("solve"), 0.5));
    // And on the hybrid body: the same regions, the centerline calibrated at
    // build, the ends on sliding clamps, the caps closing.
    const SceneTimes hy = sceneSteps("suture_hybrid.json");
    hy_med.push_back(quantile(hy.total, 0.5));
    hy_p99.push_back(quantile(hy.total, 0.99));
    hy_solve.push_back(quantile(hy.stages.at("solve"), 0.5));
    scene_med.push_back(quantile(sc.total, 0.5));
    scene_p99.push_back(quantile(sc.total, 0.99));
    for (const auto& [name, v] : sc.stages) {
      stage_med[name].push_back(quantile(v, 0.5));
      stage_p99[name].push_back(quantile(v, 0.99));
    }
    const DetectionTimes dt = threadDetection(snapshots);
    detect_med.push_back(quantile(dt.us, 0.5));
    detect_p99.push_back(quantile(dt.us, 0.99));
    contacts_per_step = dt.contacts_per_step;
    steps_with_contact = dt.steps_with_contact;
    counts = dt;
    std::printf("run %d: baseline %.2f us, thread %.2f us, scene step %.1f us (p99 %.1f us), LR scene step %.1f us "
                "(p99 %.1f us), hybrid scene step %.1f us (p99 %.1f us), thread-tissue detection (100 links) %.2f us "
                "(p99 %.2f us)\n",
                r + 1, base.back(), thread_med.back(), scene_med.back(), scene_p99.back(), lr_med.back(), lr_p99.back(),
                hy_med.back(), hy_p99.back(), detect_med.back(), detect_p99.back());
  }
  std::printf("thread-tissue detection per step (mean): %.1f (chunk, patch) pairs, %.1f link-triangle box hits, "
              "%.1f kernels, %.1f contacts\n",
              counts.pairs, counts.candidates, counts.kernels, counts.contacts_per_step);
  const double b = quantile(base, 0.5);
  std::printf("\n| measurement | median of %d runs (us) | p99 (us) | median / baseline |\n| --- | --- | --- | --- |\n", runs);
  std::printf("| baseline (64x64 dense LDLT) | %.2f | | 1 |\n", b);
  std::printf("| thread step: FTL + tension + sliding, 100 links, 4 holes | %.2f | %.2f | %.2f |\n", quantile(thread_med, 0.5),
              quantile(thread_p99, 0.5), quantile(thread_med, 0.5) / b);
  std::printf("| thread-tissue detection, 100 links, suture scene mesh (%zu steps; %.0f%% with contacts, %.1f per step) "
              "| %.2f | %.2f | %.2f |\n",
              snapshots.tissue.size(), 100.0 * steps_with_contact, contacts_per_step, quantile(detect_med, 0.5),
              quantile(detect_p99, 0.5), quantile(detect_med, 0.5) / b);
  std::printf("| suture scene, full World::step | %.1f | %.1f | %.1f |\n", quantile(scene_med, 0.5), quantile(scene_p99, 0.5),
              quantile(scene_med, 0.5) / b);
  // The region sizes as the scene files give them, so the labels cannot go stale.
  auto regionMm = [](const char* name) {
    return 1e3 * loadSceneFile(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/" + name).tissue.localization.initial_radius;
  };
  std::printf("| suture_lr scene (LR, fixed %.3g mm regions at the punctures), full World::step | %.1f | %.1f | %.1f |\n",
              regionMm("suture_lr.json"), quantile(lr_med, 0.5), quantile(lr_p99, 0.5), quantile(lr_med, 0.5) / b);
  std::printf("| suture_lr scene stage `solve` | %.2f | | %.2f |\n", quantile(lr_solve, 0.5), quantile(lr_solve, 0.5) / b);
  std::printf("| suture_hybrid scene (hybrid, fixed %.3g mm regions, sliding clamps, the ends closing), full World::step "
              "| %.1f | %.1f | %.1f |\n",
              regionMm("suture_hybrid.json"), quantile(hy_med, 0.5), quantile(hy_p99, 0.5), quantile(hy_med, 0.5) / b);
  std::printf("| suture_hybrid scene stage `solve` | %.2f | | %.2f |\n", quantile(hy_solve, 0.5), quantile(hy_solve, 0.5) / b);
  for (const auto& [name, v] : stage_med)
    std::printf("| scene stage `%s` | %.2f | %.2f | %.2f |\n", name.c_str(), quantile(v, 0.5), quantile(stage_p99[name], 0.5),
                quantile(v, 0.5) / b);
  return 0;
}
