#include "suture_stage.hpp"

#include "world_impl.hpp"

#include <algorithm>
#include <string>

namespace sutura {

SutureStage::SutureStage(World::Impl& w) : def_(w.scene.piercing.value_or(tissue::PiercingDef{})) {
  for (std::size_t i = 0; i < w.tool_slots.size(); ++i)
    if (w.tool_world->kind(w.tool_slots[i].id) == tools::ToolKind::kNeedle) needle_slot_.push_back(static_cast<int>(i));
  piercing_ = tissue::makePiercingState(static_cast<int>(needle_slot_.size()));
  shaft_W_.resize(needle_slot_.size());
  views_.resize(needle_slot_.size());
  stuck_.resize(needle_slot_.size());
  refreshNeedles(w);
  if (w.scene.suture) {
    thread_model_ = suture::makeModel(*w.scene.suture);
    const std::vector<Vec3>& s = shaft_W_[0];
    // The thread leaves the swage backwards, along the needle's tail tangent.
    thread_ = suture::makeState(*thread_model_, s.front(), s[0] - s[1]);
    // World::Impl and this stage live at fixed addresses for the world's lifetime.
    if (w.collision_world && w.scene.suture->tissue_contact)
      input_.detect_contacts = [this, &w](const Points3& x_W, std::vector<collision::ThreadContact>& out) {
        detectThreadContacts(w, x_W, out);
      };
  }
  out_.active = true;
}

void SutureStage::refreshNeedles(World::Impl& w) {
  for (std::size_t k = 0; k < needle_slot_.size(); ++k) {
    const World::Impl::ToolSlot& slot = w.tool_slots[needle_slot_[k]];
    const tools::NeedleView nv = w.tool_world->needleView(slot.id);
    std::vector<Vec3>& pts = shaft_W_[k];
    pts.clear();
    pts.push_back(nv.shaft.front().p_WA);
    for (const collision::Capsule& c : nv.shaft) pts.push_back(c.p_WB);
    tissue::ShaftView& v = views_[k];
    v.tool_feature = needle_slot_[k];  // the engine gives each tool one contact feature: its slot index
    v.points_W = pts;
    v.p_WO = w.tool_world->pose(slot.id).p_WT;
    v.v_W = w.tool_world->velocity_W(slot.id);
    v.omega_W = w.tool_world->angularVelocity_W(slot.id);
  }
}

void SutureStage::carryReleasedNeedles(World::Impl& w) {
  out_.needle_carried = false;
  out_.carried_residual = 0.0;
  for (std::size_t k = 0; k < needle_slot_.size(); ++k) {
    const tools::ToolId id = w.tool_slots[needle_slot_[k]].id;
    std::vector<StuckPoint>& stuck = stuck_[k];
    std::vector<Vec3>& points = carried_points_W_;
    std::vector<Vec3>& holes = carried_holes_W_;
    points.clear();
    holes.clear();
    const Pose X_WT = w.tool_world->pose(id);
    if (!w.tool_world->grasped(id)) {
      for (const tissue::TissuePuncture& p : piercing_.punctures) {
        if (p.needle != static_cast<int>(k)) continue;
        const Vec3 h = tissue::puncturePoint(p, w.state.x);
        auto found = std::find_if(stuck.begin(), stuck.end(), [&](const StuckPoint& s) { return s.puncture == p.id; });
        // A hole met for the first time since the release sticks where the shaft passes it now.
        if (found == stuck.end())
          found = stuck.insert(stuck.end(), {p.id, X_WT.inverse().apply(tissue::closestShaftPoint(shaft_W_[k], h).point_W)});
        points.push_back(X_WT.apply(found->p_TQ));
        holes.push_back(h);
      }
    }
    views_[k].stuck = !holes.empty();
    if (holes.empty()) {
      stuck.clear();
      // Out of the tissue and let go of, on a thread already through a hole: the
      // thread (inextensible) holds its tail within reach of that hole. The last
      // thread step said how far beyond it the tail went; it is brought back along
      // the span, and falls freely from there.
      if (k == 0 && thread_model_ && !w.tool_world->grasped(id) && !thread_.punctures.empty() &&
          thread_.needle_overreach > 0.0) {
        const Vec3 tail = shaft_W_[0].front();
        const Vec3 hole = thread_.punctures.front().point_W;
        Pose next = X_WT;
        next.p_WT += thread_.needle_overreach * (hole - tail).normalized();
        w.tool_world->carry(id, next);
        out_.needle_carried = true;
      }
      continue;
    }
    const tissue::CarriedMotion m = tissue::carriedMotion(points, holes);
    const double angle = m.rotation_W.norm();
    const Eigen::Quaterniond R = angle > 0.0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, m.rotation_W / angle))
                                             : Eigen::Quaterniond::Identity();
    Pose next;
    next.p_WT = m.centre_W + R * (X_WT.p_WT - m.centre_W) + m.translation_W;
    next.R_WT = (R * X_WT.R_WT).normalized();
    w.tool_world->carry(id, next);
    if (k == 0) {
      out_.needle_carried = true;
      out_.carried_residual = m.residual;
    }
  }
}

