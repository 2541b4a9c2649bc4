// ToolWorld: the scalpels and needles of a scene as rigid bodies in a Bullet
// dynamics world of their own (hidden here: no Bullet type in this header).
//
// What the engine calls each step, in order:
//   1. targets: setTrajectory / setDeviceInput once, or setTargetPose each step;
//   2. loads:   addLoad(tool, {force, point, [torque], [stiffness]}) with the
//               tissue's contact forces on the tool from the last step;
//   3. step():  advances time by ToolWorldDef::time_step;
//   4. reads:   pose, wrenches, shapes / scalpelView / needleView for collision,
//               events; rayCast at any time (trainers use it for picking).
//
// Units SI; every vector is in the world frame W. Torques are about the tool
// origin p_WT at the end of the step.
#pragma once

#include <sutura/collision/shapes.hpp>
#include <sutura/core/types.hpp>
#include <sutura/tools/needle.hpp>
#include <sutura/tools/scalpel.hpp>
#include <sutura/tools/trajectory.hpp>

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

namespace sutura::tools {

// Generational handle: a removed tool's id never aliases a later tool.
struct ToolId {
  std::uint32_t index = std::numeric_limits<std::uint32_t>::max();
  std::uint32_t generation = 0;
  friend bool operator==(const ToolId&, const ToolId&) = default;
};

enum class ToolKind : std::uint8_t { kScalpel, kNeedle };
enum class ToolMode : std::uint8_t {
  kKinematic,  // pose = target pose exactly, every step; tissue forces only reported
  kDynamic,    // mass and inertia pulled to the target by the virtual coupling
};
enum class ToolPart : std::uint8_t { kBlade, kHandle, kNeedleShaft };
const char* toString(ToolKind kind);
const char* toString(ToolMode mode);
const char* toString(ToolPart part);

struct ToolMotionDef {
  ToolMode mode = ToolMode::kKinematic;
  Pose X_WT;  // initial pose, also the target until a target source is set
};

struct ToolWorldDef {
  double time_step = 1.0e-3;  // s, one engine frame
  // Coupling substeps per frame: the coupling and Bullet are advanced `substeps`
  // times by time_step / substeps; loads stay those given for the frame
  // (linearised with their stiffness). The implicit coupling is stable with 1.
  int substeps = 1;
  Vec3 gravity = Vec3::Zero();  // m/s^2, acts on dynamic tools
  // Tools do not touch one another here: the engine's contacts are tool-tissue,
  // computed by collision/ and handed back as loads (see docs/tools.md).
};
void validate(const ToolWorldDef& def);

// A load on the tool for the coming step (the tissue's contact on it).
struct ExternalLoad {
  Vec3 force_W = Vec3::Zero();   // N, acting on the tool
  Vec3 p_WQ = Vec3::Zero();      // m, where it acts, at the start of the step
  Vec3 torque_W = Vec3::Zero();  // N m, free couple added to the moment of force_W
  // N/m, optional: the load's stiffness K, so that force = force_W - K (p_Q - p_WQ)
  // as Q moves with the tool during the step. With it a dynamic tool treats the
  // contact implicitly (stable for any contact stiffness); zero means the force
  // is held constant over the step (stable under the rule in docs/tools.md).
  Mat3 stiffness_W = Mat3::Zero();
  // N s/m, optional: the load's damping C, so that force = force_W - C (v_Q - v_Q0)
  // with v_Q0 the point's velocity at the start of the step (a velocity-dependent
  // load such as a needle's friction in its punctures). Symmetric positive
  // semi-definite; with it a free or dynamic tool treats the load implicitly.
  Mat3 damping_W = Mat3::Zero();
};

struct Wrench {
  Vec3 force_W = Vec3::Zero();   // N
  Vec3 torque_W = Vec3::Zero();  // N m, about the tool origin p_WT
};

struct ToolWrenches {
  // Resultant of the loads added for the step, as applied at its end (for a
  // dynamic tool: linearised with their stiffness).
  Wrench external_W;
  // What the virtual coupling applied to the tool in the step's last substep
  // (zero for a kinematic tool).
  Wrench coupling_W;
  // The tool's wrench, as felt through the hand or device: for a dynamic tool the
  // coupling's reaction, -coupling_W; for a kinematic one external_W (a rigid
  // grip passes the tissue force straight through). Equal at equilibrium.
  Wrench device_W;
};

// The blade as tissue sees it lives at the bottom of the ladder (collision/shapes.hpp),
// so the cutting code in tissue/ can take it without knowing any tool type.
using collision::BladeView;
using collision::EdgeSegment;
struct ScalpelView {
  collision::Box blade;
  collision::Box handle;
  BladeView edge;
};
struct NeedleView {
  std::vector<collision::Capsule> shaft;  // tail to tip
  Vec3 p_WTip = Vec3::Zero();
  Vec3 p_WTail = Vec3::Zero();             // thread attachment point
  Vec3 tip_direction_W = Vec3::UnitY();    // unit tangent at the tip, direction of travel
};
// Posed collision shapes of one tool, for collision/ (capsules for a needle,
// boxes for a scalpel: blade first, then handle).
struct ToolShapes {
  std::vector<collision::Box> boxes;
  std::vector<collision::Capsule> capsules;
};

struct MassProperties {
  double mass = 0.0;                  // kg
  Vec3 p_TCm = Vec3::Zero();          // centre of mass in T
  Mat3 I_TCm_T = Mat3::Zero();        // kg m^2, about the centre of mass, T axes
};

struct RayHit {
  ToolId tool;
  ToolPart part = ToolPart::kBlade;
  int shape = 0;           // index into that tool's ToolShapes boxes / capsules
  double fraction = 0.0;   // along [p_WFrom, p_WTo]
  Vec3 p_W = Vec3::Zero();
  Vec3 normal_W = Vec3::Zero();  // outward surface normal
};

// Supplies a target pose for time t (s, the end of the step being taken).
using DeviceInput = std::function<Pose(double t)>;

class ToolWorld;
namespace detail {
struct BulletBodySettings;
BulletBodySettings inspectBullet(const ToolWorld& world, ToolId id);
}  // namespace detail

class ToolWorld {
 public:
  // @throws InputError naming the ToolWorldDef field.
  explicit ToolWorld(const ToolWorldDef& def = {});
  ~ToolWorld();
  ToolWorld(ToolWorld&&) noexcept;
  ToolWorld& operator=(ToolWorld&&) noexcept;
  ToolWorld(const ToolWorld&) = delete;
  ToolWorld& operator=(const ToolWorld&) = delete;

