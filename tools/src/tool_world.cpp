#include <sutura/tools/detail/bullet_inspect.hpp>
#include <sutura/tools/tool_world.hpp>

#include "implicit_coupling.hpp"
#include "ray_kernels.hpp"
#include "tool_geometry.hpp"
#include "validation.hpp"

#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sutura::tools {

const char* toString(ToolKind kind) {
  switch (kind) {
    case ToolKind::kScalpel: return "scalpel";
    case ToolKind::kNeedle: return "needle";
  }
  return "unknown";
}

const char* toString(ToolMode mode) {
  switch (mode) {
    case ToolMode::kKinematic: return "kinematic";
    case ToolMode::kDynamic: return "dynamic";
  }
  return "unknown";
}

const char* toString(ToolPart part) {
  switch (part) {
    case ToolPart::kBlade: return "blade";
    case ToolPart::kHandle: return "handle";
    case ToolPart::kNeedleShaft: return "needle_shaft";
  }
  return "unknown";
}

void validate(const ToolWorldDef& def) {
  detail::requirePositive(def.time_step, "ToolWorldDef::time_step");
  if (def.substeps < 1 || def.substeps > 1000) {
    throw InputError("ToolWorldDef::substeps", "must be in [1, 1000], got " + std::to_string(def.substeps));
  }
  detail::requireFinite(def.gravity, "ToolWorldDef::gravity");
}

