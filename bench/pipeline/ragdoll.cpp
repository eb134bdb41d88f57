#include "bench/pipeline/ragdoll.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace posebench::pipeline {

using data::deepmimic::Character;
using data::deepmimic::JointType;
using data::deepmimic::Shape;
using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

void ensure_ode() {
  struct Library {
    Library() { dInitODE2(0); }
    ~Library() { dCloseODE(); }
  };
  static Library library;
  (void)library;
}

namespace {

constexpr double kMaxMiddle = 1.35;  // rad, see the Euler-motor stops below
// ODE's hinge and Euler angles wrap at ±π: a joint folding past π would jump to the opposite stop and
// be thrown back violently, so every stop is kept this far inside ±π (the file's ±3.14 become ±2.8).
constexpr double kMaxAngle = 2.8;

Vector3d to_vec(const dReal* v) { return {v[0], v[1], v[2]}; }
Quaterniond to_quat(const dReal* q) { return Quaterniond(q[0], q[1], q[2], q[3]); }
void set_quat(dBodyID b, const Quaterniond& q) {
  const dQuaternion d = {q.w(), q.x(), q.y(), q.z()};
  dBodySetQuaternion(b, d);
}

// Mass of one BodyDef, centred at its own centre, in its own frame.
dMass body_mass(const data::deepmimic::BodyDef& b) {
  dMass m;
  switch (b.shape) {
    case Shape::Sphere: dMassSetSphereTotal(&m, b.mass, 0.5 * b.param[0]); break;
    case Shape::Capsule: dMassSetCapsuleTotal(&m, b.mass, 2 /* y */, 0.5 * b.param[0], b.param[1]); break;
    case Shape::Box: dMassSetBoxTotal(&m, b.mass, b.param[0], b.param[1], b.param[2]); break;
  }
  return m;
}

void rotate_mass(dMass& m, const Quaterniond& q) {
  if (q.angularDistance(Quaterniond::Identity()) < 1e-12) return;
  const Matrix3d r = q.toRotationMatrix();
  dMatrix3 R;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R[i * 4 + j] = r(i, j);
    R[i * 4 + 3] = 0;
  }
  dMassRotate(&m, R);
}

}  // namespace

Ragdoll::Ragdoll(const Character& character, const RagdollOptions& options)
    : character_(character), options_(options) {
  ensure_ode();
  if (character_.joints.empty() || character_.joints[0].type != JointType::Root)
    throw std::runtime_error("ragdoll: character " + character_.source + " has no root joint");
  if (!(options_.time_step > 0)) throw std::runtime_error("ragdoll: time_step must be > 0");
  create_world();
  Frames f = make_links();
  create_bodies(f);
  create_geoms(f);
  create_joints(f);
}

void Ragdoll::create_world() {
  world_.reset(dWorldCreate());
  space_.reset(dSimpleSpaceCreate(nullptr));
  contacts_.reset(dJointGroupCreate(0));
  dWorldSetGravity(world_.get(), 0, options_.gravity, 0);
  dWorldSetERP(world_.get(), 0.2);
  dWorldSetCFM(world_.get(), 1e-7);
  dWorldSetQuickStepNumIterations(world_.get(), options_.solver_iterations);
  dWorldSetContactMaxCorrectingVel(world_.get(), options_.max_correcting_velocity);
  dWorldSetContactSurfaceLayer(world_.get(), 0.001);
  dWorldSetAutoDisableFlag(world_.get(), 0);
  ground_ = dCreatePlane(space_.get(), 0, 1, 0, 0);
}