void SutureStage::detectThreadContacts(World::Impl& w, const Points3& x_W, std::vector<collision::ThreadContact>& out) {
  // A link through a hole, or within hole_radius of one, lies in the wall by design
  // (the hole link bends there; the needle's contacts are dropped within the same radius).
  const int links = static_cast<int>(x_W.cols()) - 1;
  thread_mask_.assign(links, 0);
  const double reach2 = def_.hole_radius * def_.hole_radius;
  for (int k = 0; k < links; ++k) {
    const Vec3 a = x_W.col(k), d = Vec3(x_W.col(k + 1)) - a;
    const double dd = d.squaredNorm();
    for (const Vec3& q : hole_points_W_) {
      const double t = dd > 0.0 ? std::clamp((q - a).dot(d) / dd, 0.0, 1.0) : 0.0;
      if ((a + t * d - q).squaredNorm() <= reach2) {
        thread_mask_[k] = 1;
        break;
      }
    }
  }
  // Within a step only the thread moves between detections (the response's
  // passes move a few free runs): a re-detection queries the links that moved
  // and keeps the rest of the last one's contacts, which a full query would
  // find again (same tissue, same links). It was 0.8 of a query a step on
  // suture_lr.json, most of it the taut span's counted crossings.
  const bool again = tissue_queried_ && detected_x_W_.cols() == x_W.cols();
  query_mask_ = thread_mask_;
  if (again) {
    for (int k = 0; k < links; ++k)
      if (x_W.col(k) == detected_x_W_.col(k) && x_W.col(k + 1) == detected_x_W_.col(k + 1)) query_mask_[k] = 1;
  }
  thread_collision_.query(*w.collision_world, w.state.x, w.mesh.triangles,
                          {x_W, thread_model_->thread_radius, query_mask_}, thread_out_, tissue_queried_);
  tissue_queried_ = true;
  thread_detect_s_ += thread_out_.profile.seconds;
  if (again) {
    for (const collision::ThreadContact& c : detected_)
      if (query_mask_[c.link] && !thread_mask_[c.link]) thread_out_.contacts.push_back(c);
    std::sort(thread_out_.contacts.begin(), thread_out_.contacts.end(),
              [](const collision::ThreadContact& a, const collision::ThreadContact& b) {
                return a.link != b.link ? a.link < b.link : a.triangle < b.triangle;
              });
  }
  detected_x_W_ = x_W;
  detected_ = thread_out_.contacts;
  out.swap(thread_out_.contacts);  // buffers trade places: no allocation once both have grown
}

void SutureStage::prepare(World::Impl& w) {
  refreshNeedles(w);
  tissue::dropContactsAtPunctures(def_, piercing_, w.state.x, views_, w.collision_out.contacts);
}

void SutureStage::load(World::Impl& w, double dt) {
  // Holds and friction are springs inside the implicit solve; the lagged mode has
  // no springs (no holds, and explicit friction).
  holds_.clear();
  hold_feature_.clear();
  friction_.clear();
  const bool implicit = w.implicitContact();
  tissue::applyShaftForces(def_, piercing_, w.state.x, w.state.v, views_, dt, w.state.f_ext, holds_, hold_feature_,
                           implicit ? &friction_ : nullptr);
  if (implicit) {
    w.contact_springs.insert(w.contact_springs.end(), holds_.begin(), holds_.end());
    w.spring_feature.insert(w.spring_feature.end(), hold_feature_.begin(), hold_feature_.end());
    friction_first_ = w.contact_springs.size();
    friction_dt_ = dt;
    w.contact_springs.insert(w.contact_springs.end(), friction_.begin(), friction_.end());
  }

  out_.thread_on_tissue_W.setZero();
  out_.thread_on_needle_W.setZero();
  if (thread_model_) {
    input_.dt = dt;
    input_.needle_point_W = shaft_W_[0].front();
    input_.needle_held = w.tool_world->grasped(w.tool_slots[needle_slot_[0]].id);
    input_.puncture_points_W.clear();
    for (const suture::Puncture& p : thread_.punctures)
      input_.puncture_points_W.push_back(tissue::puncturePoint(piercing_.punctures[tissue_of_thread_[p.id]], w.state.x));
    hole_points_W_.clear();
    for (const tissue::TissuePuncture& p : piercing_.punctures) hole_points_W_.push_back(tissue::puncturePoint(p, w.state.x));
    thread_detect_s_ = 0.0;
    tissue_queried_ = false;
    suture::step(*thread_model_, thread_, input_, w.events);
    const suture::TensionSolution& t = thread_.tension;
    for (std::size_t c = 0; c < thread_.punctures.size(); ++c) {
      const tissue::TissuePuncture& hole = piercing_.punctures[tissue_of_thread_[thread_.punctures[c].id]];
      const Vec3& load = t.load_W[c + 1];
      for (int k = 0; k < 3; ++k) w.state.f_ext.col(hole.nodes[k]) += hole.weights[k] * load;
      out_.thread_on_tissue_W += load;
    }
    if (implicit) addSpanTurning(w);
    out_.thread_on_needle_W = suture::feedbackForce(thread_);
  }
  if (w.localized) w.localized->externalForces() = w.state.f_ext;
}

