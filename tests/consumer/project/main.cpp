// An outside program using only the installed public API.
#include <sutura/engine/world.hpp>

#include <cmath>
#include <cstdio>

int main(int argc, char** argv) {
  if (argc < 2) return 2;
  // A scene from a file, and one from an inline JSON string with a fast integrator.
  sutura::World from_file = sutura::World::fromSceneFile(argv[1]);
  sutura::World world = sutura::World::fromSceneJson(R"({
    "name": "consumer",
    "tissue": {
      "mesh": { "vessel": { "radius": 0.003, "length": 0.06, "rings": 57, "around": 20 } },
      "integrator": { "kind": "fast_implicit" },
      "pins": [ { "kind": "ends" } ]
    },
    "loads": [ { "target": "vertex_normal", "vertex": 570, "force": 0.005 } ]
  })");
  for (int k = 0; k < 20; ++k) {
    if (!world.step()) return 3;
  }
  const sutura::RenderData render = world.renderData();
  const double displacement = world.maxDisplacement();
  std::printf("consumer: %d vertices, %zu triangles, t = %.3f s, max displacement %.3e m, topology %llu\n",
              world.vertexCount(), render.triangles->size(), world.time(), displacement,
              static_cast<unsigned long long>(render.topology_version));
  // A 5 mN point load moves the wall, by much less than the 3 mm radius.
  if (!(displacement > 1e-7 && displacement < 3e-3) || !std::isfinite(world.kineticEnergy())) return 4;
  if (from_file.vertexCount() != 1142) return 5;
  // Bad input is an exception naming the field, not a crash.
  try {
    sutura::World::fromSceneJson(R"({"tissue": {"material": {"youngs_modulus": -1}}})");
    return 6;
  } catch (const sutura::InputError& e) {
    std::printf("consumer: rejected as expected: %s\n", e.what());
  }
  return 0;
}
