// Collision stage per step on the vessel: a curved needle (8 capsules along a 3/8 arc
// of radius 5 mm, wire radius 0.2 mm) and a blade box (10 x 3 x 0.3 mm), near and
// touching the wall, on the default and on a 4x refined vessel. The tissue deforms and
// the tools move every step, so every stage does its real work. Writes the table to
// docs/results/collision.md; every number in it is measured here.
//
// This machine's speed drifts between runs, so the program makes 3 runs of every
// case, reports the median over runs of each statistic, and divides by an in-run
// baseline (brute-force findContacts over the whole mesh for the same shapes, timed
// in the same steps) so that drift cancels in the ratio.
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/mesh_contact.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

using namespace sutura;
using namespace sutura::collision;
using Clock = std::chrono::steady_clock;

constexpr double kPi = 3.14159265358979323846;
constexpr double kR = 3e-3;
constexpr double kWire = 0.2e-3;
constexpr double kMargin = 0.2e-3;  // contact margin of the world (m)
constexpr int kRuns = 3;
constexpr int kWarmup = 200;
constexpr int kSteps = 2000;
constexpr int kFrames = 32;  // precomputed tissue frames, cycled

// The needle in its frame T: a 3/8 arc of radius 5 mm about T's origin in T's x-y
// plane, from -67.5 to +67.5 degrees about +x; the tip is the +67.5 degree end.
constexpr double kArc = 5e-3;
constexpr double kHalfAngle = 0.375 * kPi;
std::vector<Capsule> needle_T() {
  std::vector<Capsule> out;
  for (int k = 0; k < 8; ++k) {
    const double a0 = -kHalfAngle + 2 * kHalfAngle * k / 8, a1 = -kHalfAngle + 2 * kHalfAngle * (k + 1) / 8;
    out.push_back({Vec3(kArc * std::cos(a0), kArc * std::sin(a0), 0), Vec3(kArc * std::cos(a1), kArc * std::sin(a1), 0),
                   kWire});
  }
  return out;
}

Box blade_T() {
  Box b;
  b.half_extents = Vec3(5e-3, 1.5e-3, 0.15e-3);
  return b;
}

// Rotation taking T-frame directions a0, a1 to W-frame b0, b1 (both pairs orthonormal).
Eigen::Quaterniond frameFrom(const Vec3& a0, const Vec3& a1, const Vec3& b0, const Vec3& b1) {
  Mat3 A, B;
  A << a0, a1, a0.cross(a1);
  B << b0, b1, b0.cross(b1);
  return Eigen::Quaterniond(B * A.transpose()).normalized();
}

struct Scene {
  Pose X_WN;  // needle
  Pose X_WB;  // blade
};

// Needle lying along the outer wall, wrapped around the vessel as when it is passed
// around it: a plane tilted by beta from the cross-section cuts the wall in an
// ellipse whose curvature radius at the minor vertex is R / cos^2(beta), so with
// cos^2(beta) = R / 5 mm the arc osculates the wall there and lies close to it over
// its length. The arc's middle is pressed `pen` into the wall at (R, 0, 30 mm).
Pose needleAlongWall(double pen) {
  const double beta = std::acos(std::sqrt(kR / kArc));
  const Vec3 tangent(0, std::cos(beta), std::sin(beta));
  Pose X;
  X.R_WT = frameFrom(Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitX(), tangent);
  X.p_WT = Vec3(kR + kWire - pen - kArc, 0, 30e-3);
  return X;
}

// Needle tip first into the wall at (R, 0, z): the tip's tangent points at the axis.
Pose needleTipAt(double pen, double z) {
  const double a = kHalfAngle;
  const Vec3 tip_T(kArc * std::cos(a), kArc * std::sin(a), 0);
  const Vec3 tangent_T(-std::sin(a), std::cos(a), 0);
  Pose X;
  X.R_WT = frameFrom(tangent_T, Vec3::UnitZ(), -Vec3::UnitX(), Vec3::UnitY());
  // The tip capsule's end cap reaches kWire beyond the tip along the tangent.
  const Vec3 tip_W(kR - pen + kWire, 0, z);
  X.p_WT = tip_W - X.R_WT * tip_T;
  return X;
}