void SutureStage::addSpanTurning(World::Impl& w) {
  // The first span pulls its hole with T toward the needle's tail, along the chord
  // taken with the hole where it starts the step (the tail is already where it
  // ends it). Moved across the chord by dx within the step, the hole sees that pull
  // turn by dx / L: a lateral stiffness T / L (the string's geometric stiffness)
  // that the lagged direction leaves out of the solve. Just after the tail leaves
  // a hole, L is a fraction of a millimetre and T / L passes 1 kN/m: an open rim's
  // light nodes swung across the chord with period 2 (1.2 mm a step on the
  // transected stitch). Two springs across the chord, anchored where the hole is
  // now, put that stiffness in the solve: no force at the step's start, only the
  // turn of the pull within it. The spans between holes are left lagged: they are
  // millimetres long (T / L tens of N/m), and a one-sided spring on each of their
  // holes would resist the two holes moving together, which the exact two-hole
  // turn does not (it takes six nodes, past a ContactSpring's four).
  const suture::TensionSolution& t = thread_.tension;
  if (thread_.punctures.empty() || t.tension.empty() || !(t.tension[0] > 0.0)) return;
  const Vec3 hole_W = input_.puncture_points_W[0];
  const Vec3 chord = hole_W - input_.needle_point_W;
  if (!(chord.norm() > 0.0)) return;  // no direction to turn
  const double length = std::max(chord.norm(), kMinTurningLength);
  const Vec3 e = chord / chord.norm();
  const Vec3 u = e.unitOrthogonal(), v = e.cross(u);
  const tissue::TissuePuncture& hole = piercing_.punctures[tissue_of_thread_[thread_.punctures[0].id]];
  for (const Vec3& n : {u, v}) {
    tissue::ContactSpring spring;
    spring.nodes = {hole.nodes[0], hole.nodes[1], hole.nodes[2], -1};
    spring.weights = {hole.weights[0], hole.weights[1], hole.weights[2], 0.0};
    spring.normal_W = n;
    spring.offset = -n.dot(hole_W);  // gap n . (p(x) - p now)
    spring.stiffness = t.tension[0] / length;
    w.contact_springs.push_back(spring);
  }
}

void SutureStage::handOver(World::Impl& w) {
  const suture::SutureModel& m = *thread_model_;
  for (auto it = pending_.begin(); it != pending_.end();) {
    const int id = *it;
    const Vec3 q = tissue::puncturePoint(piercing_.punctures[id], w.state.x);
    // The new hole is the nearest to the needle. The thread behind it is taut up to the
    // previous hole, so its arc is that hole's minus the chord; with no hole yet, it is
    // the distance from the thread's needle node. Until the thread has been drawn far
    // enough to reach the hole (s < 0) the handover waits.
    double s = 0.0;
    if (thread_.punctures.empty()) s = (q - thread_.x_W.col(0)).norm();
    else s = thread_.punctures.front().s - (q - thread_.punctures.front().point_W).norm();
    if (s < 0.0) break;
    int thread_id = -1;
    try {
      thread_id = suture::addPuncture(m, thread_, q, s);
    } catch (const InputError& error) {
      // Holes closer together than the thread's minimum spacing cannot both carry it:
      // this one stays a bare hole in the tissue, and the event says why.
      Event e;
      e.time = w.state.time;
      e.kind = EventKind::kExit;
      e.where = id;
      e.point_W = q;
      e.detail = std::string("puncture not threaded: ") + error.what();
      w.events.push_back(std::move(e));
      it = pending_.erase(it);
      continue;
    }
    if (static_cast<int>(tissue_of_thread_.size()) <= thread_id) tissue_of_thread_.resize(thread_id + 1, -1);
    tissue_of_thread_[thread_id] = id;
    Event e;
    e.time = w.state.time;
    e.kind = EventKind::kConstraintHandover;
    e.where = id;
    e.point_W = q;
    e.detail = "puncture " + std::to_string(id) + " handed from the needle to the thread at s = " +
               std::to_string(s * 1e3) + " mm";
    w.events.push_back(std::move(e));
    it = pending_.erase(it);
  }
}

