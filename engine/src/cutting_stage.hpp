// Private to the engine: the cutting stage of a scene with a "cutting" block.
// It turns the scalpel into a tissue::BladeInput each step, lets the Cutter
// adjust the blade's contacts and add friction before the solve, and after the
// solve applies the Cutter's topology edits to everything else in the World
// that holds vertex ids (collision patches, the integrator's pattern, scratch).
#pragma once

#include <sutura/collision/collision_world.hpp>
#include <sutura/engine/world.hpp>
#include <sutura/tissue/cutting.hpp>

namespace sutura {

struct CuttingStage {
  tissue::Cutter cutter;
  int slot = -1;  // the scalpel's index in World::Impl::tool_slots
  tissue::BladeInput blade;
  std::vector<collision::Contact> blade_contacts;  // this step's scalpel contacts, as the cutter left them
  tissue::CutStep last;
  CutReadout readout;

  static CuttingStage make(World::Impl& w);
  // Before collision: the blade's shapes skip the triangles the cutter meets
  // with its own side contacts (Cutter::ownedTriangles).
  void skipOwned(World::Impl& w, std::vector<collision::ToolShape>& sweeps);
  // After collision, before the contact response.
  void prepare(World::Impl& w);
  // Before the solve, after the contact response: friction into f_ext.
  void friction(World::Impl& w);
  // After the solve and the contact read-back.
  void finish(World::Impl& w);
};

}  // namespace sutura
