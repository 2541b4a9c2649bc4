// The suture thread: a chain of rigid links (paper section V.A) with constraint nodes
// at the needle's tail and at every puncture, follow-the-leader placement, tension by
// force balance (Algorithm 1), frictional sliding through punctures and a tail knot.
//
// Model (constant) and state (changing) are separate: step(model, state, input, events).
// Conventions: SI units, world frame W. Arc length s runs along the thread from the
// needle end (node 0, s = 0) to the knot end (node N, s = L). Node i sits at s = i * l.
// A puncture is a hole in the tissue at point p_W through which the thread passes at
// arc length s, which moves continuously as the thread slides. The link containing s
// (link j = floor(s / l)) passes through the hole and may bend there, as a thread does
// in a hole: |x_j - p| = s - j l and |x_(j+1) - p| = (j + 1) l - s exactly. Every other
// link is straight with length l. Punctures are kept in order of increasing s: the
// newest (nearest the needle) first, the knot-side one last.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/suture/suture_def.hpp>
#include <sutura/suture/tension.hpp>
#include <sutura/suture/thread_contact.hpp>

#include <vector>

namespace sutura::suture {

struct SutureModel {
  int link_count = 0;
  double link_length = 0.0;    // m
  double total_length = 0.0;   // m
  double thread_radius = 0.0;  // m
  double knot_size = 0.0;      // m
  // Arc length at which a hole meets the knot: the thread ends at L and half the knot's
  // diameter of thread is inside it, so the hole's s can never exceed this.
  double knot_seat_arc = 0.0;         // m
  double sliding_threshold = 0.0;     // N
  double tension_rate = 0.0;          // N/s
  double tail_relax_time = 0.0;       // s
  double max_sliding_speed = 0.0;     // m/s
  Vec3 gravity = Vec3::Zero();        // m/s^2
  // Thread between two punctures never gets shorter than this (3 links), so every span
  // has at least two links and can hang; addPuncture rejects holes closer than this.
  double min_puncture_spacing = 0.0;  // m
  // Thread-tissue contact response (thread_contact.hpp), used when the input has a
  // detector; the defaults, validated by makeModel.
  ThreadContactResponseDef contact;
  int nodeCount() const { return link_count + 1; }
};

// @throws InputError (via validate) naming the bad SutureDef member.
SutureModel makeModel(const SutureDef& def);

struct Puncture {
  int id = -1;
  double s = 0.0;               // m, arc length at which the thread crosses the hole
  Vec3 point_W = Vec3::Zero();  // m, the hole (from the tissue attachment, each step)
  bool at_friction_limit = false;  // last solve: the grip reached the sliding threshold
  bool sliding = false;            // the thread moved through this hole in the last step
  Vec3 catenary_W = Vec3::Zero();  // warm start of the hanging span on this hole's needle side
};

struct SutureState {
  Points3 x_W;                      // 3 x (N + 1) node positions, m
  std::vector<Puncture> punctures;  // ascending s
  double pull = 0.0;                // N, the user's pull on the needle span
  bool knot_seated = false;
  double time = 0.0;                // s
  // How far (m) the needle point given this step lies beyond the thread's reach; the
  // thread holds the needle node back by this much and the pull grows meanwhile.
  double needle_overreach = 0.0;
  // Worst miss (m) of a hole by the thread this step. Non-zero only when the holes given
  // are farther apart than the thread between them (the engine's distance bound should
  // prevent it); counted in warning_count, never hidden.
  double max_constraint_error = 0.0;
  // Constraint misses, non-converged span shapes and thread-tissue contact steps that
  // are unresolved or have a taut span through tissue; cumulative.
  int warning_count = 0;
  // Thread-tissue contact (with a detector in the input): this step's report, and the
  // steps so far in which a taut span crossed tissue away from the punctures (a wrap
  // point would be needed: not supported) or penetration was left beyond tolerance.
  ThreadContactReport contact;
  int taut_contact_steps = 0;
  int unresolved_contact_steps = 0;
  int next_puncture_id = 0;
  TensionSolution tension;  // last step's Algorithm 1 result (spans and nodes as in tension.hpp)
  // Scratch, kept here only to avoid per-step allocation; not part of the physics.
  TensionProblem problem;
  TensionWorkspace workspace;
  std::vector<int> hole_link;        // per puncture: j = floor(s / l), the link through the hole
  std::vector<Vec3> hole_tangent_W;  // per puncture: unit tangent of the thread in the hole, toward the tail
  Points3 x_backup_W;
  std::vector<int> link_before;
  std::vector<double> slack, supply;
  std::vector<char> was_sliding;
  std::vector<FreeRun> free_runs;
  std::vector<collision::ThreadContact> contacts;  // the last detection
};

// A straight thread starting at the needle point and running along `direction_W`.
SutureState makeState(const SutureModel& model, const Vec3& p_needle_W, const Vec3& direction_W);

// Registers a hole the thread now passes through at arc length s (normally just after
// the needle's tail went through, so s is small). Returns its id (stable).
// @throws InputError if s is outside [0, knot_seat_arc), within min_puncture_spacing of
//         another puncture, or the point is not finite.
int addPuncture(const SutureModel& model, SutureState& state, const Vec3& point_W, double s);

struct SutureInput {
  double dt = 1e-3;                    // s
  Vec3 needle_point_W = Vec3::Zero();  // m, where the needle's tail (thread end) is asked to be
  // One per state.punctures entry, same order; empty leaves the holes where they are.
  std::vector<Vec3> puncture_points_W;
  // Optional known forces on the thread at each hole (N), e.g. from the engine; empty = 0.
  std::vector<Vec3> puncture_forces_W;
  Vec3 needle_force_W = Vec3::Zero();  // N, optional known force on the thread at the needle
  // False when nobody holds the needle (the hand let go of it): there is no user's
  // pull, so the needle span carries no tension and the thread slides nowhere; a
  // needle point beyond the thread's reach is still held back (needle_overreach
  // says how far: the caller brings the needle back, as the taut thread would).
  bool needle_held = true;
  // Optional thread-tissue contact: called after placement with the placed nodes (and
  // again after each response pass). Empty: the thread crosses tissue freely, and the
  // step is bit for bit what it was without contact.
  ThreadContactDetector detect_contacts;
};

// One step, as named stages: holes <- input; sliding (on the last step's friction
// state); pull; placement (FTL, straight taut spans, hanging slack spans); thread-
// tissue contact (with a detector: the free nodes of slack spans and of the tail pushed
// out of the tissue, lengths restored exactly); tension (Algorithm 1); events. Appends kSliding, kConstraintHandover, kKnotSeated and, if the
// state ever became non-finite (it is then rolled back), kInstability.
// @throws InputError for a non-positive dt, non-finite points, or wrong array sizes.
void step(const SutureModel& model, SutureState& state, const SutureInput& input, std::vector<Event>& events);

// Force feedback (N) on the needle from the thread: the first span's tension along its
// direction, toward the first puncture. The caller adds the needle's own contact force.
Vec3 feedbackForce(const SutureState& state);

struct RenderData {
  Points3 polyline_W;                   // nodes and holes in order of arc length, m
  std::vector<double> segment_tension;  // per polyline segment, N
};
void renderData(const SutureModel& model, const SutureState& state, RenderData& out);

}  // namespace sutura::suture