// One link per root or actuated joint, in the rest pose.
Ragdoll::Frames Ragdoll::make_links() {
  Frames f;
  const int nj = character_.size();
  link_of_joint_.assign(nj, -1);
  // Rest pose (all joint rotations identity, root at 1 m): joints and motors are created here, since
  // ODE measures hinge and motor angles relative to the pose at creation.
  f.rest_pos.assign(nj, Vector3d::Zero());
  f.rest_rot.assign(nj, Quaterniond::Identity());
  for (int j = 0; j < nj; ++j) {
    const auto& jd = character_.joints[j];
    if (jd.parent < 0) {
      f.rest_pos[j] = Vector3d(0, 1, 0);
      f.rest_rot[j] = jd.attach_rotation;
    } else {
      f.rest_pos[j] = f.rest_pos[jd.parent] + f.rest_rot[jd.parent] * jd.attach;
      f.rest_rot[j] = f.rest_rot[jd.parent] * jd.attach_rotation;
    }
    if (jd.type == JointType::Fixed) {
      link_of_joint_[j] = link_of_joint_[jd.parent];
    } else {
      Link l;
      l.joint = j;
      l.parent = jd.parent < 0 ? -1 : link_of_joint_[jd.parent];
      link_of_joint_[j] = static_cast<int>(links_.size());
      links_.push_back(std::move(l));
    }
  }
  return f;
}

// ODE bodies with the merged masses, placed in the rest pose; records where each joint sits in its link.
void Ragdoll::create_bodies(Frames& f) {
  const int nj = character_.size();
  // Mass of each link: its own body plus merged fixed children, in the link's joint frame.
  std::vector<dMass> masses(links_.size());
  for (auto& m : masses) dMassSetZero(&m);
  // Transform of each joint's frame relative to its link's joint frame (identity for link joints).
  f.in_link_pos.assign(nj, Vector3d::Zero());
  f.in_link_rot.assign(nj, Quaterniond::Identity());
  for (int j = 0; j < nj; ++j) {
    const auto& jd = character_.joints[j];
    if (jd.type == JointType::Fixed) {
      f.in_link_pos[j] = f.in_link_pos[jd.parent] + f.in_link_rot[jd.parent] * jd.attach;
      f.in_link_rot[j] = f.in_link_rot[jd.parent] * jd.attach_rotation;
    }
    const auto& bd = character_.bodies[j];
    dMass m = body_mass(bd);
    rotate_mass(m, f.in_link_rot[j] * bd.attach_rotation);
    const Vector3d c = f.in_link_pos[j] + f.in_link_rot[j] * bd.attach;
    dMassTranslate(&m, c.x(), c.y(), c.z());
    dMassAdd(&masses[link_of_joint_[j]], &m);
  }
  for (std::size_t li = 0; li < links_.size(); ++li) {
    Link& l = links_[li];
    dMass& m = masses[li];
    l.com = Vector3d(m.c[0], m.c[1], m.c[2]);
    dMassTranslate(&m, -m.c[0], -m.c[1], -m.c[2]);  // ODE wants the body origin at the centre of mass
    l.mass = m.mass;
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) l.inertia(i, k) = m.I[i * 4 + k];
    total_mass_ += l.mass;
    l.body = dBodyCreate(world_.get());
    dBodySetMass(l.body, &m);
    // A physical cap far above human joint speeds (~30 rad/s): keeps one bad solve from blowing up.
    dBodySetMaxAngularSpeed(l.body, options_.max_angular_speed);
    const Vector3d p = f.rest_pos[l.joint] + f.rest_rot[l.joint] * l.com;
    dBodySetPosition(l.body, p.x(), p.y(), p.z());
    set_quat(l.body, f.rest_rot[l.joint]);
  }
}

void Ragdoll::create_geoms(const Frames& f) {
  const int nj = character_.size();
  // Collision geometry.
  for (int j = 0; j < nj; ++j) {
    const auto& bd = character_.bodies[j];
    Link& l = links_[link_of_joint_[j]];
    Geom g;
    g.shape = bd.shape;
    Quaterniond r = f.in_link_rot[j] * bd.attach_rotation;
    switch (bd.shape) {
      case Shape::Sphere:
        g.radius = 0.5 * bd.param[0];
        g.id = dCreateSphere(space_.get(), g.radius);
        break;
      case Shape::Capsule:
        g.radius = 0.5 * bd.param[0];
        g.length = bd.param[1];
        g.id = dCreateCapsule(space_.get(), g.radius, g.length);
        // ODE capsules lie along their z axis; DeepMimic's along y.
        r = r * Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Vector3d::UnitX()));
        break;
      case Shape::Box:
        g.half = 0.5 * Vector3d(bd.param[0], bd.param[1], bd.param[2]);
        g.id = dCreateBox(space_.get(), bd.param[0], bd.param[1], bd.param[2]);
        break;
    }
    dGeomSetBody(g.id, l.body);
    const Vector3d off = f.in_link_pos[j] + f.in_link_rot[j] * bd.attach - l.com;
    dGeomSetOffsetPosition(g.id, off.x(), off.y(), off.z());
    const dQuaternion q = {r.w(), r.x(), r.y(), r.z()};
    dGeomSetOffsetQuaternion(g.id, q);
    l.geoms.push_back(g);
  }
}

