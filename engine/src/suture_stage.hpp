// Private to the engine: the suture stage (piercing, shaft friction, the thread)
// wired into World::step. Built only when the scene has a "piercing" or "suture"
// block. Order within a step (docs/suture.md, "Engine coupling"):
//   prepare(): after collision. Needle centre lines at the end of the tools step;
//              the needle's contacts at the punctures it holds are dropped.
//   load():    after the contact response, before the solve. Shaft friction and
//              transverse holds; the thread steps with the needle's tail and the
//              holes at the tissue's start-of-step positions, and its loads go into
//              f_ext at the punctures' barycentric points, so the implicit solve
//              moves the puncture nodes under them (the thread is massless). Within
//              the thread's step, after placement, thread-tissue detection runs
//              against the same start-of-step tissue (collision::ThreadCollision over
//              the collision world's patches; links within hole_radius of any
//              puncture left out) and the thread's free nodes are kept out of the
//              wall; the detection is timed into Profile stage "thread_collision"
//              (which is also inside "suture": world.cpp times load() as a whole).
//   takeFriction(): right after the solve. The shaft friction's springs (implicit
//              contact mode: saturating springs appended after the holds, so the
//              solve takes the friction at the step's end) are read at the new
//              positions and taken back out before the contact readout.
//   finish():  after the solve. Piercing checks on the new positions; punctures the
//              tail passed are handed to the thread; readouts and next step's tool loads.
#pragma once

#include <sutura/collision/thread_contact.hpp>
#include <sutura/engine/world.hpp>
#include <sutura/suture/thread.hpp>
#include <sutura/tissue/piercing.hpp>

#include <optional>
#include <vector>

namespace sutura {

class SutureStage {
 public:
  static bool wanted(const SceneDef& scene) { return scene.piercing.has_value() || scene.suture.has_value(); }
  // @pre the world's tools are built; the scene was validated (it has a needle).
  explicit SutureStage(World::Impl& w);

  // In the tools stage, before the tools step: a needle the hand has let go of
  // with its shaft in punctures is carried by them (tissue::carriedMotion) to
  // where they are now, stuck at the shaft points where it met each hole.
  void carryReleasedNeedles(World::Impl& w);
  void prepare(World::Impl& w);
  void load(World::Impl& w, double dt);
  void takeFriction(World::Impl& w, bool stable);
  void finish(World::Impl& w);

  SutureReadout readout() const;
  // This step's thread-tissue detection time (s), spent inside load(): the
  // engine books it to the collision stage.
  double threadDetectionSeconds() const { return thread_detect_s_; }
  SutureStage(SutureStage&&) = delete;  // the thread's detector holds `this`

 private:
  void refreshNeedles(World::Impl& w);
  void handOver(World::Impl& w);

  tissue::PiercingDef def_;
  tissue::PiercingState piercing_;
  std::vector<int> needle_slot_;               // per needle: index into World::Impl::tool_slots
  std::vector<std::vector<Vec3>> shaft_W_;     // per needle: centre line, tail to tip
  std::vector<tissue::ShaftView> views_;
  std::vector<tissue::ContactSpring> holds_, friction_;  // this step's, storage kept
  std::vector<int> hold_feature_;
  void addSpanTurning(World::Impl& w);
  // m: a span shorter than this turns as stiffly as one this long (T / L bounded
  // while the needle's tail is still at the hole it just left).
  static constexpr double kMinTurningLength = 0.1e-3;
  // Where friction_ starts in World::Impl::contact_springs; the spans' turning
  // springs (addSpanTurning) follow it, and both go after the solve.
  std::size_t friction_first_ = 0;
  double friction_dt_ = 0.0;                   // the step friction_ was made for, s
  struct StuckPoint {
    int puncture = -1;
    Vec3 p_TQ = Vec3::Zero();  // the shaft point stuck in it, tool frame
  };
  std::vector<std::vector<StuckPoint>> stuck_;  // per needle, while released in tissue
  std::vector<Vec3> carried_points_W_, carried_holes_W_;  // carryReleasedNeedles' pairs, storage kept

  // The thread, on needle 0's tail.
  std::optional<suture::SutureModel> thread_model_;
  suture::SutureState thread_;
  suture::SutureInput input_;
  std::vector<int> tissue_of_thread_;  // thread puncture id -> tissue puncture id
  std::vector<int> pending_;           // tissue punctures released by the tail, not yet threaded

  // Thread-tissue detection (the detector the thread's step calls).
  void detectThreadContacts(World::Impl& w, const Points3& x_W, std::vector<collision::ThreadContact>& out);
  collision::ThreadCollision thread_collision_;
  collision::ThreadContactOutput thread_out_;
  std::vector<std::uint8_t> thread_mask_;  // per link: within hole_radius of a puncture
  std::vector<Vec3> hole_points_W_;        // every tissue puncture, start of step
  double thread_detect_s_ = 0.0;           // this step's detection time
  bool tissue_queried_ = false;            // this step's tissue already given to the detector
  // The last detection this step: the thread it saw and what it found, so a
  // re-detection (the response's passes) queries only the links that moved.
  Points3 detected_x_W_;
  std::vector<collision::ThreadContact> detected_;
  std::vector<std::uint8_t> query_mask_;

  SutureReadout out_;
  std::vector<Event> scratch_events_;
};

}  // namespace sutura