namespace {

btVector3 toBt(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
Vec3 fromBt(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
btTransform toBt(const Pose& X) {
  const Eigen::Quaterniond& q = X.R_WT;
  return btTransform(btQuaternion(q.x(), q.y(), q.z(), q.w()), toBt(X.p_WT));
}
Pose fromBt(const btTransform& X) {
  const btQuaternion q = X.getRotation();
  Pose P;
  P.R_WT = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized();
  P.p_WT = fromBt(X.getOrigin());
  return P;
}
bool isFinite(const btVector3& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

// Bullet takes its contact-breaking threshold from the process-wide global
// gContactBreakingThreshold (2 cm, shared with collision/'s Bullet use), scaled
// by the shape's size. Overriding it per shape sets it at the tool's own scale
// without touching the global.
class ToolCompoundShape : public btCompoundShape {
 public:
  explicit ToolCompoundShape(double breaking_threshold)
      : btCompoundShape(/*enableDynamicAabbTree=*/false), breaking_threshold_(breaking_threshold) {}
  btScalar getContactBreakingThreshold(btScalar) const override { return breaking_threshold_; }

 private:
  double breaking_threshold_;
};

// A filter group of our own, paired with nothing (mask 0 below).
constexpr int kToolGroup = 64;

// Every Bullet threshold of a tool body, scaled from its thinnest feature
// (0.2 mm for both default tools). Bullet's defaults assume metre-sized bodies
// (4 cm margins, 0.8 m/s sleeping threshold, 2 cm breaking threshold). The CCD
// and contact values act only on contact pairs, which this world never forms,
// and Bullet clamps CCD motion of convex bodies only, never of a compound: they
// are set so that nothing here runs on a metre-scale default (docs/tools.md).
struct BodySettings {
  double box_margin;                    // inside the box: outer faces stay at the half extents
  double ccd_motion_threshold;          // CCD once a step moves the body by more than this
  double ccd_swept_sphere_radius;       // CCD sphere, inside the thinnest part
  double contact_processing_threshold;  // contacts farther than this are not solved
  double contact_breaking_threshold;    // manifold points separating farther are dropped
};

BodySettings settingsFor(const detail::ToolGeometry& g) {
  BodySettings s{};
  s.box_margin = std::min(1.0e-5, 0.1 * g.smallest_feature);
  s.ccd_motion_threshold = 0.5 * g.smallest_feature;
  s.ccd_swept_sphere_radius = 0.8 * g.smallest_feature;
  s.contact_processing_threshold = g.smallest_feature;
  s.contact_breaking_threshold = g.smallest_feature;
  return s;
}

struct Tool {
  ToolKind kind = ToolKind::kScalpel;
  ToolMode mode = ToolMode::kKinematic;
  CouplingDef coupling;
  detail::ToolGeometry geom;
  Pose X_BT;  // T in the body (principal) frame
  std::unique_ptr<ToolCompoundShape> compound;
  std::vector<std::unique_ptr<btCollisionShape>> children;
  std::unique_ptr<btRigidBody> body;

  enum class Source { kHeld, kTrajectory, kDevice };
  Source source = Source::kHeld;
  Pose held;
  std::optional<Trajectory> trajectory;
  DeviceInput device;

  // The hand: a grasped tool's target is the source's pose (the hand) times X_HT.
  bool grasped = true;
  Pose X_HT;        // grip offset, identity until a regrasp
  Pose X_WH;        // the hand's pose at the end of the last step

  Pose X_WT;        // now
  Pose X_WT_start;  // at the start of the last step
  Pose target;      // where the last step went
  Vec3 v_WT = Vec3::Zero();
  Vec3 w_W = Vec3::Zero();
  std::vector<ExternalLoad> pending;
  ToolWrenches wrenches;
  std::optional<Pose> carry_to;  // released and carried: where the next step places it (carry())
  bool carried = false;          // the last step placed it there

  // Integrated as a rigid body (Bullet dynamic) rather than placed on its target.
  bool freeBody() const { return (mode == ToolMode::kDynamic || !grasped) && !carry_to; }
};

struct Slot {
  std::uint32_t generation = 0;
  std::unique_ptr<Tool> tool;
};

// Per-step bookkeeping of one tool.
struct StepStart {
  btTransform X_WB;
  btVector3 v, w;
  std::vector<Vec3> p_BQ;  // load points carried with the body
  Vec3 v_target = Vec3::Zero(), w_target = Vec3::Zero();
  bool failed = false;
  std::string failure;
};

Mat3 worldInertia(const detail::ToolGeometry& g, const Mat3& R_WB) {
  return R_WB * g.principal_moments.asDiagonal() * R_WB.transpose();
}

// Coupling inputs at body pose X_WB, without loads.
detail::ImplicitStepInput couplingInput(const Tool& t, const Pose& X_WB, const btVector3& v, const btVector3& w,
                                        const Pose& target, const Vec3& v_target, const Vec3& w_target, double dt,
                                        const Vec3& gravity) {
  detail::ImplicitStepInput in;
  in.dt = dt;
  in.mass = t.geom.mass.mass;
  const Mat3 R_WB = X_WB.R_WT.toRotationMatrix();
  in.I_W = worldInertia(t.geom, R_WB);
  in.p_WCm = X_WB.p_WT;
  in.v_WCm = fromBt(v);
  in.w_W = fromBt(w);
  const Pose X_WT = X_WB * t.X_BT;
  in.p_WT = X_WT.p_WT;
  in.R_WT = X_WT.R_WT;
  in.p_WTarget = target.p_WT;
  in.R_WTarget = target.R_WT;
  in.v_WTarget = v_target;
  in.w_WTarget = w_target;
  const double zeta = t.coupling.damping_ratio;
  in.k_linear = t.coupling.linear_stiffness;
  in.d_linear = 2.0 * zeta * std::sqrt(t.coupling.linear_stiffness * in.mass);
  in.k_angular = t.coupling.angular_stiffness;
  const Vec3 d_principal = 2.0 * zeta * (t.coupling.angular_stiffness * t.geom.principal_moments).cwiseSqrt();
  in.D_angular_W = R_WB * d_principal.asDiagonal() * R_WB.transpose();
  in.gravity = gravity;
  return in;
}

// A released tool: the same implicit rigid-body step with the coupling removed
// (gravity and the loads stay).
void freeOfCoupling(detail::ImplicitStepInput& in) {
  in.k_linear = in.d_linear = in.k_angular = 0.0;
  in.D_angular_W.setZero();
}

Vec3 loadForceAt(const ExternalLoad& load, const Vec3& p_WQ) {
  return load.force_W - load.stiffness_W * (p_WQ - load.p_WQ);
}

}  // namespace

struct ToolWorld::Impl {
  ToolWorldDef def;
  double time = 0.0;
  std::vector<Event> events;
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld world{&dispatcher, &broadphase, &solver, &config};
  std::vector<Slot> slots;
  std::vector<std::uint32_t> free_slots;
  std::vector<Event> grip_events;  // grasp / release between steps, reported by the next

  void gripEvent(EventKind kind, ToolId id, const Tool& t, const char* what) {
    Event e;
    e.time = time;
    e.kind = kind;
    e.where = static_cast<int>(id.index);
    e.point_W = t.X_WT.p_WT;
    e.detail = std::string(toString(t.kind)) + " tool " + std::to_string(id.index) + " " + what;
    grip_events.push_back(std::move(e));
  }

  explicit Impl(const ToolWorldDef& d) : def(d) {
    // Gravity is part of the implicit coupling step, so Bullet must not add it again.
    world.setGravity(btVector3(0, 0, 0));
    // Ray casts and collision read AABBs after integration moved the bodies.
    world.setForceUpdateAllAabbs(true);
    dispatcher.setDispatcherFlags(btCollisionDispatcher::CD_USE_RELATIVE_CONTACT_BREAKING_THRESHOLD);
    btContactSolverInfo& info = world.getSolverInfo();
    info.m_numIterations = 20;
    // Split impulse corrects penetration without adding velocity; Bullet only
    // uses it beyond 4 cm by default, i.e. never for millimetre tools.
    info.m_splitImpulse = 1;
    info.m_splitImpulsePenetrationThreshold = -1.0e-5;
    info.m_linearSlop = 0.0;
    btDispatcherInfo& dispatch = world.getDispatchInfo();
    dispatch.m_useContinuous = true;
    dispatch.m_allowedCcdPenetration = 1.0e-5;  // default 4 cm: a whole needle
  }

  ~Impl() {
    // btCollisionWorld's destructor touches its objects' proxies: detach first.
    for (Slot& s : slots) {
      if (s.tool) world.removeRigidBody(s.tool->body.get());
    }
  }

  Tool& get(ToolId id) {
    if (id.index >= slots.size() || !slots[id.index].tool || slots[id.index].generation != id.generation) {
      throw std::out_of_range("ToolWorld: unknown or removed tool id " + std::to_string(id.index) + "/" +
                              std::to_string(id.generation));
    }
    return *slots[id.index].tool;
  }
  const Tool& get(ToolId id) const { return const_cast<Impl*>(this)->get(id); }

  ToolId add(detail::ToolGeometry geom, const CouplingDef& coupling, const ToolMotionDef& motion) {
    const Pose X_WT = checkedPose(motion.X_WT, "ToolMotionDef::X_WT");
    auto t = std::make_unique<Tool>();
    t->kind = geom.kind;
    t->mode = motion.mode;
    t->coupling = coupling;
    t->geom = std::move(geom);
    t->X_BT = t->geom.X_TB.inverse();
    t->X_WT = t->X_WT_start = t->target = t->held = t->X_WH = X_WT;

    const BodySettings bs = settingsFor(t->geom);
    t->compound = std::make_unique<ToolCompoundShape>(bs.contact_breaking_threshold);
    // The children carry their own margins; the compound's would only pad its AABB.
    t->compound->setMargin(0.0);
    for (const detail::BoxPart& b : t->geom.boxes) {
      auto shape = std::make_unique<btBoxShape>(toBt(b.half_extents));
      shape->setMargin(bs.box_margin);
      t->compound->addChildShape(toBt(t->X_BT * b.X_TS), shape.get());
      t->children.push_back(std::move(shape));
    }
    for (const detail::CapsulePart& c : t->geom.capsules) {
      const Vec3 axis = c.p_TB - c.p_TA;
      // btCapsuleShape lies along its local y axis; its margin is its radius.
      auto shape = std::make_unique<btCapsuleShape>(c.radius, axis.norm());
      Pose X_TS;
      X_TS.R_WT = Eigen::Quaterniond::FromTwoVectors(Vec3::UnitY(), axis.normalized());
      X_TS.p_WT = 0.5 * (c.p_TA + c.p_TB);
      t->compound->addChildShape(toBt(t->X_BT * X_TS), shape.get());
      t->children.push_back(std::move(shape));
    }

    const bool dynamic = motion.mode == ToolMode::kDynamic;
    const double mass = dynamic ? t->geom.mass.mass : 0.0;
    const Vec3 inertia = dynamic ? t->geom.principal_moments : Vec3::Zero();
    btRigidBody::btRigidBodyConstructionInfo info(mass, nullptr, t->compound.get(), toBt(inertia));
    info.m_startWorldTransform = toBt(X_WT * t->geom.X_TB);
    info.m_linearDamping = 0.0;   // the coupling damps; Bullet's drag would fight the target
    info.m_angularDamping = 0.0;
    info.m_friction = 0.3;        // steel on wet steel; unused while tools pair with nothing
    info.m_rollingFriction = 0.0;
    info.m_spinningFriction = 0.0;
    info.m_restitution = 0.0;     // no bounce; unused while tools pair with nothing
    info.m_linearSleepingThreshold = 0.0;  // Bullet's 0.8 m/s would freeze a hand-held tool
    info.m_angularSleepingThreshold = 0.0;
    info.m_additionalDamping = false;
    t->body = std::make_unique<btRigidBody>(info);
    if (!dynamic) t->body->setCollisionFlags(t->body->getCollisionFlags() | btCollisionObject::CF_KINEMATIC_OBJECT);
    // A tool is driven every step; a sleeping tool would ignore its target.
    t->body->setActivationState(DISABLE_DEACTIVATION);
    t->body->setCcdMotionThreshold(bs.ccd_motion_threshold);
    t->body->setCcdSweptSphereRadius(bs.ccd_swept_sphere_radius);
    t->body->setContactProcessingThreshold(bs.contact_processing_threshold);
    // The thin arc's inertia is strongly anisotropic: the implicit gyroscopic
    // term keeps free spinning stable where the explicit one would not.
    t->body->setFlags(BT_DISABLE_WORLD_GRAVITY | BT_ENABLE_GYROSCOPIC_FORCE_IMPLICIT_BODY);
    t->body->setGravity(btVector3(0, 0, 0));

    std::uint32_t index;
    if (!free_slots.empty()) {
      index = free_slots.back();
      free_slots.pop_back();
    } else {
      index = static_cast<std::uint32_t>(slots.size());
      slots.emplace_back();
    }
    t->body->setUserIndex(static_cast<int>(index));
    // Mask 0: no broad-phase pairs, so Bullet's solver never adds a contact
    // impulse the reported wrenches would not show. The proxy still serves
    // ray culling.
    world.addRigidBody(t->body.get(), kToolGroup, 0);
    world.updateSingleAabb(t->body.get());
    slots[index].tool = std::move(t);
    return {index, slots[index].generation};
  }
};

ToolWorld::ToolWorld(const ToolWorldDef& def) {
  validate(def);
  impl_ = std::make_unique<Impl>(def);
}
ToolWorld::~ToolWorld() = default;
ToolWorld::ToolWorld(ToolWorld&&) noexcept = default;
ToolWorld& ToolWorld::operator=(ToolWorld&&) noexcept = default;

ToolId ToolWorld::addScalpel(const ScalpelDef& def, const ToolMotionDef& motion) {
  validate(def);
  return impl_->add(detail::scalpelGeometry(def), def.coupling, motion);
}

ToolId ToolWorld::addNeedle(const NeedleDef& def, const ToolMotionDef& motion) {
  validate(def);
  return impl_->add(detail::needleGeometry(def), def.coupling, motion);
}

void ToolWorld::removeTool(ToolId id) {
  Tool& t = impl_->get(id);
  impl_->world.removeRigidBody(t.body.get());
  Slot& s = impl_->slots[id.index];
  s.tool.reset();
  ++s.generation;
  impl_->free_slots.push_back(id.index);
}

bool ToolWorld::contains(ToolId id) const {
  return id.index < impl_->slots.size() && impl_->slots[id.index].tool &&
         impl_->slots[id.index].generation == id.generation;
}

std::vector<ToolId> ToolWorld::tools() const {
  std::vector<ToolId> ids;
  for (std::uint32_t i = 0; i < impl_->slots.size(); ++i) {
    if (impl_->slots[i].tool) ids.push_back({i, impl_->slots[i].generation});
  }
  return ids;
}

void ToolWorld::setTrajectory(ToolId id, Trajectory trajectory) {
  Tool& t = impl_->get(id);
  t.trajectory = std::move(trajectory);
  t.device = nullptr;
  t.source = Tool::Source::kTrajectory;
}

void ToolWorld::setDeviceInput(ToolId id, DeviceInput input) {
  if (!input) throw InputError("ToolWorld::setDeviceInput", "input callback is empty");
  Tool& t = impl_->get(id);
  t.device = std::move(input);
  t.trajectory.reset();
  t.source = Tool::Source::kDevice;
}

void ToolWorld::setTargetPose(ToolId id, const Pose& X_WT) {
  Tool& t = impl_->get(id);
  t.held = checkedPose(X_WT, "ToolWorld::setTargetPose X_WT");
  t.trajectory.reset();
  t.device = nullptr;
  t.source = Tool::Source::kHeld;
}

namespace {

// A kinematic tool's body is made a dynamic one with the tool's mass while released,
// and kinematic again when grasped. Bullet sorts bodies into static and moving when
// they are added (a body made with mass 0 is flagged static), so the body leaves the
// world and comes back with its new mass.
void setBulletDynamic(btDiscreteDynamicsWorld& world, Tool& t, bool dynamic) {
  btRigidBody& body = *t.body;
  world.removeRigidBody(&body);
  if (dynamic) {
    body.setCollisionFlags(body.getCollisionFlags() & ~btCollisionObject::CF_KINEMATIC_OBJECT);
    body.setMassProps(t.geom.mass.mass, toBt(t.geom.principal_moments));
  } else {
    body.setCollisionFlags(body.getCollisionFlags() | btCollisionObject::CF_KINEMATIC_OBJECT);
    body.setMassProps(0.0, btVector3(0, 0, 0));
  }
  body.updateInertiaTensor();
  body.setActivationState(DISABLE_DEACTIVATION);
  world.addRigidBody(&body, kToolGroup, 0);  // mask 0 as in add(): no broad-phase pairs
}

}  // namespace

void ToolWorld::release(ToolId id) {
  Tool& t = impl_->get(id);
  if (!t.grasped) return;
  t.grasped = false;
  if (t.mode == ToolMode::kKinematic) {
    // It leaves the hand with the hand's velocity.
    setBulletDynamic(impl_->world, t, true);
    const Pose X_WB = t.X_WT * t.geom.X_TB;
    t.body->setCenterOfMassTransform(toBt(X_WB));
    t.body->setLinearVelocity(toBt(t.v_WT + t.w_W.cross(X_WB.p_WT - t.X_WT.p_WT)));
    t.body->setAngularVelocity(toBt(t.w_W));
  }
  impl_->gripEvent(EventKind::kToolReleased, id, t, "released by the hand");
}

void ToolWorld::grasp(ToolId id) {
  Tool& t = impl_->get(id);
  if (t.grasped) return;
  t.grasped = true;
  t.carry_to.reset();
  t.X_HT = t.X_WH.inverse() * t.X_WT;
  // The next step's target velocity is the hand's motion carried through the grip.
  t.target = t.X_WT;
  if (t.mode == ToolMode::kKinematic) {
    setBulletDynamic(impl_->world, t, false);
    t.body->setWorldTransform(toBt(t.X_WT * t.geom.X_TB));
    t.body->setLinearVelocity(btVector3(0, 0, 0));
    t.body->setAngularVelocity(btVector3(0, 0, 0));
  }
  impl_->gripEvent(EventKind::kToolGrasped, id, t, "grasped where it lay");
}

bool ToolWorld::grasped(ToolId id) const { return impl_->get(id).grasped; }

void ToolWorld::carry(ToolId id, const Pose& X_WT) {
  Tool& t = impl_->get(id);
  if (t.grasped) throw InputError("ToolWorld::carry", "the tool is grasped: the hand places it, not carry()");
  t.carry_to = checkedPose(X_WT, "ToolWorld::carry X_WT");
}

bool ToolWorld::carried(ToolId id) const { return impl_->get(id).carried; }
Pose ToolWorld::gripOffset(ToolId id) const { return impl_->get(id).X_HT; }

void ToolWorld::addLoad(ToolId id, const ExternalLoad& load) {
  Tool& t = impl_->get(id);
  detail::requireFinite(load.force_W, "ExternalLoad::force_W");
  detail::requireFinite(load.p_WQ, "ExternalLoad::p_WQ");
  detail::requireFinite(load.torque_W, "ExternalLoad::torque_W");
  if (!load.stiffness_W.allFinite()) throw InputError("ExternalLoad::stiffness_W", "must be finite");
  if (!load.damping_W.allFinite()) throw InputError("ExternalLoad::damping_W", "must be finite");
  t.pending.push_back(load);
}

void ToolWorld::step() {
  Impl& w = *impl_;
  const double h = w.def.time_step;
  const int n = w.def.substeps;
  const double dt = h / n;
  const double t_end = w.time + h;

  // 1. Every target is fetched and checked before any state changes, so bad
  //    device input leaves the world as it was.
  std::vector<Pose> hands(w.slots.size()), targets(w.slots.size());
  for (std::size_t i = 0; i < w.slots.size(); ++i) {
    const Tool* t = w.slots[i].tool.get();
    if (!t) continue;
    const std::string where = "ToolWorld::step target of tool " + std::to_string(i);
    switch (t->source) {
      case Tool::Source::kHeld: hands[i] = t->held; break;
      case Tool::Source::kTrajectory: hands[i] = checkedPose(t->trajectory->sample(t_end), where); break;
      case Tool::Source::kDevice: hands[i] = checkedPose(t->device(t_end), where + " (device input)"); break;
    }
    // A released tool has no target; its own pose stands in (no coupling acts),
    // unless it is carried to a pose.
    targets[i] = t->grasped ? hands[i] * t->X_HT : t->carry_to ? *t->carry_to : t->X_WT;
  }
  w.events.clear();
  w.events.insert(w.events.end(), w.grip_events.begin(), w.grip_events.end());
  w.grip_events.clear();

  // 2. Start of step.
  std::vector<StepStart> start(w.slots.size());
  for (std::size_t i = 0; i < w.slots.size(); ++i) {
    Tool* t = w.slots[i].tool.get();
    if (!t) continue;
    StepStart& s = start[i];
    s.X_WB = t->body->getCenterOfMassTransform();
    s.v = t->body->getLinearVelocity();
    s.w = t->body->getAngularVelocity();
    const Pose X_BW = fromBt(s.X_WB).inverse();
    for (const ExternalLoad& load : t->pending) s.p_BQ.push_back(X_BW.apply(load.p_WQ));
    s.v_target = (targets[i].p_WT - t->target.p_WT) / h;
    s.w_target = detail::rotationVector(targets[i].R_WT * t->target.R_WT.conjugate()) / h;
    t->X_WT_start = t->X_WT;
  }

  auto restore = [](btRigidBody& body, const btTransform& X, const btVector3& v, const btVector3& om) {
    body.setCenterOfMassTransform(X);
    body.setInterpolationWorldTransform(X);
    body.setLinearVelocity(v);
    body.setAngularVelocity(om);
    body.setInterpolationLinearVelocity(v);
    body.setInterpolationAngularVelocity(om);
    body.clearForces();
  };
  auto fail = [&](std::size_t i, const std::string& why) {
    StepStart& s = start[i];
    if (s.failed) return;
    s.failed = true;
    s.failure = why;
    // Held still at its start for the remaining substeps; restored fully below.
    restore(*w.slots[i].tool->body, s.X_WB, btVector3(0, 0, 0), btVector3(0, 0, 0));
  };

  // 3. Substeps: targets move linearly (slerp) through the frame; loads are
  //    those given for the frame, linearised with their stiffness.
  for (int j = 0; j < n; ++j) {
    const double s_end = double(j + 1) / n;
    for (std::size_t i = 0; i < w.slots.size(); ++i) {
      Tool* t = w.slots[i].tool.get();
      if (!t) continue;
      const Pose X_target = interpolate(t->target, targets[i], s_end);
      btRigidBody& body = *t->body;
      if (t->mode == ToolMode::kKinematic && t->grasped) {
        // Bullet derives the kinematic body's velocity from this transform change.
        body.setWorldTransform(toBt(X_target * t->geom.X_TB));
        continue;
      }
      if (t->carry_to) continue;  // placed after Bullet's step, below
      if (start[i].failed) continue;
      const Pose X_WB = fromBt(body.getCenterOfMassTransform());
      detail::ImplicitStepInput in = couplingInput(*t, X_WB, body.getLinearVelocity(), body.getAngularVelocity(),
                                                   X_target, start[i].v_target, start[i].w_target, dt,
                                                   w.def.gravity);
      if (!t->grasped) freeOfCoupling(in);
      for (std::size_t k = 0; k < t->pending.size(); ++k) {
        const ExternalLoad& load = t->pending[k];
        const Vec3 p_WQ = X_WB.apply(start[i].p_BQ[k]);
        in.loads.push_back({loadForceAt(load, p_WQ), p_WQ, load.torque_W, load.stiffness_W, load.damping_W});
      }
      const detail::ImplicitStepResult r = detail::implicitStep(in);
      if (!r.v_WCm.allFinite() || !r.w_W.allFinite()) {
        fail(i, "non-finite velocity from the coupling solve in substep " + std::to_string(j));
        continue;
      }
      // Bullet integrates v += F dt / m and w += I^-1 tau dt, then the
      // transform; handing it the forces that produce u' keeps Bullet the
      // integrator of record.
      const Vec3 force = in.mass * (r.v_WCm - in.v_WCm) / dt;
      const Vec3 torque = in.I_W * (r.w_W - in.w_W) / dt;
      body.applyCentralForce(toBt(force));
      body.applyTorque(toBt(torque));
    }
    // maxSubSteps = 0: exactly one Bullet step of dt, no interpolation.
    w.world.stepSimulation(dt, 0);
    // A carried tool's body is dynamic (released), so Bullet moved it under
    // gravity; it is put where it is carried, with the carrying velocity.
    for (std::size_t i = 0; i < w.slots.size(); ++i) {
      Tool* t = w.slots[i].tool.get();
      if (!t || !t->carry_to) continue;
      const Pose X_WT = interpolate(t->target, targets[i], s_end);
      const Pose X_WB = X_WT * t->geom.X_TB;
      restore(*t->body, toBt(X_WB), toBt(start[i].v_target + start[i].w_target.cross(X_WB.p_WT - X_WT.p_WT)),
              toBt(start[i].w_target));
    }
    for (std::size_t i = 0; i < w.slots.size(); ++i) {
      Tool* t = w.slots[i].tool.get();
      if (!t || !t->freeBody() || start[i].failed) continue;
      const btTransform& X = t->body->getCenterOfMassTransform();
      if (!isFinite(X.getOrigin()) || !isFinite(X.getBasis()[0]) || !isFinite(X.getBasis()[1]) ||
          !isFinite(X.getBasis()[2]) || !isFinite(t->body->getLinearVelocity()) ||
          !isFinite(t->body->getAngularVelocity())) {
        fail(i, "non-finite state after Bullet's integration in substep " + std::to_string(j));
      }
    }
  }

  // 4. End of step: poses, velocities, wrenches.
  for (std::size_t i = 0; i < w.slots.size(); ++i) {
    Tool* t = w.slots[i].tool.get();
    if (!t) continue;
    StepStart& s = start[i];
    btRigidBody& body = *t->body;
    if (s.failed) {
      restore(body, s.X_WB, s.v, s.w);
      Event e;
      e.time = t_end;
      e.kind = EventKind::kInstability;
      e.where = static_cast<int>(i);
      e.point_W = t->X_WT.p_WT;
      for (const ExternalLoad& load : t->pending) e.force_W += load.force_W;
      e.detail = std::string(toString(t->kind)) + " tool " + std::to_string(i) + ": " + s.failure +
                 "; rolled back to the start of the step";
      w.events.push_back(std::move(e));
    }
    Pose X_WB;
    if (!t->freeBody()) {
      t->X_WT = targets[i];  // exactly the target, not a Bullet round trip
      t->v_WT = s.v_target;
      t->w_W = s.w_target;
      X_WB = t->X_WT * t->geom.X_TB;
    } else {
      X_WB = fromBt(body.getCenterOfMassTransform());
      t->X_WT = X_WB * t->X_BT;
      t->w_W = fromBt(body.getAngularVelocity());
      t->v_WT = fromBt(body.getLinearVelocity()) + t->w_W.cross(t->X_WT.p_WT - X_WB.p_WT);
    }

    ToolWrenches& wr = t->wrenches;
    wr = ToolWrenches{};
    for (std::size_t k = 0; k < t->pending.size(); ++k) {
      const ExternalLoad& load = t->pending[k];
      const Vec3 p_WQ = X_WB.apply(s.p_BQ[k]);
      const Vec3 F = t->freeBody() && !s.failed ? loadForceAt(load, p_WQ) : load.force_W;
      wr.external_W.force_W += F;
      wr.external_W.torque_W += (p_WQ - t->X_WT.p_WT).cross(F) + load.torque_W;
    }
    if (!t->grasped) {
      // Nobody holds it: no coupling, nothing through the hand.
    } else if (t->mode == ToolMode::kDynamic) {
      const detail::ImplicitStepInput in =
          couplingInput(*t, X_WB, body.getLinearVelocity(), body.getAngularVelocity(), targets[i], s.v_target,
                        s.w_target, dt, w.def.gravity);
      couplingWrench(in, t->v_WT, t->w_W, wr.coupling_W.force_W, wr.coupling_W.torque_W);
      wr.device_W.force_W = -wr.coupling_W.force_W;
      wr.device_W.torque_W = -wr.coupling_W.torque_W;
    } else {
      wr.device_W = wr.external_W;
    }
    t->target = targets[i];
    t->X_WH = hands[i];
    t->pending.clear();
    t->carried = t->carry_to.has_value();
    t->carry_to.reset();
  }
  w.world.updateAabbs();
  w.time = t_end;
}

double ToolWorld::time() const { return impl_->time; }
const ToolWorldDef& ToolWorld::def() const { return impl_->def; }
const std::vector<Event>& ToolWorld::events() const { return impl_->events; }
ToolKind ToolWorld::kind(ToolId id) const { return impl_->get(id).kind; }
ToolMode ToolWorld::mode(ToolId id) const { return impl_->get(id).mode; }
Pose ToolWorld::pose(ToolId id) const { return impl_->get(id).X_WT; }
Pose ToolWorld::targetPose(ToolId id) const { return impl_->get(id).target; }
Vec3 ToolWorld::velocity_W(ToolId id) const { return impl_->get(id).v_WT; }
Vec3 ToolWorld::angularVelocity_W(ToolId id) const { return impl_->get(id).w_W; }
const ToolWrenches& ToolWorld::wrenches(ToolId id) const { return impl_->get(id).wrenches; }
MassProperties ToolWorld::massProperties(ToolId id) const { return impl_->get(id).geom.mass; }

ToolShapes ToolWorld::shapes(ToolId id) const {
  const Tool& t = impl_->get(id);
  ToolShapes s;
  for (const detail::BoxPart& b : t.geom.boxes) s.boxes.push_back({t.X_WT * b.X_TS, b.half_extents});
  for (const detail::CapsulePart& c : t.geom.capsules) {
    s.capsules.push_back({t.X_WT.apply(c.p_TA), t.X_WT.apply(c.p_TB), c.radius});
  }
  return s;
}

ScalpelView ToolWorld::scalpelView(ToolId id) const {
  const Tool& t = impl_->get(id);
  if (t.kind != ToolKind::kScalpel) throw std::invalid_argument("ToolWorld::scalpelView: tool is a needle");
  const ToolShapes s = shapes(id);
  ScalpelView v;
  v.blade = s.boxes[0];
  v.handle = s.boxes[1];
  v.edge.start = {t.X_WT_start.apply(t.geom.p_TEdgeA), t.X_WT_start.apply(t.geom.p_TEdgeB)};
  v.edge.end = {t.X_WT.apply(t.geom.p_TEdgeA), t.X_WT.apply(t.geom.p_TEdgeB)};
  v.edge.normal_W = t.X_WT.rotate(t.geom.boxes[0].X_TS.rotate(Vec3::UnitZ()));
  v.edge.p_WTip = t.X_WT.apply(t.geom.p_TTip);
  return v;
}

NeedleView ToolWorld::needleView(ToolId id) const {
  const Tool& t = impl_->get(id);
  if (t.kind != ToolKind::kNeedle) throw std::invalid_argument("ToolWorld::needleView: tool is a scalpel");
  NeedleView v;
  v.shaft = shapes(id).capsules;
  v.p_WTip = t.X_WT.apply(t.geom.p_TTip);
  v.p_WTail = t.X_WT.apply(t.geom.p_TTail);
  v.tip_direction_W = t.X_WT.rotate(t.geom.tip_direction_T);
  return v;
}

namespace {

// Collects the tools whose (padded) AABB the ray crosses and declines Bullet's
// own narrow phase, whose ray-convex cast stops at a fixed squared distance of
// 1e-4 m^2 and is unreliable at millimetre scale (bullet3 #34, #1947, #4464).
struct CullCallback : btCollisionWorld::RayResultCallback {
  mutable std::vector<int> candidates;
  bool needsCollision(btBroadphaseProxy* proxy) const override {
    candidates.push_back(static_cast<const btCollisionObject*>(proxy->m_clientObject)->getUserIndex());
    return false;
  }
  btScalar addSingleResult(btCollisionWorld::LocalRayResult&, bool) override { return 1.0; }
};

}  // namespace

std::optional<RayHit> ToolWorld::rayCast(const Vec3& p_WFrom, const Vec3& p_WTo) const {
  detail::requireFinite(p_WFrom, "ToolWorld::rayCast p_WFrom");
  detail::requireFinite(p_WTo, "ToolWorld::rayCast p_WTo");
  if (p_WFrom == p_WTo) return std::nullopt;
  CullCallback cull;
  impl_->world.rayTest(toBt(p_WFrom), toBt(p_WTo), cull);
  std::sort(cull.candidates.begin(), cull.candidates.end());
  cull.candidates.erase(std::unique(cull.candidates.begin(), cull.candidates.end()), cull.candidates.end());

  std::optional<RayHit> best;
  auto consider = [&](const std::optional<detail::RayEntry>& e, ToolId id, ToolPart part, int shape) {
    if (e && (!best || e->fraction < best->fraction)) {
      best = RayHit{id, part, shape, e->fraction, p_WFrom + e->fraction * (p_WTo - p_WFrom), e->normal_W};
    }
  };
  for (int index : cull.candidates) {
    const ToolId id{static_cast<std::uint32_t>(index), impl_->slots[index].generation};
    const Tool& t = impl_->get(id);
    const ToolShapes s = shapes(id);
    for (std::size_t k = 0; k < s.boxes.size(); ++k) {
      consider(detail::rayEntry(p_WFrom, p_WTo, s.boxes[k]), id, t.geom.boxes[k].part, static_cast<int>(k));
    }
    for (std::size_t k = 0; k < s.capsules.size(); ++k) {
      consider(detail::rayEntry(p_WFrom, p_WTo, s.capsules[k]), id, ToolPart::kNeedleShaft, static_cast<int>(k));
    }
  }
  return best;
}

namespace detail {

BulletBodySettings inspectBullet(const ToolWorld& world, ToolId id) {
  const ToolWorld::Impl& w = *world.impl_;
  const Tool& t = w.get(id);
  const btRigidBody& b = *t.body;
  BulletBodySettings s;
  s.kinematic = b.isKinematicObject();
  s.deactivation_disabled = b.getActivationState() == DISABLE_DEACTIVATION;
  s.inverse_mass = b.getInvMass();
  s.local_inertia = fromBt(b.getLocalInertia());
  s.compound_margin = t.compound->getMargin();
  for (int i = 0; i < t.compound->getNumChildShapes(); ++i) {
    const btCollisionShape* c = t.compound->getChildShape(i);
    s.child_margins.push_back(c->getMargin());
    if (const auto* box = dynamic_cast<const btBoxShape*>(c)) s.box_half_extents.push_back(fromBt(box->getHalfExtentsWithMargin()));
    if (const auto* cap = dynamic_cast<const btCapsuleShape*>(c)) s.capsule_radii.push_back(cap->getRadius());
  }
  s.ccd_motion_threshold = b.getCcdMotionThreshold();
  s.ccd_swept_sphere_radius = b.getCcdSweptSphereRadius();
  s.linear_sleeping_threshold = b.getLinearSleepingThreshold();
  s.angular_sleeping_threshold = b.getAngularSleepingThreshold();
  s.contact_processing_threshold = b.getContactProcessingThreshold();
  s.contact_breaking_threshold = t.compound->getContactBreakingThreshold(gContactBreakingThreshold);
  s.linear_damping = b.getLinearDamping();
  s.angular_damping = b.getAngularDamping();
  s.friction = b.getFriction();
  s.restitution = b.getRestitution();
  s.gyroscopic_implicit = (b.getFlags() & BT_ENABLE_GYROSCOPIC_FORCE_IMPLICIT_BODY) != 0;
  s.world_gravity_disabled = (b.getFlags() & BT_DISABLE_WORLD_GRAVITY) != 0;
  s.split_impulse_penetration_threshold = w.world.getSolverInfo().m_splitImpulsePenetrationThreshold;
  s.solver_iterations = w.world.getSolverInfo().m_numIterations;
  return s;
}

}  // namespace detail
}  // namespace sutura::tools