void Ragdoll::create_joints(const Frames& f) {
  // Joints (in the rest pose).
  for (auto& l : links_) {
    if (l.parent < 0) continue;
    const auto& jd = character_.joints[l.joint];
    const Vector3d a = f.rest_pos[l.joint];
    dBodyID pb = links_[l.parent].body;
    if (jd.type == JointType::Spherical) {
      l.joint_id = dJointCreateBall(world_.get(), nullptr);
      dJointAttach(l.joint_id, pb, l.body);
      dJointSetBallAnchor(l.joint_id, a.x(), a.y(), a.z());
      l.motor_id = dJointCreateAMotor(world_.get(), nullptr);
      dJointAttach(l.motor_id, pb, l.body);
      dJointSetAMotorMode(l.motor_id, dAMotorEuler);
      const Vector3d x = f.rest_rot[l.joint] * Vector3d::UnitX(), z = f.rest_rot[l.joint] * Vector3d::UnitZ();
      dJointSetAMotorAxis(l.motor_id, 0, 1, x.x(), x.y(), x.z());
      dJointSetAMotorAxis(l.motor_id, 2, 2, z.x(), z.y(), z.z());
      // ODE's Euler angles are the negated intrinsic x-y-z angles of the child relative to the parent
      // (checked in test_pipeline_ragdoll), so each [lo, hi] becomes [-hi, -lo].
      const int lo[3] = {dParamLoStop, dParamLoStop2, dParamLoStop3};
      const int hi[3] = {dParamHiStop, dParamHiStop2, dParamHiStop3};
      for (int k = 0; k < 3; ++k) {
        // Euler mode degenerates as the middle angle nears ±π/2 (gimbal lock), so its stops are kept
        // within ±kMaxMiddle (the shoulders' file limits of ±1.5 are tightened to that).
        const double cap = k == 1 ? kMaxMiddle : kMaxAngle;
        dJointSetAMotorParam(l.motor_id, lo[k], std::max(-cap, -jd.lim_high[k]));
        dJointSetAMotorParam(l.motor_id, hi[k], std::min(cap, -jd.lim_low[k]));
      }
      const int fmax[3] = {dParamFMax, dParamFMax2, dParamFMax3};
      for (int k = 0; k < 3; ++k) dJointSetAMotorParam(l.motor_id, fmax[k], 0.0);
      // The PD drive: a second motor, in user mode with world axes reset every step, so that its three
      // rows are the orthogonal joint-frame axes (the Euler motor's axes are not orthogonal). Attached
      // child first so that its rows measure omega_child - omega_parent.
      l.drive_id = dJointCreateAMotor(world_.get(), nullptr);
      dJointAttach(l.drive_id, l.body, pb);
      dJointSetAMotorMode(l.drive_id, dAMotorUser);
      dJointSetAMotorNumAxes(l.drive_id, 3);
      for (int k = 0; k < 3; ++k) {
        const Vector3d ax = f.rest_rot[l.joint] * Vector3d::Unit(k);
        dJointSetAMotorAxis(l.drive_id, k, 0, ax.x(), ax.y(), ax.z());
        dJointSetAMotorParam(l.drive_id, fmax[k], 0.0);
      }
    } else if (jd.type == JointType::Revolute) {
      l.joint_id = dJointCreateHinge(world_.get(), nullptr);
      dJointAttach(l.joint_id, pb, l.body);
      dJointSetHingeAnchor(l.joint_id, a.x(), a.y(), a.z());
      // ODE's hinge angle grows for a negative rotation about its axis, so the axis is -z to make ODE's
      // angle equal DeepMimic's.
      const Vector3d z = -(f.rest_rot[l.joint] * Vector3d::UnitZ());
      dJointSetHingeAxis(l.joint_id, z.x(), z.y(), z.z());
      dJointSetHingeParam(l.joint_id, dParamLoStop, std::max(-kMaxAngle, jd.lim_low[0]));
      dJointSetHingeParam(l.joint_id, dParamHiStop, std::min(kMaxAngle, jd.lim_high[0]));
    }
  }
}