// Blade tilted 40 degrees from the radial direction in the x-z plane, flat side along
// y, its most inward corner pressed `pen` into the wall at height z (angle phi).
Pose bladeCornerAt(double pen, double z, double phi) {
  const double tilt = 40.0 * kPi / 180.0;
  const Vec3 radial(std::cos(phi), std::sin(phi), 0), tangent(-std::sin(phi), std::cos(phi), 0);
  const Vec3 u = (-std::cos(tilt) * radial + std::sin(tilt) * Vec3::UnitZ()).normalized();  // long axis
  Pose X;
  X.R_WT = frameFrom(Vec3::UnitX(), Vec3::UnitZ(), u, tangent);
  const Box b = blade_T();
  Vec3 best = Vec3::Zero();
  double best_r = 1e9;
  for (int i = 0; i < 8; ++i) {
    const Vec3 c((i & 1 ? 1 : -1) * b.half_extents.x(), (i & 2 ? 1 : -1) * b.half_extents.y(),
                 (i & 4 ? 1 : -1) * b.half_extents.z());
    const double r = (X.R_WT * c).dot(radial);
    if (r < best_r) best_r = r, best = c;
  }
  X.p_WT = (kR - pen) * radial + Vec3(0, 0, z) - X.R_WT * best;
  return X;
}

Pose shifted(Pose X, const Vec3& d) {
  X.p_WT += d;
  return X;
}

// Small per-step motion about a base pose: the needle rocks about its arc centre
// (0.3 degrees amplitude), the blade slides (20 um amplitude).
Pose rocking(const Pose& X, int step) {
  Pose out = X;
  out.R_WT = (X.R_WT * Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * kPi / 180 * std::sin(0.05 * step), Vec3::UnitZ())))
                 .normalized();
  return out;
}
Pose sliding(const Pose& X, int step) { return shifted(X, Vec3(0, 0, 20e-6 * std::sin(0.05 * step))); }

std::vector<ToolShape> toolsAt(const Scene& s, int step, const std::vector<Capsule>& needle) {
  std::vector<ToolShape> tools;
  const Pose N0 = rocking(s.X_WN, step - 1), N1 = rocking(s.X_WN, step);
  for (int k = 0; k < 8; ++k) tools.push_back(rigidSweep(k, Shape{needle[k]}, N0, N1));
  tools.push_back(rigidSweep(8, Shape{blade_T()}, sliding(s.X_WB, step - 1), sliding(s.X_WB, step)));
  return tools;
}

// Breathing (radial, `amplitude`) and noise (2 um): every vertex moves every step.
std::vector<Points3> tissueFrames(const tissue::TriangleMesh& mesh, double amplitude = 5e-6) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 2e-6);
  std::vector<Points3> frames;
  for (int f = 0; f < kFrames; ++f) {
    Points3 p = mesh.vertices;
    const double breathe = amplitude * std::sin(2 * kPi * f / kFrames);
    for (int v = 0; v < p.cols(); ++v) {
      Vec3 radial(p(0, v), p(1, v), 0);
      if (radial.norm() > 1e-9) radial.normalize();
      p.col(v) += breathe * radial + Vec3(noise(rng), noise(rng), noise(rng));
    }
    frames.push_back(p);
  }
  return frames;
}

struct Series {
  std::vector<double> sweep, refit, broad, cull, kernel, total, brute;
};

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * v.size())) - 1);
  return v[i];
}
double median(std::vector<double> v) { return percentile(std::move(v), 0.5); }

