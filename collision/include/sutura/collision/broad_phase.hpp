// Broad phase: tool-shape and tissue-patch proxies as axis-aligned boxes, and the
// (tool, patch) pairs whose boxes overlap. A Bullet btDbvt does the searching; none of
// its types appears here.
//
// Conventions: metres, world frame W. Boxes are closed: touching boxes overlap,
// matching the cull in mesh_contact.hpp, so a triangle that brute force would test
// is never lost at a shared face.
#pragma once

#include <sutura/collision/shapes.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <variant>
#include <vector>

namespace sutura::collision {

// Axis-aligned box [lo, hi] in W, m. An empty box has lo > hi on some axis.
struct Aabb {
  Vec3 lo = Vec3::Zero();
  Vec3 hi = Vec3::Zero();

  bool overlaps(const Aabb& other) const {
    return (lo.array() <= other.hi.array()).all() && (other.lo.array() <= hi.array()).all();
  }
  bool contains(const Aabb& other) const {
    return (lo.array() <= other.lo.array()).all() && (other.hi.array() <= hi.array()).all();
  }
  Aabb inflated(double d) const { return {lo.array() - d, hi.array() + d}; }
  Aabb merged(const Aabb& other) const { return {lo.cwiseMin(other.lo), hi.cwiseMax(other.hi)}; }
  bool isFinite() const { return lo.allFinite() && hi.allFinite(); }
};

// A tool shape of any kind, as the contact kernels take it.
using Shape = std::variant<Sphere, Capsule, Box>;

// Tight boxes of posed shapes (mesh_contact.cpp's brute-force cull uses them too).
Aabb boundsOf(const Sphere& shape);
Aabb boundsOf(const Capsule& shape);
Aabb boundsOf(const Box& shape);
Aabb boundsOf(const Shape& shape);

// The shape's box over a step from `start` to `end`, as the union of the two boxes.
// Conservative when every point of the shape moves on a straight line: a sphere's
// centre or a capsule's end points interpolated linearly, a box that translates
// without rotating. A rotating shape needs the rigid-motion overload below, or a
// bound of the caller's own.
// @throws InputError if the two shapes are of different kinds or either is non-finite.
Aabb sweptBounds(const Shape& start, const Shape& end);

// The box swept by shape_T (given in the tool frame T) while T moves from X_WT0 to
// X_WT1 with its origin on a straight line and its orientation on the shortest slerp
// (constant angular velocity about a fixed axis): the motion the tools' keyframe
// trajectories use within a step. Conservative over the arc, e.g. for a rotating
// curved needle: the step is split into k pieces of rotation phi <= pi/16, and every
// point q of the shape stays within |q| phi^2 / 8 of the chord between its positions
// at the ends of a piece (a C^2 path vanishing at both ends deviates by at most
// max|accel| / 8, and the centripetal acceleration is phi^2 |q| per unit piece time;
// the translation is linear and cancels). So the bound is the union of the k + 1
// sampled boxes, inflated by r_max phi^2 / 8, r_max the shape's reach from T's origin.
// @throws InputError on non-finite poses, a non-unit quaternion or a bad shape.
Aabb sweptBounds(const Shape& shape_T, const Pose& X_WT0, const Pose& X_WT1);

enum class ProxyKind : std::uint8_t { kTool, kPatch };

// Generational handle: a destroyed proxy's id is refused even after its slot is reused.
struct ProxyId {
  int index = -1;
  std::uint32_t generation = 0;
};

// A tool proxy and a patch proxy whose boxes overlap, by the user ids given at creation.
struct ProxyPair {
  int tool = -1;
  int patch = -1;
  friend bool operator==(const ProxyPair&, const ProxyPair&) = default;
};

struct BroadPhaseDef {
  // m. Tree leaves hold the proxy box inflated by this much, so a proxy that moves
  // less than that is not re-inserted (Bullet's btDbvtBroadphase does the same with
  // gDbvtMargin, which is a fixed 0.05 "units": 5 cm here, hence our own tree).
  // Pairs are always filtered against the exact boxes: the slack changes cost, never
  // the answer.
  double slack = 0.5e-3;
};
void validate(const BroadPhaseDef& def);  // throws InputError naming the field

class BroadPhase {
 public:
  explicit BroadPhase(const BroadPhaseDef& def = {});
  ~BroadPhase();
  BroadPhase(BroadPhase&&) noexcept;
  BroadPhase& operator=(BroadPhase&&) noexcept;
  BroadPhase(const BroadPhase&) = delete;
  BroadPhase& operator=(const BroadPhase&) = delete;

  // `slack` overrides BroadPhaseDef::slack for this proxy (e.g. 0 for a box that the
  // caller already keeps conservative and moves rarely).
  // @throws InputError on a non-finite or inverted box, or a bad slack.
  ProxyId createProxy(ProxyKind kind, const Aabb& bounds, int user_id, std::optional<double> slack = {});
  // @throws InputError on a bad box; std::logic_error on a stale or unknown id.
  void moveProxy(ProxyId id, const Aabb& bounds);
  void destroyProxy(ProxyId id);
  const Aabb& bounds(ProxyId id) const;

  // Every (tool, patch) pair whose exact boxes overlap, sorted by (tool, patch) user
  // id. Tool-tool and patch-patch pairs are never reported. `pairs` is overwritten.
  void findPairs(std::vector<ProxyPair>& pairs);

  int proxyCount(ProxyKind kind) const;
  // Leaf re-insertions so far (a proxy that left its slack box): for tests and benches.
  std::int64_t reinsertions() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sutura::collision