Ragdoll::~Ragdoll() = default;

void Ragdoll::set_link_states(const std::vector<LinkState>& states) {
  if (states.size() != links_.size())
    throw std::runtime_error("ragdoll: set_link_states got " + std::to_string(states.size()) + " states for " +
                             std::to_string(links_.size()) + " links");
  for (std::size_t i = 0; i < links_.size(); ++i) {
    const LinkState& s = states[i];
    dBodySetPosition(links_[i].body, s.position.x(), s.position.y(), s.position.z());
    set_quat(links_[i].body, s.orientation.normalized());
    dBodySetLinearVel(links_[i].body, s.linear_velocity.x(), s.linear_velocity.y(), s.linear_velocity.z());
    dBodySetAngularVel(links_[i].body, s.angular_velocity.x(), s.angular_velocity.y(), s.angular_velocity.z());
    dBodySetForce(links_[i].body, 0, 0, 0);
    dBodySetTorque(links_[i].body, 0, 0, 0);
    links_[i].ground_contact = false;
  }
}

std::vector<LinkState> Ragdoll::link_states() const {
  std::vector<LinkState> out(links_.size());
  for (std::size_t i = 0; i < links_.size(); ++i) {
    out[i].position = to_vec(dBodyGetPosition(links_[i].body));
    out[i].orientation = to_quat(dBodyGetQuaternion(links_[i].body));
    out[i].linear_velocity = to_vec(dBodyGetLinearVel(links_[i].body));
    out[i].angular_velocity = to_vec(dBodyGetAngularVel(links_[i].body));
  }
  return out;
}

std::vector<LinkState> Ragdoll::states_from_poses(const data::WorldPose& pose, const data::WorldPose* before,
                                                  const data::WorldPose* after, double dt) const {
  if (static_cast<int>(pose.position.size()) < character_.size())
    throw std::runtime_error("ragdoll: a pose with " + std::to_string(pose.position.size()) +
                             " joints does not fit character " + character_.source + " (" +
                             std::to_string(character_.size()) + " joints)");
  auto state_of = [&](const data::WorldPose& p, const Link& l, LinkState& s) {
    s.orientation = p.orientation[l.joint].normalized();
    s.position = p.position[l.joint] + s.orientation * l.com;
  };
  std::vector<LinkState> out(links_.size());
  for (std::size_t i = 0; i < links_.size(); ++i) {
    state_of(pose, links_[i], out[i]);
    if ((!before && !after) || !(dt > 0)) continue;
    LinkState a = out[i], b = out[i];
    double span = 0;
    if (before) { state_of(*before, links_[i], a); span += dt; }
    if (after) { state_of(*after, links_[i], b); span += dt; }
    out[i].linear_velocity = (b.position - a.position) / span;
    Quaterniond d = b.orientation * a.orientation.conjugate();  // world-frame rotation over the span
    if (d.w() < 0) d.coeffs() = -d.coeffs();
    const Eigen::AngleAxisd aa(d);
    out[i].angular_velocity = aa.axis() * (aa.angle() / span);
    if (!(aa.angle() > 1e-12)) out[i].angular_velocity.setZero();
  }
  return out;
}

Vector3d Ragdoll::joint_position_world(int joint) const {
  const Link& l = links_[link_of_joint_[joint]];
  const Vector3d c = to_vec(dBodyGetPosition(l.body));
  const Quaterniond r = to_quat(dBodyGetQuaternion(l.body));
  if (l.joint == joint) return c - r * l.com;
  // A fixed joint inside the link: walk its attach offsets from the link's joint.
  std::vector<int> chain;
  for (int j = joint; j != l.joint; j = character_.joints[j].parent) chain.push_back(j);
  Vector3d p = c - r * l.com;
  Quaterniond q = r;
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    p += q * character_.joints[*it].attach;
    q = q * character_.joints[*it].attach_rotation;
  }
  return p;
}

