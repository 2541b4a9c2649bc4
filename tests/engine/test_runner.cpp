#include <sutura/engine/runner.hpp>
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <sys/wait.h>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

namespace sutura {
namespace {

namespace fs = std::filesystem;

const char* kScene = R"({
  "name": "runner",
  "tissue": {
    "mesh": { "vessel": { "radius": 0.003, "length": 0.03, "rings": 15, "around": 12 } },
    "integrator": { "kind": "implicit_euler" },
    "pins": [ { "kind": "ends" } ]
  },
  "time_step": 0.001,
  "duration": 0.03,
  "loads": [ { "target": "random_vertices", "count": 3, "seed": 5, "direction": [1, 0, 0], "force": 0.003,
               "profile": "ramp", "ramp_time": 0.01 } ]
})";

fs::path freshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("sutura_" + name);
  fs::remove_all(dir);
  return dir;
}

std::vector<std::string> lines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

// Drops every column whose header starts with "wall_" and hashes the rest.
std::size_t traceHashWithoutTiming(const fs::path& file) {
  const auto rows = lines(file);
  std::vector<bool> keep;
  std::string joined;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    std::stringstream ss(rows[r]);
    std::string cell;
    for (std::size_t c = 0; std::getline(ss, cell, ','); ++c) {
      if (r == 0) keep.push_back(cell.rfind("wall_", 0) != 0);
      if (c < keep.size() && keep[c]) joined += cell + ",";
    }
    joined += "\n";
  }
  return std::hash<std::string>{}(joined);
}

TEST(Runner, WritesTraceSummaryAndMesh) {
  const fs::path dir = freshDir("runner_outputs");
  const RunSummary s = runScene(parseScene(kScene), {dir.string(), nullptr});
  EXPECT_EQ(s.steps, 30);
  EXPECT_FALSE(s.halted);
  EXPECT_NEAR(s.simulated_time, 0.03, 1e-12);
  const auto trace = lines(s.trace_path);
  ASSERT_EQ(trace.size(), 31u);  // header + one row per step
  EXPECT_EQ(trace[0], "step,time_s,force_ext_N,max_displacement_m,kinetic_energy_J,elastic_energy_J,wall_step_us");
  std::ifstream summary_file(s.summary_path);
  const nlohmann::json summary = nlohmann::json::parse(summary_file);
  EXPECT_EQ(summary["steps"], 30);
  EXPECT_LE(summary["wall_step_us"]["median"].get<double>(), summary["wall_step_us"]["p99"].get<double>());
  EXPECT_LE(summary["wall_step_us"]["p99"].get<double>(), summary["wall_step_us"]["max"].get<double>());
  EXPECT_TRUE(summary["wall_stage_us"].contains("solve"));
  EXPECT_TRUE(summary["events"].is_array());
  EXPECT_TRUE(fs::exists(s.mesh_path));
  EXPECT_GT(fs::file_size(s.mesh_path), 1000u);
}

// A hybrid scene that leaves its centerline to the world reports the fit in
// summary.json (and World::centerlineCalibration); one that gives it does not.
TEST(Runner, SummaryCarriesTheCenterlineCalibrationMadeAtBuild) {
  std::string hybrid = kScene;
  hybrid.replace(hybrid.find(R"("pins")"), 0, R"("model": "hybrid", )");
  const fs::path dir = freshDir("runner_calibration");
  const RunSummary s = runScene(parseScene(hybrid), {dir.string(), nullptr});
  std::ifstream summary_file(s.summary_path);
  const nlohmann::json summary = nlohmann::json::parse(summary_file);
  ASSERT_TRUE(summary.contains("centerline_calibration"));
  const nlohmann::json& c = summary["centerline_calibration"];
  EXPECT_EQ(c["node_count"], 15);  // one node per ring
  EXPECT_GT(c["stretch_stiffness_N_per_m"].get<double>(), 0.0);
  EXPECT_GT(c["bending_stiffness_N_per_m"].get<double>(), 0.0);
  EXPECT_GT(c["radial_stiffness_N_per_m"].get<double>(), 0.0);
  EXPECT_FALSE(c["cantilever"].get<bool>());  // both ends pinned
  EXPECT_LT(std::abs(c["residual"]["stretch"].get<double>()), 1e-3);
  const World world = World::fromSceneJson(hybrid);
  ASSERT_TRUE(world.centerlineCalibration().has_value());
  EXPECT_EQ(world.centerlineCalibration()->fitted.stretch_stiffness, c["stretch_stiffness_N_per_m"].get<double>());
  // Given stiffnesses: nothing fitted, nothing reported.
  std::string given = hybrid;
  given.replace(given.find(R"("pins")"), 0,
                R"("centerline": {"stretch_stiffness": 1e4, "bending_stiffness": 3e4, "radial_stiffness": 0.05}, )");
  EXPECT_FALSE(World::fromSceneJson(given).centerlineCalibration().has_value());
  EXPECT_FALSE(World::fromSceneJson(kScene).centerlineCalibration().has_value());
}

TEST(Runner, SameSceneTwiceGivesIdenticalTracesApartFromTiming) {
  const fs::path a = freshDir("determinism_a"), b = freshDir("determinism_b");
  const RunSummary ra = runScene(parseScene(kScene), {a.string(), nullptr});
  const RunSummary rb = runScene(parseScene(kScene), {b.string(), nullptr});
  EXPECT_EQ(traceHashWithoutTiming(ra.trace_path), traceHashWithoutTiming(rb.trace_path));
  // The hash sees the physics: a different seed moves the load and changes it.
  std::string other = kScene;
  other.replace(other.find("\"seed\": 5"), 9, "\"seed\": 6");
  const fs::path c = freshDir("determinism_c");
  const RunSummary rc = runScene(parseScene(other), {c.string(), nullptr});
  EXPECT_NE(traceHashWithoutTiming(ra.trace_path), traceHashWithoutTiming(rc.trace_path));
}

#ifdef SUTURA_BINARY_DIR
int runCli(const std::string& args) {
  const std::string cmd = std::string(SUTURA_BINARY_DIR) + "/apps/sutura " + args + " > /dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(Cli, ExitCodesSayWhatHappened) {
  const fs::path dir = freshDir("cli");
  fs::create_directories(dir);
  std::ofstream(dir / "good.json") << kScene;
  std::ofstream(dir / "broken.json") << "{ \"tissue\": { ";
  std::ofstream(dir / "negative.json") << R"({"tissue": {"material": {"density": -5}}})";
  EXPECT_EQ(runCli("run " + (dir / "good.json").string() + " --out " + (dir / "out").string()), 0);
  EXPECT_TRUE(fs::exists(dir / "out" / "trace.csv"));
  EXPECT_EQ(runCli("run " + (dir / "broken.json").string() + " --out " + (dir / "o2").string()), 1);
  EXPECT_EQ(runCli("run " + (dir / "negative.json").string() + " --out " + (dir / "o3").string()), 1);
  EXPECT_EQ(runCli("run /nonexistent/scene.json"), 1);
  EXPECT_EQ(runCli("frobnicate"), 2);
  EXPECT_EQ(runCli("--help"), 0);
  EXPECT_EQ(runCli("vessel --out " + (dir / "v.obj").string() + " --rings 10 --around 8"), 0);
  EXPECT_EQ(runCli("vessel --out " + (dir / "v2.obj").string() + " --radius banana"), 1);
}
#endif

}  // namespace
}  // namespace sutura