struct Counts {
  double pairs = 0, pair_triangles = 0, patches_refit = 0, fcl_candidates = 0, cull_candidates = 0,
         kernel_calls = 0, contacts = 0, touching = 0, rebases = 0;
};

struct CaseDef {
  std::string name;
  bool refined;
  Scene scene;
  bool moving = false;  // 0.2 mm breathing instead of 5 um
  int patch = 48;       // CollisionWorldDef::triangles_per_patch
};

struct RunResult {
  // medians and p99s of each stage (us), counts per step (mean)
  double med[7], p99[7];
  Counts counts;
};

RunResult runCase(const CaseDef& c, const tissue::TriangleMesh& mesh, const std::vector<Points3>& frames) {
  CollisionWorldDef def;
  def.margin = kMargin;
  def.triangles_per_patch = c.patch;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  const std::vector<Capsule> needle = needle_T();
  CollisionOutput out;
  Series s;
  Counts counts;
  volatile std::size_t sink = 0;
  Points3 p = frames[0];
  for (int step = 0; step < kWarmup + kSteps; ++step) {
    // The integrator writes the step's positions into one array just before the
    // collision stage, so they are in cache as they would be in the engine (cycling
    // through the 32 precomputed arrays directly would time cache misses instead).
    p = frames[step % kFrames];
    const Clock::time_point t0 = Clock::now();
    const std::vector<ToolShape> tools = toolsAt(c.scene, step, needle);
    const Clock::time_point t1 = Clock::now();
    world.step(p, tools, out);
    const Clock::time_point t2 = Clock::now();
    std::size_t brute = 0;
    for (const ToolShape& t : tools) {
      brute += std::visit([&](const auto& sh) { return findContacts(sh, p, mesh.triangles, {t.tool_feature, kMargin}); },
                          t.shape_W)
                   .size();
    }
    const Clock::time_point t3 = Clock::now();
    if (brute != out.contacts.size()) {
      std::cerr << c.name << ": pipeline " << out.contacts.size() << " contacts, brute force " << brute << "\n";
      std::exit(1);
    }
    sink = sink + brute;
    if (step < kWarmup) continue;
    auto us = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::micro>(b - a).count(); };
    s.sweep.push_back(us(t0, t1));
    s.refit.push_back(out.profile.refit_s * 1e6);
    s.broad.push_back(out.profile.broad_phase_s * 1e6);
    s.cull.push_back(out.profile.cull_s * 1e6);
    s.kernel.push_back(out.profile.kernel_s * 1e6);
    s.total.push_back(us(t1, t2));
    s.brute.push_back(us(t2, t3));
    const CollisionProfile& pr = out.profile;
    counts.pairs += pr.pairs;
    counts.pair_triangles += pr.pair_triangles;
    counts.patches_refit += pr.patches_refit;
    counts.fcl_candidates += pr.fcl_candidates;
    counts.rebases += pr.rebases;
    counts.cull_candidates += pr.cull_candidates;
    counts.kernel_calls += pr.kernel_calls;
    counts.contacts += pr.contacts;
    counts.touching += pr.touching;
  }
  RunResult r;
  const std::vector<double>* series[7] = {&s.sweep, &s.refit, &s.broad, &s.cull, &s.kernel, &s.total, &s.brute};
  for (int i = 0; i < 7; ++i) {
    r.med[i] = median(*series[i]);
    r.p99[i] = percentile(*series[i], 0.99);
  }
  for (double* v : {&counts.pairs, &counts.pair_triangles, &counts.patches_refit, &counts.fcl_candidates,
                    &counts.cull_candidates,
                    &counts.kernel_calls, &counts.contacts, &counts.touching, &counts.rebases})
    *v /= kSteps;
  r.counts = counts;
  return r;
}

std::string fmt(double v, int prec = 1) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

std::string cpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown CPU";
}

}  // namespace

