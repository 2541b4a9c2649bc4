#include "cutting_stage.hpp"

#include "world_impl.hpp"

namespace sutura {

namespace {

// The blade as the tissue sees it: edge and normal from the tools, the spine
// from the blade box's centre (perpendicular to the edge, in the blade plane).
tissue::BladeInput bladeInput(const tools::ScalpelView& view, double dt) {
  tissue::BladeInput b;
  b.edge = view.edge;
  b.dt = dt;
  const Vec3 e = (view.edge.end.p_WB - view.edge.end.p_WA).normalized();
  const Vec3 n = view.edge.normal_W.normalized();
  Vec3 back = view.blade.X_WB.p_WT - 0.5 * (view.edge.end.p_WA + view.edge.end.p_WB);
  back -= e.dot(back) * e + n.dot(back) * n;
  b.spine_W = back.normalized();
  // The blade's thickness is its box's extent along the blade normal.
  const Mat3 R = view.blade.X_WB.R_WT.toRotationMatrix();
  b.half_thickness = (R.transpose() * n).cwiseAbs().dot(view.blade.half_extents);
  b.blade = view.blade;
  return b;
}

}  // namespace

CuttingStage CuttingStage::make(World::Impl& w) {
  CuttingStage stage{tissue::Cutter(w.mesh, w.model, tissue::springConstants(w.scene.tissue.material, w.mapping),
                                    *w.scene.cutting),
                     -1, tissue::BladeInput{}, {}, tissue::CutStep{}, CutReadout{}};
  stage.readout.active = true;
  for (std::size_t i = 0; i < w.scene.tools.size(); ++i) {
    if (w.scene.tools[i].kind == tools::ToolKind::kScalpel) stage.slot = static_cast<int>(i);
  }
  return stage;
}

void CuttingStage::skipOwned(World::Impl& w, std::vector<collision::ToolShape>& sweeps) {
  const std::vector<std::uint8_t>& owned = cutter.ownedTriangles(w.mesh.triangles);
  if (owned.empty()) return;
  for (collision::ToolShape& s : sweeps)
    if (s.tool_feature == slot) s.skip_triangles = owned;
}

void CuttingStage::prepare(World::Impl& w) {
  blade = bladeInput(w.tool_world->scalpelView(w.tool_slots[slot].id), w.scene.time_step);
  // Only the scalpel's contacts take part in the cut: moved to the end of the
  // list after the cutter has dropped those its cut owns, and kept for finish().
  std::vector<collision::Contact>& contacts = w.collision_out.contacts;
  blade_contacts.clear();
  for (const collision::Contact& c : contacts)
    if (c.tool_feature == slot) blade_contacts.push_back(c);
  std::erase_if(contacts, [&](const collision::Contact& c) { return c.tool_feature == slot; });
  cutter.prepareContacts(blade, w.mesh.triangles, blade_contacts);
  contacts.insert(contacts.end(), blade_contacts.begin(), blade_contacts.end());
}

void CuttingStage::friction(World::Impl& w) {
  // The lips against the blade's faces join the solve as contact springs.
  cutter.sideContacts(blade, w.mesh.triangles, w.state.x, w.scene.contact.stiffness, w.contact_springs);
  w.spring_feature.resize(w.contact_springs.size(), slot);
  last.friction_on_tissue_W = cutter.applyFriction(blade, w.state.f_ext);
}

void CuttingStage::finish(World::Impl& w) {
  last = cutter.afterSolve(blade, blade_contacts, w.state.time, w.mesh, w.model, w.state, w.events);
  // The friction's reaction acts on the blade in the next tools step, like the contacts'.
  if (last.friction_on_tissue_W.squaredNorm() > 0) {
    tissue::ContactForce f;
    f.tool_feature = slot;
    f.force_W = last.friction_on_tissue_W;
    f.point_W = 0.5 * (blade.edge.end.p_WA + blade.edge.end.p_WB);
    w.tool_slots[slot].loads.push_back(f);
    w.tool_readout.tool_force_W -= last.friction_on_tissue_W;
  }
  w.tool_readout.tool_friction_force_W = -last.friction_on_tissue_W;
  w.tool_readout.surface_tension = last.surface_tension;
  w.tool_readout.cut_phase = last.phase;
  readout.phase = last.phase;
  readout.surface_tension = last.surface_tension;
  readout.fractures = cutter.fractures();
  readout.edited_this_step = last.edit.has_value();
  if (!last.edit) return;
  // Everything else holding vertex ids follows the edit.
  const tissue::IncisionResult& edit = *last.edit;
  auto t0 = Clock::now();
  w.collision_world->applyRemap(edit.remap, w.state.x, w.mesh.triangles);
  readout.collision_remap_us = microsecondsSince(t0);
  t0 = Clock::now();
  if (w.localized) {
    // The LR or hybrid body takes the edited wall; its region system is
    // rebuilt at the next step (bindings, centerline cut, held lips).
    w.localized->applyIncision(w.mesh, w.model, w.state.x, w.state.v, edit);
  } else {
    // The sparsity pattern changed with the split: the integrator is re-targeted
    // to the edited model in the storage it holds (a new one faulted in fresh
    // pages for its symbolic factor, ~12 ms of the next frame on the 1142-vertex
    // vessel against ~0.4 ms warm); its ordering, analysis and factorisation are
    // made on its next step, as a new integrator's would be.
    w.integrator.reset(w.model);
  }
  readout.solver_rebuild_us = microsecondsSince(t0);
  ++readout.edits;
  readout.components = edit.component_count;
  readout.edit_us = last.edit_us;
  readout.min_angle_deg = edit.min_angle_deg;
  readout.min_area_fraction = edit.min_area_fraction;
  readout.snap_energy_delta = edit.snap_energy_delta;
  const int n = w.model.nodeCount();
  w.f_contact = Points3::Zero(3, n);
  w.contact_springs.clear();
  w.spring_feature.clear();
  w.state.f_ext = Points3::Zero(3, n);  // loads are re-applied at the start of every step
  ++w.topology_version;
}

}  // namespace sutura
