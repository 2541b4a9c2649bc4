// Suture costs in context (Suture issue, "Benchmark"), with ratios to a baseline timed
// in the same run, because this shared machine's speed drifts by up to 1.8x between
// runs:
//   * thread:   FTL + tension + sliding, 100 links, 4 punctures (suture::runningStitch,
//               the needle pulled at 20 mm/s), one suture::step per sample;
//   * scene:    assets/scenes/suture.json stepped from start to end, per step the
//               whole World::step (tools, collision, contact, suture, tissue contact,
//               solve, piercing) and each named stage, as the scene is configured
//               (surface model, implicit Euler, implicit contact);
//   * baseline: a fixed dense 64 x 64 LDLT solve, the same work every run.
// Each measurement is repeated `runs` times (default 3) in one process; the table
// gives the median over runs of each run's median (and p99), and that over the
// same run's baseline median.
// Run: bench_suture_scene [runs]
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

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  std::vector<double> base, thread_med, thread_p99, scene_med, scene_p99, lr_med, lr_p99, lr_solve;
  std::map<std::string, std::vector<double>> stage_med, stage_p99;
  for (int r = 0; r < runs; ++r) {
    base.push_back(baselineMedian());
    const std::vector<double> th = threadSteps();
    thread_med.push_back(quantile(th, 0.5));
    thread_p99.push_back(quantile(th, 0.99));
    const SceneTimes sc = sceneSteps("suture.json");
    // The same scene on the LR body, regions of 3 mm held at the punctures.
    const SceneTimes lr = sceneSteps("suture_lr.json");
    lr_med.push_back(quantile(lr.total, 0.5));
    lr_p99.push_back(quantile(lr.total, 0.99));
    lr_solve.push_back(quantile(lr.stages.at("solve"), 0.5));
    scene_med.push_back(quantile(sc.total, 0.5));
    scene_p99.push_back(quantile(sc.total, 0.99));
    for (const auto& [name, v] : sc.stages) {
      stage_med[name].push_back(quantile(v, 0.5));
      stage_p99[name].push_back(quantile(v, 0.99));
    }
    std::printf("run %d: baseline %.2f us, thread %.2f us, scene step %.1f us (p99 %.1f us), LR scene step %.1f us "
                "(p99 %.1f us)\n",
                r + 1, base.back(), thread_med.back(), scene_med.back(), scene_p99.back(), lr_med.back(), lr_p99.back());
  }
  const double b = quantile(base, 0.5);
  std::printf("\n| measurement | median of %d runs (us) | p99 (us) | median / baseline |\n| --- | --- | --- | --- |\n", runs);
  std::printf("| baseline (64x64 dense LDLT) | %.2f | | 1 |\n", b);
  std::printf("| thread step: FTL + tension + sliding, 100 links, 4 holes | %.2f | %.2f | %.2f |\n", quantile(thread_med, 0.5),
              quantile(thread_p99, 0.5), quantile(thread_med, 0.5) / b);
  std::printf("| suture scene, full World::step | %.1f | %.1f | %.1f |\n", quantile(scene_med, 0.5), quantile(scene_p99, 0.5),
              quantile(scene_med, 0.5) / b);
  std::printf("| suture_lr scene (LR, fixed 3 mm regions at the punctures), full World::step | %.1f | %.1f | %.1f |\n",
              quantile(lr_med, 0.5), quantile(lr_p99, 0.5), quantile(lr_med, 0.5) / b);
  std::printf("| suture_lr scene stage `solve` | %.2f | | %.2f |\n", quantile(lr_solve, 0.5), quantile(lr_solve, 0.5) / b);
  for (const auto& [name, v] : stage_med)
    std::printf("| scene stage `%s` | %.2f | %.2f | %.2f |\n", name.c_str(), quantile(v, 0.5), quantile(stage_p99[name], 0.5),
                quantile(v, 0.5) / b);
  return 0;
}