int main() {
  const tissue::TriangleMesh coarse = tissue::makeVessel();
  const tissue::TriangleMesh fine = tissue::makeVessel({3e-3, 60e-3, 113, 40});
  const std::vector<Points3> coarse_frames = tissueFrames(coarse), fine_frames = tissueFrames(fine);
  // 0.2 mm breathing over 32 steps: up to 40 um per step, past both slacks in turn.
  const std::vector<Points3> moving_frames = tissueFrames(coarse, 0.2e-3);

  const double pen = 0.05e-3;
  const Scene touch{needleTipAt(pen, 30e-3), bladeCornerAt(pen, 34e-3, 0.0)};
  const Scene near{shifted(touch.X_WN, Vec3(0.6e-3, 0, 0)), shifted(touch.X_WB, Vec3(0.6e-3, 0, 0))};
  // The blade stays 1 mm clear of the wall while the needle lies along it.
  const Scene along{needleAlongWall(0.05e-3), shifted(bladeCornerAt(0.0, 40e-3, kPi), Vec3(-1e-3, 0, 0))};
  const std::vector<CaseDef> cases = {
      {"near (0.6 mm clear)", false, near},  {"touching one patch", false, touch},
      {"needle along the wall", false, along}, {"near (0.6 mm clear), 4x refined", true, near},
      {"touching one patch, 4x refined", true, touch}, {"needle along the wall, 4x refined", true, along},
      {"touching one patch, wall breathing 0.2 mm", false, touch, true},
      // Patches of the same area as the default's (4x the triangles).
      {"touching one patch, 4x refined, 192-triangle patches", true, touch, false, 192},
      {"needle along the wall, 4x refined, 192-triangle patches", true, along, false, 192}};

  std::vector<std::vector<RunResult>> results(cases.size());
  for (int run = 0; run < kRuns; ++run) {
    for (std::size_t i = 0; i < cases.size(); ++i) {
      const bool f = cases[i].refined;
      results[i].push_back(
          runCase(cases[i], f ? fine : coarse, cases[i].moving ? moving_frames : f ? fine_frames : coarse_frames));
      std::cerr << "run " << run << " " << cases[i].name << ": total median " << fmt(results[i].back().med[5], 2)
                << " us\n";
    }
  }

  // Median over runs of each statistic.
  auto over = [&](std::size_t i, auto get) {
    std::vector<double> v;
    for (const RunResult& r : results[i]) v.push_back(get(r));
    return median(v);
  };
  auto spread = [&](std::size_t i) {
    double lo = 1e300, hi = 0;
    for (const RunResult& r : results[i]) lo = std::min(lo, r.med[5]), hi = std::max(hi, r.med[5]);
    return hi / lo;
  };

  std::ostringstream md;
  const std::time_t now = std::time(nullptr);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
  md << "# Collision stage: broad phase, culling, kernels\n\n"
     << "Generated by `bench_collision` (bench/bench_collision.cpp) on " << date << ", " << cpuModel()
     << ". Do not edit by hand; rerun the program.\n\n"
     << "Scene: the vessel (default: " << coarse.triangleCount() << " triangles, " << coarse.vertexCount()
     << " vertices; 4x refined, rings 113 x around 40: " << fine.triangleCount() << " triangles, "
     << fine.vertexCount() << " vertices), deforming every step (5 um breathing + 2 um noise on every vertex). "
     << "Tools: a needle of 8 capsules along a 3/8 arc of radius 5 mm (wire radius 0.2 mm) rocking 0.3 deg about "
     << "its arc centre, swept over the rotation with `rigidSweep`; a 10 x 3 x 0.3 mm blade box sliding 20 um. "
     << "Contact margin " << fmt(kMargin * 1e3, 1) << " mm; patches of at most 48 triangles. "
     << "Cases: *touching one patch*: the needle tip and the blade's corner each pressed 0.05 mm into the wall "
     << "(4 mm apart); *near*: the same poses 0.6 mm clear of the wall; *needle along the wall*: the needle "
     << "wrapped around the vessel in the plane tilted acos(sqrt(3/5)) = 39 deg from the cross-section, where "
     << "the wall's ellipse has the needle's 5 mm curvature, its middle pressed 0.05 mm into the outer wall; "
     << "the blade 1 mm clear. The last case breathes the wall 0.2 mm (up to 40 um per step), so FCL trees "
     << "refit and the broad phase rebases.\n\n"
     << "Each case runs " << kWarmup << " warm-up steps and " << kSteps << " timed steps, " << kRuns
     << " times (runs interleaved over the cases); every figure is the median over the " << kRuns
     << " runs of that run's per-step median or 99th percentile. Times in microseconds. *stage* is "
     << "`CollisionWorld::step` (refit + broad phase + cull + kernels, timers included); *sweeps* is building "
     << "the 9 `ToolShape`s (the caller's work, not in *stage*). *brute* is `findContacts` over the whole mesh "
     << "for the same 9 shapes in the same steps (the in-run baseline; every step checks that both give the same "
     << "number of contacts), and *stage / brute* cancels the machine's drift. *spread* is the largest over the "
     << "smallest run median of *stage*.\n\n"
     << "| case | sweeps | refit | broad phase | cull | kernels | stage median | stage p99 | brute median | "
        "stage / brute | spread |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    auto m = [&](int k) { return over(i, [k](const RunResult& r) { return r.med[k]; }); };
    auto p = [&](int k) { return over(i, [k](const RunResult& r) { return r.p99[k]; }); };
    md << "| " << cases[i].name << " | " << fmt(m(0), 2) << " | " << fmt(m(1), 2) << " | " << fmt(m(2), 2) << " | "
       << fmt(m(3), 2) << " | " << fmt(m(4), 2) << " | **" << fmt(m(5), 2) << "** | " << fmt(p(5), 2) << " | "
       << fmt(m(6), 1) << " | " << fmt(over(i, [](const RunResult& r) { return r.med[5] / r.med[6]; }), 3) << " | "
       << fmt(spread(i), 2) << " |\n";
  }

  md << "\n## Culling: candidates per step against contacts\n\n"
     << "Mean per step over the timed steps of the last run. *pair triangles*: triangles in the patches the broad "
     << "phase paired with a tool shape (what the broad phase alone would leave). *FCL cull*: triangles whose box "
     << "meets the shape's box inflated by the margin, found by descending each paired patch's "
     << "`fcl::BVHModel<AABB>` (the same test `findContacts` applies to every triangle, so the candidates are "
     << "exactly brute force's); *FCL leaves*: what the trees return for that box grown by the 50 um "
     << "`cull_slack` (trees are refit only when a vertex has moved further), before the re-check against the "
     << "current triangle box. *kernels*: exact kernels run: candidates that pass a conservative pre-test "
     << "(boxes: the box's axes and the triangle normal; spheres and capsules: the triangle's bounding sphere "
     << "and plane, each with the margin), which never rejects a triangle within the margin. *contacts*: within the margin; *touching*: signed distance <= 0. *FCL trees refit*: per "
     << "step. *rebases*: refits per 1000 steps that recomputed every patch's reference box.\n\n"
     << "| case | pairs | pair triangles | FCL trees refit | FCL leaves | FCL cull | kernels | contacts | touching | "
        "cull / contacts | rebases / 1000 steps |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const Counts& c = results[i].back().counts;
    md << "| " << cases[i].name << " | " << fmt(c.pairs) << " | " << fmt(c.pair_triangles) << " | "
       << fmt(c.patches_refit, 2) << " | " << fmt(c.fcl_candidates) << " | " << fmt(c.cull_candidates) << " | "
       << fmt(c.kernel_calls) << " | "
       << fmt(c.contacts) << " | " << fmt(c.touching) << " | "
       << (c.contacts > 0 ? fmt(c.cull_candidates / c.contacts, 2) : std::string("-")) << " | " << fmt(1000 * c.rebases, 1)
       << " |\n";
  }

  // Targets, each judged on the median over runs.
  auto stageMed = [&](std::size_t i) { return over(i, [](const RunResult& r) { return r.med[5]; }); };
  auto stageP99 = [&](std::size_t i) { return over(i, [](const RunResult& r) { return r.p99[5]; }); };
  auto ratio = [&](std::size_t fine_i, std::size_t coarse_i) {
    std::vector<double> v;
    for (int r = 0; r < kRuns; ++r) v.push_back(results[fine_i][r].med[5] / results[coarse_i][r].med[5]);
    return median(v);
  };
  auto verdict = [](bool ok) { return ok ? "met" : "**missed**"; };
  md << "\n## Targets\n\n| target | measured | verdict |\n|---|---|---|\n"
     << "| touching one patch: stage median <= 20 us | " << fmt(stageMed(1), 2) << " us | " << verdict(stageMed(1) <= 20)
     << " |\n"
     << "| touching one patch: stage p99 <= 50 us | " << fmt(stageP99(1), 2) << " us | " << verdict(stageP99(1) <= 50)
     << " |\n"
     << "| needle along the wall (" << fmt(results[2].back().counts.contacts, 0)
     << " contacts): stage median <= 40 us | " << fmt(stageMed(2), 2) << " us | " << verdict(stageMed(2) <= 40)
     << " |\n"
     << "| 4x refined / default, touching one patch (same run): <= 1.3 | " << fmt(ratio(4, 1), 2) << " | "
     << verdict(ratio(4, 1) <= 1.3) << " |\n"
     << "| 4x refined / default, needle along the wall (same run): <= 1.3 | " << fmt(ratio(5, 2), 2) << " | "
     << verdict(ratio(5, 2) <= 1.3) << " |\n"
     << "| 4x refined / default, near (same run) | " << fmt(ratio(3, 0), 2) << " | - |\n"
     << "| 4x refined with 192-triangle patches / default, touching one patch | " << fmt(ratio(7, 1), 2) << " | "
     << verdict(ratio(7, 1) <= 1.3) << " |\n"
     << "| 4x refined with 192-triangle patches / default, needle along the wall | " << fmt(ratio(8, 2), 2) << " | "
     << verdict(ratio(8, 2) <= 1.3) << " |\n";

  // Why the refined ratios come out as they do: the same touched area holds more
  // triangles, so more kernel calls, and the per-step pass over the positions is O(N).
  auto nonKernel = [&](std::size_t i) {
    return over(i, [](const RunResult& r) { return r.med[5] - r.med[4]; });
  };
  auto refitMed = [&](std::size_t i) { return over(i, [](const RunResult& r) { return r.med[1]; }); };
  md << "\nOn the 4x refined vessel the same touched area holds more triangles: kernel calls per step rise "
     << fmt(results[4].back().counts.kernel_calls / results[1].back().counts.kernel_calls, 2) << "x (touching) and "
     << fmt(results[5].back().counts.kernel_calls / results[2].back().counts.kernel_calls, 2)
     << "x (along the wall), and the refit's pass over the positions grows with the vertex count ("
     << fmt(refitMed(4) / refitMed(1), 2) << "x). The stage without its kernels grows "
     << fmt(nonKernel(4) / nonKernel(1), 2) << "x (touching) and " << fmt(nonKernel(5) / nonKernel(2), 2)
     << "x (along the wall); with 48-triangle patches they cover a quarter of the area and the same tools "
     << "pair with more of them (the 192-triangle rows keep the default's patch area).\n";

  std::cout << md.str();
  const std::string path = std::string(SUTURA_SOURCE_DIR) + "/docs/results/collision.md";
  std::ofstream f(path);
  f << md.str();
  std::cerr << (f ? "wrote " : "could not write ") << path << "\n";
  return f ? 0 : 1;
}