void SutureStage::takeFriction(World::Impl& w, bool stable) {
  if (!w.implicitContact()) return;
  if (stable) tissue::readShaftFriction(piercing_, friction_, w.state.x, friction_dt_);
  w.contact_springs.resize(friction_first_);
}

void SutureStage::finish(World::Impl& w) {
  tissue::updatePiercing(def_, w.model, w.mesh.triangles, piercing_, w.state.x, w.state.v, w.collision_out.contacts,
                         views_, w.state.time, w.events);
  if (thread_model_) {
    pending_.insert(pending_.end(), piercing_.released_this_step.begin(), piercing_.released_this_step.end());
    handOver(w);
  }

  // Feedback on needle 0, and the friction and thread pull as the tools' next loads
  // (a dynamic needle feels them through its coupling; ContactForce holds the force on
  // the tissue, the tool receives its negative).
  Vec3 contacts_on_needle = Vec3::Zero();
  for (std::size_t k = 0; k < needle_slot_.size(); ++k) {
    World::Impl::ToolSlot& slot = w.tool_slots[needle_slot_[k]];
    if (k == 0)
      for (const tissue::ContactForce& c : slot.loads) contacts_on_needle -= c.force_W;
    // The holes' friction, each where it acts on the shaft and with its damping, so a
    // released or dynamic needle takes it implicitly (its 20 N s/m slope at rest on
    // 17 mg is far past an explicit step's limit).
    for (const tissue::PiercingState::ShaftFriction& fr : piercing_.friction_loads) {
      if (fr.needle != static_cast<int>(k)) continue;
      tissue::ContactForce friction;
      friction.tool_feature = needle_slot_[k];
      friction.force_W = -fr.on_needle_W;
      friction.point_W = fr.point_W;
      friction.damping_W = fr.damping_W;
      slot.loads.push_back(friction);
    }
    if (k == 0 && thread_model_ && out_.thread_on_needle_W.squaredNorm() > 0.0) {
      tissue::ContactForce pull;
      pull.tool_feature = needle_slot_[0];
      pull.force_W = -out_.thread_on_needle_W;
      pull.point_W = shaft_W_[0].front();
      slot.loads.push_back(pull);
    }
  }
  out_.friction_on_needle_W = piercing_.friction_on_needle_W.empty() ? Vec3::Zero() : piercing_.friction_on_needle_W[0];
  out_.feedback_W = contacts_on_needle + out_.friction_on_needle_W + out_.thread_on_needle_W;
  out_.tip_tension = piercing_.tip_tension.empty() ? 0.0 : piercing_.tip_tension[0];
  out_.tissue_punctures = static_cast<int>(piercing_.punctures.size());
  out_.needle_punctures = 0;
  for (const tissue::TissuePuncture& p : piercing_.punctures) out_.needle_punctures += p.needle >= 0;
  if (thread_model_) {
    out_.thread_arcs.clear();
    for (const suture::Puncture& p : thread_.punctures) out_.thread_arcs.push_back(p.s);
    out_.tensions = thread_.tension.tension;
    out_.knot_seat_arc = thread_model_->knot_seat_arc;
    out_.knot_seated = thread_.knot_seated;
    out_.tension_residual = thread_.tension.residual;
    out_.thread_contacts = thread_.contact.contacts;
    out_.thread_taut_contacts = thread_.contact.taut_contacts;
    out_.thread_max_penetration = thread_.contact.max_penetration;
    out_.thread_taut_contact_steps = thread_.taut_contact_steps;
    out_.thread_unresolved_contact_steps = thread_.unresolved_contact_steps;
  }
}

SutureReadout SutureStage::readout() const {
  SutureReadout r = out_;
  if (thread_model_) {
    suture::RenderData render;
    suture::renderData(*thread_model_, thread_, render);
    r.thread_W = std::move(render.polyline_W);
  }
  return r;
}

SutureReadout World::suture() const { return impl_->suture_stage ? impl_->suture_stage->readout() : SutureReadout{}; }

}  // namespace sutura