Quaterniond Ragdoll::joint_orientation_world(int joint) const {
  const Link& l = links_[link_of_joint_[joint]];
  Quaterniond q = to_quat(dBodyGetQuaternion(l.body));
  std::vector<int> chain;
  for (int j = joint; j != l.joint; j = character_.joints[j].parent) chain.push_back(j);
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) q = q * character_.joints[*it].attach_rotation;
  return q.normalized();
}

data::WorldPose Ragdoll::joint_pose() const {
  const int nj = character_.size();
  data::WorldPose p;
  p.position.resize(nj + 1);
  p.orientation.resize(nj + 1);
  for (int j = 0; j < nj; ++j) {
    p.position[j] = joint_position_world(j);
    p.orientation[j] = joint_orientation_world(j);
  }
  const int neck = character_.find("neck");
  const int h = neck >= 0 ? neck : 0;
  p.orientation[nj] = p.orientation[h];
  p.position[nj] = p.position[h] + p.orientation[h] * (neck >= 0 ? character_.bodies[neck].attach : Vector3d::Zero());
  return p;
}

std::vector<Vector3d> Ragdoll::joint_velocities() const {
  const data::WorldPose p = joint_pose();
  const int nj = character_.size();
  std::vector<Vector3d> v(nj + 1);
  for (int j = 0; j <= nj; ++j) {
    const int joint = j < nj ? j : std::max(0, character_.find("neck"));
    dVector3 r;
    dBodyGetPointVel(links_[link_of_joint_[joint]].body, p.position[j].x(), p.position[j].y(), p.position[j].z(), r);
    v[j] = to_vec(r);
  }
  return v;
}

Quaterniond Ragdoll::joint_parent_frame(int joint) const {
  const auto& jd = character_.joints[joint];
  if (jd.parent < 0) return Quaterniond::Identity();
  return (joint_orientation_world(jd.parent) * jd.attach_rotation).normalized();
}

Quaterniond Ragdoll::local_rotation(int joint) const {
  return (joint_parent_frame(joint).conjugate() * joint_orientation_world(joint)).normalized();
}

double Ragdoll::hinge_angle(int joint) const {
  const Quaterniond q = local_rotation(joint);
  double a = 2.0 * std::atan2(q.z(), q.w());
  if (a > M_PI) a -= 2 * M_PI;
  if (a <= -M_PI) a += 2 * M_PI;
  return a;
}

Vector3d Ragdoll::relative_angular_velocity(int joint) const {
  const auto& jd = character_.joints[joint];
  const Vector3d wc = to_vec(dBodyGetAngularVel(links_[link_of_joint_[joint]].body));
  if (jd.parent < 0) return wc;
  return wc - to_vec(dBodyGetAngularVel(links_[link_of_joint_[jd.parent]].body));
}

Vector3d Ragdoll::com() const {
  Vector3d c = Vector3d::Zero();
  for (const auto& l : links_) c += l.mass * to_vec(dBodyGetPosition(l.body));
  return c / total_mass_;
}

Vector3d Ragdoll::com_velocity() const {
  Vector3d v = Vector3d::Zero();
  for (const auto& l : links_) v += l.mass * to_vec(dBodyGetLinearVel(l.body));
  return v / total_mass_;
}

double Ragdoll::kinetic_energy() const {
  double e = 0;
  for (const auto& l : links_) {
    const Vector3d v = to_vec(dBodyGetLinearVel(l.body));
    const Quaterniond r = to_quat(dBodyGetQuaternion(l.body));
    const Vector3d w = r.conjugate() * to_vec(dBodyGetAngularVel(l.body));  // body frame
    e += 0.5 * l.mass * v.squaredNorm() + 0.5 * w.dot(l.inertia * w);
  }
  return e;
}

