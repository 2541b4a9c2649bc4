// The collision stage of a step: tissue patches and tool shapes in a broad phase,
// FCL bounding-volume trees to cull each touched patch's triangles, the exact kernels
// for the contact geometry. Takes plain views (vertex positions, triangle indices,
// posed shapes) and returns plain Contact records; no tissue, tool, Bullet or FCL
// type appears here.
//
// Per step the engine calls step(p_WV, tools, out) with the tissue's positions at the
// end of the step and each tool shape at the end of the step with its swept box;
// after a cut it calls applyRemap once with the cut's remap table and the new mesh.
//
// Conventions: metres, world frame W; triangles counter-clockwise from outside.
// Contacts follow contact.hpp and are the same, bit for bit, as findContacts() in
// mesh_contact.hpp on the whole mesh with the end-of-step shape and the same margin
// (less the triangles a shape skips, ToolShape::skip_triangles).
#pragma once

#include <sutura/collision/broad_phase.hpp>
#include <sutura/collision/contact.hpp>

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace sutura::collision {

struct CollisionWorldDef {
  int triangles_per_patch = 48;  // a patch is split until it has at most this many (so 24..48)
  double margin = 0.0;           // m; contacts are reported at signed distance <= margin
  double broad_phase_slack = 0.5e-3;  // m; BroadPhaseDef::slack for the proxies
  // m. A patch's FCL tree is refit only once one of its vertices has moved more than
  // this (along any axis) since the last fit; queries are inflated by it and the
  // found triangles re-checked against their current boxes, so the answer is exact.
  double cull_slack = 50e-6;
};
void validate(const CollisionWorldDef& def);  // throws InputError naming the field

// One tool shape for one step: where the contacts are computed (the end of the step)
// and a conservative box over the whole step (sweptBounds in broad_phase.hpp, or the
// caller's own), so a tool that passes through the tissue within a step still pairs
// with the patches it crossed.
struct ToolShape {
  int tool_feature = 0;  // copied into Contact::tool_feature
  Shape shape_W;         // at the end of the step
  Aabb swept_W;          // contains the shape at every instant of the step
  // Triangles this shape is not tested against (nonzero entry: skipped), one entry
  // per mesh triangle; empty: none. For triangles the caller meets another way:
  // a blade in its cut meets the lips with the cutter's side contacts, and their
  // kernels were most of the collision stage while cutting. Viewed, not copied:
  // it must stay valid for the step() call.
  std::span<const std::uint8_t> skip_triangles;
};
// Convenience: a shape moving with linearly interpolated points (see sweptBounds).
ToolShape linearSweep(int tool_feature, const Shape& start_W, const Shape& end_W);
// Convenience: shape_T carried rigidly by a tool frame from X_WT0 to X_WT1.
ToolShape rigidSweep(int tool_feature, const Shape& shape_T, const Pose& X_WT0, const Pose& X_WT1);

// What a cut hands collision: how old ids map to new, and which new triangles are
// new or have a new vertex list (split triangles, triangles moved onto duplicated
// vertices, added triangles). Every other new triangle must be the mapped image of an
// old one, with its vertices mapped.
struct TopologyRemap {
  std::vector<int> vertex_new_of_old;    // size: old vertex count; -1 = vertex removed
  std::vector<int> triangle_new_of_old;  // size: old triangle count; -1 = triangle removed
  std::vector<int> changed_triangles;    // new triangle ids
};

struct RemapResult {
  std::vector<int> rebuilt_patches;  // patches whose triangle set changed (incl. created)
  std::vector<int> created_patches;  // split off an over-full patch or made for new triangles
  std::vector<int> emptied_patches;  // lost all triangles; their proxies are gone
};

// Stage times (s) and counts of the last step, for the engine's Profile and the bench.
struct CollisionProfile {
  double refit_s = 0.0;        // patch boxes from the positions, broad-phase update
  double broad_phase_s = 0.0;  // tool proxies, tree-tree pair search
  double cull_s = 0.0;         // FCL tree refit of touched patches, tree queries
  double kernel_s = 0.0;       // exact shape-triangle kernels, contact records
  int pairs = 0;               // (tool shape, patch) candidate pairs
  int pair_triangles = 0;      // triangles in those patches (what the broad phase leaves)
  int rebases = 0;             // 1 if this refit recomputed every patch's reference box
  int patches_refit = 0;       // FCL trees refit this step (moved past cull_slack)
  int fcl_candidates = 0;      // leaves the FCL trees return for the slack-inflated query
  int cull_candidates = 0;     // of those, triangles whose current box meets the shape's box + margin
  int kernel_calls = 0;        // exact kernels run (candidates that pass a cheap separation pre-test)
  int contacts = 0;            // signed distance <= margin
  int touching = 0;            // of those, signed distance <= 0
};

struct CollisionOutput {
  std::vector<Contact> contacts;  // grouped by tool shape in input order, triangles ascending
  // Tool index (position in the tools span) and patch, including pairs made only by
  // the sweep: the engine can sub-step those.
  std::vector<ProxyPair> pairs;
  CollisionProfile profile;
};

class CollisionWorld {
 public:
  // p_WV: vertex positions (m, one column each); triangles index into it.
  // @throws InputError on an empty mesh, a non-finite vertex, an out-of-range index
  //         or a bad def.
  CollisionWorld(const Points3& p_WV, const std::vector<Triangle>& triangles, const CollisionWorldDef& def = {});
  ~CollisionWorld();
  CollisionWorld(CollisionWorld&&) noexcept;
  CollisionWorld& operator=(CollisionWorld&&) noexcept;

  // The whole stage: refit, updateTools, findPairs, narrowPhase, timed.
  // @throws InputError on positions of the wrong size or non-finite, a bad tool
  //         shape or swept box, or a degenerate triangle reaching a kernel ("triangle k").
  void step(const Points3& p_WV, std::span<const ToolShape> tools, CollisionOutput& out);

  // The stages, for callers that time or interleave them.
  // Each patch box is its vertices' box fattened by its largest vertex motion since the
  // last refit, so it holds the patch throughout the step; the broad-phase tree holds
  // conservative boxes and is updated only when the tissue drifts past the slack.
  void refit(const Points3& p_WV);
  void updateTools(std::span<const ToolShape> tools);
  void findPairs(std::vector<ProxyPair>& pairs);
  void narrowPhase(std::span<const ToolShape> tools, const std::vector<ProxyPair>& pairs, CollisionOutput& out);

  // Applies a cut without rebuilding the world: unaffected patches are renumbered
  // only; patches that lost or changed a triangle, or receive a new one (new triangles
  // go to the nearest affected patch), are rebuilt, and split if over twice the
  // target size. Positions are taken as the start of the next step.
  // @throws InputError on a table of the wrong size, an out-of-range id, a triangle
  //         that is neither mapped faithfully nor listed as changed, a bad mesh.
  RemapResult applyRemap(const TopologyRemap& remap, const Points3& p_WV, const std::vector<Triangle>& triangles);

  // Introspection (tests, benches, debug drawing).
  int patchCount() const;                       // including emptied patches
  int patchOf(int triangle) const;
  const std::vector<int>& patchTriangles(int patch) const;  // ascending
  // This step's box: the patch's vertices' box grown by their largest motion in the
  // last refit, so it holds the patch throughout the step (computed on request).
  Aabb patchBounds(int patch) const;
  // Passes that recomputed every patch's reference box (the tissue drifted past
  // broad_phase_slack since the last one); every other refit costs O(vertices) flops.
  std::int64_t rebases() const;
  std::uint64_t patchRevision(int patch) const;  // bumped on each rebuild
  int triangleCount() const;
  int vertexCount() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sutura::collision
