// Thread-tissue contact detection: a suture thread seen as a polyline of capsules
// (its node positions and one radius) against the tissue mesh. Collision knows no
// suture type: the thread arrives as plain views and leaves as plain ThreadContact
// records, which the suture's response consumes.
//
// ThreadCollision reuses the tissue's CollisionWorld: its patch partition (the same
// 24..48-triangle patches, followed through cuts by their revision numbers) in a
// broad phase of its own, where the thread's links are grouped into a few chunk
// proxies (ThreadContactDef::links_per_chunk each), not one proxy per link; then a
// triangle-box cull, a conservative separation pre-test and the exact capsule kernel
// (capsule_triangle.hpp). Its contacts are the same records, bit for bit, as
// findThreadContacts() below (all links x all triangles) on the same input.
//
// Conventions: metres, world frame W; triangles counter-clockwise from outside, so
// a triangle's outward normal is n = (B - A) x (C - A) / |...|; contact normals follow
// contact.hpp (unit, from the triangle toward the thread).
#pragma once

#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/contact.hpp>

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace sutura::collision {

// The thread at one instant. Link k is the capsule of `radius` around the segment
// from node k to node k + 1.
struct ThreadGeometry {
  const Points3& p_WN;  // 3 x (links + 1) node positions, m; at least two nodes
  double radius = 0.0;  // m, >= 0
  // Per link, non-zero = left out (e.g. links through a puncture hole and its
  // neighbourhood, which lie in the wall by design). Empty: every link is tested.
  std::span<const std::uint8_t> excluded = {};
  int linkCount() const { return static_cast<int>(p_WN.cols()) - 1; }
};

struct ThreadContactDef {
  int links_per_chunk = 12;           // links per broad-phase proxy
  double margin = 0.0;                // m; contacts are reported at signed distance <= margin
  double broad_phase_slack = 0.5e-3;  // m; BroadPhaseDef::slack for the chunk and patch proxies
};
void validate(const ThreadContactDef& def);  // throws InputError naming the field

// One thread link within the margin of one tissue triangle.
struct ThreadContact {
  int link = -1;      // joins nodes link and link + 1
  int triangle = -1;  // index into the mesh's triangle list
  Vec3 barycentric = Vec3::Zero();        // of point_W in the triangle
  Vec3 point_W = Vec3::Zero();            // m, witness point on the triangle
  Vec3 point_thread_W = Vec3::Zero();     // m, witness point on the link's capsule surface
  Vec3 normal_W = Vec3::UnitZ();          // unit, from the triangle toward the link
  Vec3 triangle_normal_W = Vec3::UnitZ(); // unit outward normal n of the triangle
  double signed_distance = 0.0;           // m; > 0 gap, < 0 penetration
  // True when the link's centre segment meets the triangle (it passes through the
  // surface, or touches it): then normal_W is the kernel's shortest way out, which
  // may point to either side; the response decides the side itself.
  bool core_crosses = false;
  TriangleRegion region = TriangleRegion::kFace;
  Side side = Side::kFront;
};

// Brute force, the reference: every non-excluded link against every triangle with
// capsuleTriangle, kept at signed distance <= margin; ordered by (link, triangle).
// @throws InputError as ThreadCollision::query (thread fields, margin, mesh indices,
//         "triangle k" for a degenerate triangle).
void findThreadContacts(const Points3& p_WV, const std::vector<Triangle>& triangles, const ThreadGeometry& thread,
                        double margin, std::vector<ThreadContact>& out);

struct ThreadContactProfile {
  double seconds = 0.0;   // the whole query
  int chunks = 0;         // chunk proxies with at least one tested link
  int pairs = 0;          // (chunk, patch) pairs from the broad phase
  int pair_triangles = 0; // triangles in those patches
  int cull_candidates = 0;  // (link, triangle) pairs whose boxes overlap
  int kernel_calls = 0;   // of those, past the separation pre-test
  int contacts = 0;
  int touching = 0;       // of those, signed distance <= 0
};

struct ThreadContactOutput {
  std::vector<ThreadContact> contacts;  // ordered by (link, triangle)
  ThreadContactProfile profile;
};

class ThreadCollision {
 public:
  // @throws InputError on a bad def.
  explicit ThreadCollision(const ThreadContactDef& def = {});
  ~ThreadCollision();
  ThreadCollision(ThreadCollision&&) noexcept;
  ThreadCollision& operator=(ThreadCollision&&) noexcept;

  // The thread against the mesh at positions p_WV. `world` gives the patch partition
  // only (patchCount, patchTriangles, patchRevision): the boxes are computed here from
  // p_WV, so the answer is for p_WV whatever the world's last refit was. `triangles`
  // must be the world's mesh (the one its last construction or applyRemap got).
  // @throws InputError on p_WV or triangles not matching the world's sizes, a
  //         non-finite vertex ("vertex k"), a non-finite node ("ThreadGeometry::p_WN"),
  //         a bad radius ("ThreadGeometry::radius"), an exclusion mask of the wrong
  //         size ("ThreadGeometry::excluded") or a degenerate triangle met by a
  //         kernel ("triangle k").
  // tissue_unchanged: the caller promises that world, p_WV and triangles are what the
  // last query had (the thread alone moved, e.g. a contact response's re-detection within
  // one step); the tissue's checks and patch boxes are then skipped (~2 us of a query on
  // the suture scene). Ignored on the first query or if the patch count changed.
  void query(const CollisionWorld& world, const Points3& p_WV, const std::vector<Triangle>& triangles,
             const ThreadGeometry& thread, ThreadContactOutput& out, bool tissue_unchanged = false);

  const ThreadContactDef& def() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sutura::collision