void Ragdoll::add_joint_torque(int joint, const Vector3d& t) {
  const auto& jd = character_.joints[joint];
  if (jd.parent < 0 || jd.type == JointType::Fixed) return;
  dBodyAddTorque(links_[link_of_joint_[joint]].body, t.x(), t.y(), t.z());
  dBodyAddTorque(links_[link_of_joint_[jd.parent]].body, -t.x(), -t.y(), -t.z());
}

void Ragdoll::drive_joint(int joint, const Vector3d& velocity, double cfm, double max_torque) {
  const auto& jd = character_.joints[joint];
  if (jd.parent < 0 || jd.type == JointType::Fixed) return;
  Link& l = links_[link_of_joint_[joint]];
  const double fmax = std::max(0.0, max_torque);
  if (jd.type == JointType::Revolute) {
    // The hinge's rate is axis·(ω_parent − ω_child) with axis = −z (see the constructor): z·ω.
    const Vector3d z = joint_orientation_world(joint) * Vector3d::UnitZ();
    dJointSetHingeParam(l.joint_id, dParamVel, z.dot(velocity));
    dJointSetHingeParam(l.joint_id, dParamCFM, cfm);
    dJointSetHingeParam(l.joint_id, dParamFMax, fmax);
    return;
  }
  if (!l.drive_id) return;
  const Quaterniond pf = joint_parent_frame(joint);
  const int vel[3] = {dParamVel, dParamVel2, dParamVel3};
  const int cf[3] = {dParamCFM, dParamCFM2, dParamCFM3};
  const int fm[3] = {dParamFMax, dParamFMax2, dParamFMax3};
  for (int k = 0; k < 3; ++k) {
    const Vector3d ax = pf * Vector3d::Unit(k);
    dJointSetAMotorAxis(l.drive_id, k, 0, ax.x(), ax.y(), ax.z());
    dJointSetAMotorParam(l.drive_id, vel[k], ax.dot(velocity));
    dJointSetAMotorParam(l.drive_id, cf[k], cfm);
    dJointSetAMotorParam(l.drive_id, fm[k], fmax);
  }
}

void Ragdoll::release_drives() {
  for (auto& l : links_) {
    if (!l.joint_id) continue;
    if (l.drive_id) {
      dJointSetAMotorParam(l.drive_id, dParamFMax, 0.0);
      dJointSetAMotorParam(l.drive_id, dParamFMax2, 0.0);
      dJointSetAMotorParam(l.drive_id, dParamFMax3, 0.0);
    } else if (character_.joints[l.joint].type == JointType::Revolute) {
      dJointSetHingeParam(l.joint_id, dParamFMax, 0.0);
    }
  }
}

void Ragdoll::add_link_force(int link, const Vector3d& f, const Vector3d& p) {
  dBodyAddForceAtPos(links_[link].body, f.x(), f.y(), f.z(), p.x(), p.y(), p.z());
}

void Ragdoll::add_link_force_at_com(int link, const Vector3d& f) {
  dBodyAddForce(links_[link].body, f.x(), f.y(), f.z());
}

void Ragdoll::near_callback(void* data, dGeomID a, dGeomID b) { static_cast<Ragdoll*>(data)->collide(a, b); }

void Ragdoll::collide(dGeomID a, dGeomID b) {
  dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  if (ba == bb) return;  // two shapes of one link (merged hand)
  const bool ground = (a == ground_ || b == ground_);
  if (!ground) {
    if (!options_.self_collision) return;
    if (ba && bb && dAreConnectedExcluding(ba, bb, dJointTypeContact)) return;
  }
  constexpr int kMax = 4;
  dContactGeom cg[kMax];
  const int n = dCollide(a, b, kMax, cg, sizeof(dContactGeom));
  for (int i = 0; i < n; ++i) {
    dContact c{};
    c.geom = cg[i];
    c.surface.mode = dContactApprox1 | dContactSoftERP | dContactSoftCFM;
    c.surface.mu = ground ? options_.ground_friction : options_.self_friction;
    c.surface.soft_erp = options_.contact_erp;
    c.surface.soft_cfm = options_.contact_cfm;
    dJointID j = dJointCreateContact(world_.get(), contacts_.get(), &c);
    dJointAttach(j, ba, bb);
  }
  if (ground && n > 0) {
    dBodyID body = ba ? ba : bb;
    for (auto& l : links_)
      if (l.body == body) l.ground_contact = true;
  }
}

