#include <sutura/collision/broad_phase.hpp>

#include "checks.hpp"

#include <BulletCollision/BroadphaseCollision/btDbvt.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace sutura::collision {

// ---------------------------------------------------------------- shape bounds

// mesh_contact.cpp's brute-force cull uses these same functions, so a pipeline
// that culls with them tests exactly the triangles brute force tests (bit for bit).
Aabb boundsOf(const Sphere& s) { return {s.p_WC.array() - s.radius, s.p_WC.array() + s.radius}; }
Aabb boundsOf(const Capsule& c) {
  return {c.p_WA.cwiseMin(c.p_WB).array() - c.radius, c.p_WA.cwiseMax(c.p_WB).array() + c.radius};
}
Aabb boundsOf(const Box& b) {
  const Vec3 e = b.X_WB.R_WT.normalized().toRotationMatrix().cwiseAbs() * b.half_extents;
  return {b.X_WB.p_WT - e, b.X_WB.p_WT + e};
}
Aabb boundsOf(const Shape& shape) {
  return std::visit([](const auto& s) { return boundsOf(s); }, shape);
}

namespace {

using detail::checkShape;
void checkShape(const Shape& shape) {
  std::visit([](const auto& s) { checkShape(s); }, shape);
}

void checkPose(const Pose& X, const char* where) {
  if (!X.isFinite()) throw InputError(where, "non-finite pose");
  const double qn = X.R_WT.norm();
  if (std::abs(qn - 1.0) > 1e-9) {
    std::ostringstream s;
    s.precision(17);
    s << "rotation quaternion must be unit, |q| = " << qn;
    throw InputError(where, s.str());
  }
}

// Largest distance from T's origin of any point of the shape (given in T).
double reach(const Sphere& s) { return s.p_WC.norm() + s.radius; }
double reach(const Capsule& c) { return std::max(c.p_WA.norm(), c.p_WB.norm()) + c.radius; }
double reach(const Box& b) { return b.X_WB.p_WT.norm() + b.half_extents.norm(); }

Sphere posed(const Pose& X, const Sphere& s) { return {X.apply(s.p_WC), s.radius}; }
Capsule posed(const Pose& X, const Capsule& c) { return {X.apply(c.p_WA), X.apply(c.p_WB), c.radius}; }
Box posed(const Pose& X, const Box& b) {
  Box out = b;
  out.X_WB = X * b.X_WB;
  return out;
}

void checkBounds(const Aabb& b) {
  if (!b.isFinite() || (b.lo.array() > b.hi.array()).any()) {
    std::ostringstream s;
    s.precision(17);
    s << "box must be finite with lo <= hi, got lo (" << b.lo.transpose() << ") hi (" << b.hi.transpose() << ")";
    throw InputError("Aabb", s.str());
  }
}

}  // namespace

Aabb sweptBounds(const Shape& start, const Shape& end) {
  if (start.index() != end.index()) throw InputError("sweptBounds", "start and end shapes are of different kinds");
  checkShape(start);
  checkShape(end);
  return boundsOf(start).merged(boundsOf(end));
}

Aabb sweptBounds(const Shape& shape_T, const Pose& X_WT0, const Pose& X_WT1) {
  checkShape(shape_T);
  checkPose(X_WT0, "sweptBounds::X_WT0");
  checkPose(X_WT1, "sweptBounds::X_WT1");
  // Angle of the relative rotation along the shortest slerp (Eigen's slerp takes it).
  const double dot = std::min(1.0, std::abs(X_WT0.R_WT.dot(X_WT1.R_WT)));
  const double theta = 2.0 * std::acos(dot);
  constexpr double kMaxPiece = 3.14159265358979323846 / 16.0;
  const int pieces = std::max(1, static_cast<int>(std::ceil(theta / kMaxPiece)));
  const double phi = theta / pieces;
  const double r = std::visit([](const auto& s) { return reach(s); }, shape_T);

  return std::visit(
      [&](const auto& s) {
        Aabb box = boundsOf(posed(X_WT0, s));
        for (int k = 1; k <= pieces; ++k) {
          const double t = static_cast<double>(k) / pieces;
          Pose X;
          X.R_WT = k == pieces ? X_WT1.R_WT : X_WT0.R_WT.slerp(t, X_WT1.R_WT);
          X.p_WT = k == pieces ? X_WT1.p_WT : ((1.0 - t) * X_WT0.p_WT + t * X_WT1.p_WT).eval();
          box = box.merged(boundsOf(posed(X, s)));
        }
        // Chord deviation bound, plus a rounding allowance for the sampled poses.
        const double slop = r * phi * phi / 8.0 + 64.0 * 2.2e-16 * (r + X_WT0.p_WT.norm() + X_WT1.p_WT.norm());
        return box.inflated(slop);
      },
      shape_T);
}

// ---------------------------------------------------------------- broad phase

void validate(const BroadPhaseDef& def) {
  if (!std::isfinite(def.slack) || def.slack < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.slack;
    throw InputError("BroadPhaseDef::slack", s.str());
  }
}

