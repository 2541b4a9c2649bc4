// Suture step cost: 100 links, 4 punctures, placement (FTL / straight / hanging spans) +
// tension (Algorithm 1, NNLS) + sliding per step. Target: <= 5 us median.
// Run: bench_suture --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <sutura/suture/scenes.hpp>

#include <benchmark/benchmark.h>

#include <vector>

namespace {

using namespace sutura;
using namespace sutura::suture;

// Steps a scene with the needle drawn away at `speed` (m/s) along `dir`; the scene is
// restored every `period` steps so the thread never runs out (the restore is amortised
// over the period and is itself a state copy, so it is timed as part of the cost).
void runScene(benchmark::State& bs, const SutureScene& pristine, const Vec3& velocity, int period) {
  SutureScene sc = pristine;
  std::vector<Event> events;
  events.reserve(64);
  int k = 0;
  int slides = 0;
  for (auto _ : bs) {
    if (++k == period) {
      sc.state = pristine.state;
      sc.input = pristine.input;
      k = 0;
    }
    events.clear();
    sc.input.needle_point_W += velocity * sc.input.dt;
    step(sc.model, sc.state, sc.input, events);
    slides += sc.state.punctures[0].sliding;
    benchmark::DoNotOptimize(sc.state.tension.residual);
  }
  bs.counters["sliding_fraction"] = benchmark::Counter(slides, benchmark::Counter::kAvgIterations);
  bs.counters["tension0_N"] = sc.state.tension.tension[0];
}

// Running stitch: 4 holes, slack spans hanging between them, the needle pulled away at
// 20 mm/s: the thread goes taut, the tension rises and it slides through the holes.
void BM_SutureStep_RunningStitch(benchmark::State& bs) {
  const SutureScene sc = runningStitch();
  runScene(bs, sc, Vec3(-20e-3, 0.0, 10e-3), 1500);
}
BENCHMARK(BM_SutureStep_RunningStitch);

// Straight stitch: 4 holes on a line, every span taut, low friction so it slides.
void BM_SutureStep_StraightTaut(benchmark::State& bs) {
  SutureDef def;
  def.sliding_threshold = 0.05;
  const SutureScene sc = straightStitch(def, {0.02, 0.035, 0.05, 0.065});
  runScene(bs, sc, Vec3(-20e-3, 0.0, 0.0), 1500);
}
BENCHMARK(BM_SutureStep_StraightTaut);

// Algorithm 1 alone on the running stitch's last problem.
void BM_TensionSolve(benchmark::State& bs) {
  SutureScene sc = runningStitch();
  std::vector<Event> ev;
  for (int i = 0; i < 400; ++i) {
    sc.input.needle_point_W += Vec3(-20e-3, 0.0, 10e-3) * sc.input.dt;
    step(sc.model, sc.state, sc.input, ev);
  }
  TensionSolution sol;
  TensionWorkspace ws;
  for (auto _ : bs) {
    solveTension(sc.state.problem, sol, ws);
    benchmark::DoNotOptimize(sol.residual);
  }
}
BENCHMARK(BM_TensionSolve);

}  // namespace

BENCHMARK_MAIN();