void Ragdoll::step() {
  for (auto& l : links_) l.ground_contact = false;
  // quickstep shuffles constraints with ODE's global dRand: reseed from our own step count so the
  // trajectory depends on nothing outside this ragdoll.
  dRandSetSeed(static_cast<unsigned long>(steps_) * 2654435761ul + 12345ul);
  dSpaceCollide(space_.get(), this, &Ragdoll::near_callback);
  if (options_.exact_solver)
    dWorldStep(world_.get(), options_.time_step);
  else
    dWorldQuickStep(world_.get(), options_.time_step);
  dJointGroupEmpty(contacts_.get());
  release_drives();  // a drive command, like a force, lasts one step
  ++steps_;
}

std::string Ragdoll::check_state() const {
  for (std::size_t i = 0; i < links_.size(); ++i) {
    const Link& l = links_[i];
    const Vector3d p = to_vec(dBodyGetPosition(l.body)), v = to_vec(dBodyGetLinearVel(l.body)),
                   w = to_vec(dBodyGetAngularVel(l.body));
    const Quaterniond q = to_quat(dBodyGetQuaternion(l.body));
    const std::string name = character_.joints[l.joint].name;
    if (!p.allFinite() || !v.allFinite() || !w.allFinite() || !q.coeffs().allFinite())
      return "non-finite state in link " + std::to_string(i) + " (" + name + ")";
    if (v.norm() > 50.0)
      return "exploding: link " + name + " speed " + std::to_string(v.norm()) + " m/s";
    if (w.norm() > 300.0)
      return "exploding: link " + name + " spin " + std::to_string(w.norm()) + " rad/s";
    if (p.norm() > 1e3) return "exploding: link " + name + " left the scene";
  }
  // Joints coming apart is the other sign of a blown-up solve.
  for (std::size_t i = 0; i < links_.size(); ++i) {
    const Link& l = links_[i];
    if (l.parent < 0) continue;
    const int j = l.joint;
    const Vector3d child = joint_position_world(j);
    const auto& jd = character_.joints[j];
    const Vector3d parent = joint_position_world(jd.parent) + joint_orientation_world(jd.parent) * jd.attach;
    if ((child - parent).norm() > 0.1)
      return "exploding: joint " + jd.name + " separated by " + std::to_string((child - parent).norm()) + " m";
  }
  return "";
}

double Ragdoll::lowest_point() const {
  double lowest = std::numeric_limits<double>::infinity();
  for (const auto& l : links_) {
    for (const auto& g : l.geoms) {
      const dReal* p = dGeomGetPosition(g.id);
      const dReal* R = dGeomGetRotation(g.id);  // row-major 3x4
      double y = p[1];
      switch (g.shape) {
        case Shape::Sphere: y -= g.radius; break;
        case Shape::Capsule: y -= std::abs(R[4 + 2]) * 0.5 * g.length + g.radius; break;  // axis = column z
        case Shape::Box:
          y -= std::abs(R[4 + 0]) * g.half.x() + std::abs(R[4 + 1]) * g.half.y() + std::abs(R[4 + 2]) * g.half.z();
          break;
      }
      lowest = std::min(lowest, y);
    }
  }
  return lowest;
}

std::vector<Vector3d> Ragdoll::box_corners(int link) const {
  std::vector<Vector3d> out;
  for (const auto& g : links_[link].geoms) {
    if (g.shape != Shape::Box) continue;
    const dReal* p = dGeomGetPosition(g.id);
    const dReal* R = dGeomGetRotation(g.id);
    for (int c = 0; c < 8; ++c) {
      const Vector3d l((c & 1 ? 1 : -1) * g.half.x(), (c & 2 ? 1 : -1) * g.half.y(), (c & 4 ? 1 : -1) * g.half.z());
      Vector3d w;
      for (int i = 0; i < 3; ++i) w[i] = p[i] + R[i * 4 + 0] * l.x() + R[i * 4 + 1] * l.y() + R[i * 4 + 2] * l.z();
      out.push_back(w);
    }
  }
  return out;
}

}  // namespace posebench::pipeline