  // @throws InputError naming the def field or "ToolMotionDef::X_WT".
  ToolId addScalpel(const ScalpelDef& def, const ToolMotionDef& motion = {});
  ToolId addNeedle(const NeedleDef& def, const ToolMotionDef& motion = {});
  // @throws std::out_of_range for an unknown or stale id (also every call below).
  void removeTool(ToolId id);
  bool contains(ToolId id) const;
  std::vector<ToolId> tools() const;

  // Target sources; setting one replaces the previous one.
  void setTrajectory(ToolId id, Trajectory trajectory);
  // Called once per step with the time at the end of that step.
  void setDeviceInput(ToolId id, DeviceInput input);
  // Held until replaced. @throws InputError for a non-finite or non-unit pose.
  void setTargetPose(ToolId id, const Pose& X_WT);

  // Accumulates a load for the next step only. @throws InputError if non-finite.
  void addLoad(ToolId id, const ExternalLoad& load);
  // Grasp and release (the hand or needle driver holding the tool). A tool starts
  // grasped: its target source is the hand, and the tool's target is the hand's pose
  // times the grip offset X_HT (identity until a regrasp). Released, the tool is a
  // free rigid body (a kinematic tool becomes one too): it moves under gravity and
  // its loads only, its coupling and device wrench are zero, and the hand's target
  // source keeps running without it. grasp() re-takes it where it is now: the grip
  // offset becomes X_HT = X_WH^-1 X_WT with X_WH the hand's pose at the last step, so
  // the pose does not jump and the tool then follows the hand rigidly from there.
  // Each change is an event (kToolReleased / kToolGrasped) in the next step's
  // events(); a call that changes nothing (release when released) is a no-op.
  void release(ToolId id);
  void grasp(ToolId id);
  bool grasped(ToolId id) const;
  Pose gripOffset(ToolId id) const;  // X_HT
  // A released tool held by something outside the tool world (a needle left in
  // tissue, held by its punctures: docs/tools.md, "A needle left in tissue"): the
  // next step moves it to X_WT at constant velocity, placed as a grasped kinematic
  // tool is, instead of integrating it under gravity and its loads (which then
  // enter its wrenches as given). For the next step only: the caller says where
  // each step; a step without a call integrates it freely again.
  // @throws InputError if the tool is grasped, or for a non-finite or non-unit pose.
  void carry(ToolId id, const Pose& X_WT);
  bool carried(ToolId id) const;  // whether the last step carried it

  // Advances all tools by time_step. Targets from every source are fetched and
  // checked first; a non-finite target throws InputError and changes nothing.
  // A tool whose state turns non-finite is rolled back to the start of the step
  // and a kInstability event is recorded.
  void step();

  double time() const;  // s
  const ToolWorldDef& def() const;
  const std::vector<Event>& events() const;  // from the last step

  ToolKind kind(ToolId id) const;
  ToolMode mode(ToolId id) const;
  Pose pose(ToolId id) const;        // X_WT now
  Pose targetPose(ToolId id) const;  // the target the last step went to
  Vec3 velocity_W(ToolId id) const;         // m/s of the origin of T
  Vec3 angularVelocity_W(ToolId id) const;  // rad/s
  const ToolWrenches& wrenches(ToolId id) const;
  MassProperties massProperties(ToolId id) const;

  ToolShapes shapes(ToolId id) const;
  // @throws std::invalid_argument if the tool is not of that kind.
  ScalpelView scalpelView(ToolId id) const;
  NeedleView needleView(ToolId id) const;

  // Closest entry of the segment p_WFrom -> p_WTo into any tool shape; a ray that
  // starts inside a shape does not hit that shape. Bullet's broad phase culls,
  // the hit itself is computed exactly (see docs/tools.md for why).
  std::optional<RayHit> rayCast(const Vec3& p_WFrom, const Vec3& p_WTo) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  friend detail::BulletBodySettings detail::inspectBullet(const ToolWorld&, ToolId);
};

}  // namespace sutura::tools