namespace {

btDbvtVolume toVolume(const Aabb& b) {
  return btDbvtVolume::FromMM(btVector3(b.lo.x(), b.lo.y(), b.lo.z()), btVector3(b.hi.x(), b.hi.y(), b.hi.z()));
}

struct Proxy {
  Aabb bounds;       // exact, what pairs are filtered with
  Aabb fat;          // the leaf's volume in the tree: bounds inflated by the slack
  btDbvtNode* leaf = nullptr;
  int user_id = -1;
  double slack = 0.0;  // m
  std::uint32_t generation = 0;
  ProxyKind kind = ProxyKind::kTool;
  bool alive = false;
};

}  // namespace

struct BroadPhase::Impl {
  BroadPhaseDef def;
  // Two trees, as btDbvtBroadphase keeps its sets apart: one tree-tree descent then
  // yields only tool-patch pairs.
  btDbvt tools;
  btDbvt patches;
  std::vector<Proxy> proxies;
  std::vector<int> free_slots;
  std::int64_t reinsertions = 0;
  int counts[2] = {0, 0};

  Proxy& get(ProxyId id) {
    if (id.index < 0 || id.index >= static_cast<int>(proxies.size()) || !proxies[id.index].alive ||
        proxies[id.index].generation != id.generation) {
      throw std::logic_error("BroadPhase: stale or unknown proxy id " + std::to_string(id.index));
    }
    return proxies[id.index];
  }
  btDbvt& tree(ProxyKind kind) { return kind == ProxyKind::kTool ? tools : patches; }
};

BroadPhase::BroadPhase(const BroadPhaseDef& def) : impl_(std::make_unique<Impl>()) {
  validate(def);
  impl_->def = def;
}
BroadPhase::~BroadPhase() = default;
BroadPhase::BroadPhase(BroadPhase&&) noexcept = default;
BroadPhase& BroadPhase::operator=(BroadPhase&&) noexcept = default;

ProxyId BroadPhase::createProxy(ProxyKind kind, const Aabb& bounds, int user_id, std::optional<double> slack) {
  checkBounds(bounds);
  if (slack) validate(BroadPhaseDef{*slack});
  int index;
  if (!impl_->free_slots.empty()) {
    index = impl_->free_slots.back();
    impl_->free_slots.pop_back();
  } else {
    index = static_cast<int>(impl_->proxies.size());
    impl_->proxies.emplace_back();
  }
  Proxy& p = impl_->proxies[index];
  p.bounds = bounds;
  p.slack = slack.value_or(impl_->def.slack);
  p.fat = bounds.inflated(p.slack);
  p.kind = kind;
  p.user_id = user_id;
  p.alive = true;
  // The leaf stores the slot index; the slot never moves while the proxy lives.
  p.leaf = impl_->tree(kind).insert(toVolume(p.fat), reinterpret_cast<void*>(static_cast<std::intptr_t>(index)));
  ++impl_->counts[static_cast<int>(kind)];
  return {index, p.generation};
}

void BroadPhase::moveProxy(ProxyId id, const Aabb& bounds) {
  checkBounds(bounds);
  Proxy& p = impl_->get(id);
  p.bounds = bounds;
  if (p.fat.contains(bounds)) return;  // still inside its slack box: the tree is still right
  p.fat = bounds.inflated(p.slack);
  btDbvtVolume v = toVolume(p.fat);
  impl_->tree(p.kind).update(p.leaf, v);
  ++impl_->reinsertions;
}

void BroadPhase::destroyProxy(ProxyId id) {
  Proxy& p = impl_->get(id);
  impl_->tree(p.kind).remove(p.leaf);
  p.leaf = nullptr;
  p.alive = false;
  ++p.generation;
  --impl_->counts[static_cast<int>(p.kind)];
  impl_->free_slots.push_back(id.index);
}

const Aabb& BroadPhase::bounds(ProxyId id) const { return impl_->get(id).bounds; }

namespace {

// Called by the tree-tree descent for each pair of leaves whose slack boxes overlap;
// keeps the pairs whose exact boxes overlap.
struct PairCollector : btDbvt::ICollide {
  const std::vector<Proxy>* proxies = nullptr;
  std::vector<ProxyPair>* out = nullptr;
  void Process(const btDbvtNode* a, const btDbvtNode* b) override {
    const Proxy& t = (*proxies)[static_cast<int>(reinterpret_cast<std::intptr_t>(a->data))];
    const Proxy& p = (*proxies)[static_cast<int>(reinterpret_cast<std::intptr_t>(b->data))];
    if (t.bounds.overlaps(p.bounds)) out->push_back({t.user_id, p.user_id});
  }
};

}  // namespace

void BroadPhase::findPairs(std::vector<ProxyPair>& pairs) {
  pairs.clear();
  PairCollector collector;
  collector.proxies = &impl_->proxies;
  collector.out = &pairs;
  // The persistent-stack variant reuses the tree's own stack: btDbvt::collideTT
  // allocates a fresh one on every call.
  impl_->tools.collideTTpersistentStack(impl_->tools.m_root, impl_->patches.m_root, collector);
  std::sort(pairs.begin(), pairs.end(), [](const ProxyPair& a, const ProxyPair& b) {
    return a.tool != b.tool ? a.tool < b.tool : a.patch < b.patch;
  });
}

int BroadPhase::proxyCount(ProxyKind kind) const { return impl_->counts[static_cast<int>(kind)]; }
std::int64_t BroadPhase::reinsertions() const { return impl_->reinsertions; }

}  // namespace sutura::collision
