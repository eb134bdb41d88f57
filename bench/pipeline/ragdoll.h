// A minimal ODE ragdoll built from the DeepMimic humanoid3d character (datasets_tools/deepmimic.h).
//
// Model: one ODE body ("link") per actuated joint and the root; a fixed joint's body (the wrists, i.e.
// the hands) is merged into its parent's link (mass, inertia and collision geometry combined), which is
// exact for a rigid weld and avoids a stiff constraint. Shapes and masses come from BodyDefs (sphere,
// capsule along the body's y axis, box), inertia from ODE's dMass routines. Spherical joints are ODE ball
// joints plus an angular motor in Euler mode whose stops enforce the file's per-axis limits (intrinsic
// x-y-z angles of the child relative to the parent joint frame; the file's middle-axis limits are all
// within ±π/2 as Euler mode needs; they are tightened to ±1.35 rad to stay clear of gimbal lock, and every stop to ±2.8 rad because
// ODE's angles wrap at ±π); revolute joints are hinges about the joint frame's z axis with the
// file's stops. Each actuated joint also has a velocity motor (the hinge's own, a user-mode angular
// motor for ball joints) that the implicit PD controller (controllers.h) commands through drive_joint;
// like forces, a drive command lasts one step. Explicit torques (balance, tests) go through
// add_joint_torque. Gravity -9.81 m/s² along y, a ground plane
// y = 0 with Coulomb friction; bodies that a joint connects never collide, other body pairs do.
//
// Frames: a link's ODE body sits at the link's centre of mass, oriented like its joint frame (the frame
// DeepMimic's joint rotation acts in). Joint positions are read off the child link (com - R·c).
// Time: fixed step (RagdollOptions::time_step, 1/600 s by default), dWorldQuickStep, headless.
// Determinism: no wall-clock or global state is read; quickstep's constraint shuffling uses ODE's global
// dRand, which step() reseeds from the step counter, so one initial state gives one trajectory.
// Threads: a Ragdoll is single-threaded (not thread-safe); separate instances may run on separate threads.
// Lifetime: the Character is copied; the ragdoll owns its ODE world, space, geoms and joints (RAII).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "bench/pipeline/ode_handles.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/skeleton.h"

namespace posebench::pipeline {

struct RagdollOptions {
  double time_step = 1.0 / 600.0;  ///< seconds per step; stable for the PD gains in controllers.h
  int solver_iterations = 30;      ///< dWorldQuickStep iterations
  bool exact_solver = false;      ///< dWorldStep (direct LCP) instead of dWorldQuickStep: slower
  double gravity = -9.81;          ///< m/s², along y
  double ground_friction = 1.0;    ///< Coulomb mu, body vs ground
  double self_friction = 0.3;      ///< body vs body
  bool self_collision = true;      ///< non-jointed body pairs collide
  double contact_erp = 0.2;
  double contact_cfm = 1e-5;
  double max_correcting_velocity = 2.0;
  double max_angular_speed = 60.0;  ///< rad/s per body (dBodySetMaxAngularSpeed)  ///< m/s, limits how hard ODE pushes penetrating bodies out
};

/// State of one link's ODE body: centre of mass and joint-frame orientation, world frame, SI units.
struct LinkState {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();         ///< centre of mass, m
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d linear_velocity = Eigen::Vector3d::Zero();  ///< of the centre of mass, m/s
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero(); ///< rad/s, world axes
};

class Ragdoll {
 public:
  explicit Ragdoll(const data::deepmimic::Character& character, const RagdollOptions& options = {});
  ~Ragdoll();
  Ragdoll(const Ragdoll&) = delete;
  Ragdoll& operator=(const Ragdoll&) = delete;

  const data::deepmimic::Character& character() const { return character_; }
  const RagdollOptions& options() const { return options_; }
  int link_count() const { return static_cast<int>(links_.size()); }
  /// The link holding character joint j's body (a fixed joint's body lives in its parent's link).
  int link_of_joint(int joint) const { return link_of_joint_[joint]; }
  /// The character joint a link is driven by (its root or actuated joint).
  int joint_of_link(int link) const { return links_[link].joint; }
  int parent_link(int link) const { return links_[link].parent; }
  double link_mass(int link) const { return links_[link].mass; }
  /// Link inertia about its centre of mass, in the link (joint) frame, kg·m².
  const Eigen::Matrix3d& link_inertia(int link) const { return links_[link].inertia; }
  /// Centre of mass in the link's joint frame, m.
  const Eigen::Vector3d& link_com_offset(int link) const { return links_[link].com; }
  double total_mass() const { return total_mass_; }

  // --- State ---------------------------------------------------------------------------------
  /// Sets every link's pose and velocity (size link_count()); contacts are cleared.
  void set_link_states(const std::vector<LinkState>& states);
  std::vector<LinkState> link_states() const;
  /// Link states placing the ragdoll on a kinematic pose: `pose` holds every character joint's world
  /// frame (data::forward_kinematics of a DeepMimic clip frame; the virtual head entry is ignored).
  /// Velocities come from central differences of `before` and `after` (either may be nullptr for a
  /// one-sided difference; both nullptr: zero velocity) taken `dt` seconds before / after `pose`.
  std::vector<LinkState> states_from_poses(const data::WorldPose& pose, const data::WorldPose* before,
                                           const data::WorldPose* after, double dt) const;

  /// World frame of every character joint plus the virtual head (the Clip skeleton's 16 entries),
  /// read off the simulated bodies: same layout as data::forward_kinematics of a DeepMimic clip.
  data::WorldPose joint_pose() const;
  /// Velocity of every joint_pose() point (m/s, world), from the rigid-body velocities.
  std::vector<Eigen::Vector3d> joint_velocities() const;

  /// Local rotation of actuated joint j: parent joint frame (· attach rotation) to child joint frame,
  /// the quantity the DeepMimic reader stores (deepmimic::JointState::rotation).
  Eigen::Quaterniond local_rotation(int joint) const;
  /// Revolute joint j's angle about its z axis (radians, DeepMimic sign), from the body orientations.
  double hinge_angle(int joint) const;
  /// ω_child − ω_parent, world axes, rad/s.
  Eigen::Vector3d relative_angular_velocity(int joint) const;
  /// World orientation of joint j's parent frame (· attach rotation): the frame local_rotation acts in.
  Eigen::Quaterniond joint_parent_frame(int joint) const;

  Eigen::Vector3d com() const;
  Eigen::Vector3d com_velocity() const;
  double kinetic_energy() const;

  // --- Actuation (accumulates until the next step) -----------------------------------------------
  /// Applies +torque to joint j's child link and −torque to its parent link (world axes, N·m).
  void add_joint_torque(int joint, const Eigen::Vector3d& world_torque);
  void add_link_force(int link, const Eigen::Vector3d& world_force, const Eigen::Vector3d& world_point);
  void add_link_force_at_com(int link, const Eigen::Vector3d& world_force);

  /// Implicit (stable) PD through ODE's joint motors, for the next step only: the joint's relative
  /// angular velocity ω = ω_child − ω_parent is constrained toward `velocity` (world axes, rad/s) with
  /// softness `cfm` (rad/s per N·m) and at most `max_torque` N·m per joint-frame axis, i.e. the motor
  /// applies τ = (velocity − ω_next)/cfm. With velocity = (kp·e + kd·ω_des)/(kd + h·kp) and
  /// cfm = 1/(kd + h·kp) this is τ = kp·(e − h·ω_next) + kd·(ω_des − ω_next): PD evaluated at the end of
  /// the step, unconditionally stable for any gains (ODE manual, "Soft constraint and constraint force
  /// mixing"). A hinge uses the component of `velocity` along its axis. Root and fixed joints: ignored.
  void drive_joint(int joint, const Eigen::Vector3d& velocity, double cfm, double max_torque);

  // --- Stepping ----------------------------------------------------------------------------------
  /// One fixed step: collisions, contact joints, dWorldQuickStep, then contact bookkeeping.
  void step();
  double time() const { return steps_ * options_.time_step; }
  long long steps() const { return steps_; }

  /// "" when every body's state is finite and within sane bounds; otherwise the reason
  /// ("non-finite state in link 3 (right_knee)", "exploding: link ... speed 812 m/s").
  std::string check_state() const;

  /// Whether link l touched the ground during the last step.
  bool ground_contact(int link) const { return links_[link].ground_contact; }
  /// Lowest point of any collision shape (m; negative = below the ground), current state.
  double lowest_point() const;
  /// World corners of the box shapes of link l (the feet), 8 per box.
  std::vector<Eigen::Vector3d> box_corners(int link) const;

 private:
  struct Geom {
    dGeomID id = nullptr;
    data::deepmimic::Shape shape;
    double radius = 0, length = 0;
    Eigen::Vector3d half = Eigen::Vector3d::Zero();
  };
  struct Link {
    int joint = -1;   // character joint driving this link
    int parent = -1;  // parent link
    dBodyID body = nullptr;
    double mass = 0;
    Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
    Eigen::Vector3d com = Eigen::Vector3d::Zero();
    std::vector<Geom> geoms;
    dJointID joint_id = nullptr;  // ball or hinge
    dJointID motor_id = nullptr;  // euler amotor (spherical): the joint limits
    dJointID drive_id = nullptr;  // user amotor (spherical) for drive_joint; hinges use their own motor
    bool ground_contact = false;
  };

  static void near_callback(void* data, dGeomID a, dGeomID b);
  void collide(dGeomID a, dGeomID b);
  // The constructor's steps. Frames: every joint's rest-pose world frame, and each joint's frame within
  // its link (a fixed joint sits inside its parent's link).
  struct Frames {
    std::vector<Eigen::Vector3d> rest_pos, in_link_pos;
    std::vector<Eigen::Quaterniond> rest_rot, in_link_rot;
  };
  void create_world();
  Frames make_links();
  void create_bodies(Frames& f);
  void create_geoms(const Frames& f);
  void create_joints(const Frames& f);
  void release_drives();
  Eigen::Vector3d joint_position_world(int joint) const;
  Eigen::Quaterniond joint_orientation_world(int joint) const;

  data::deepmimic::Character character_;
  RagdollOptions options_;
  WorldHandle world_;
  SpaceHandle space_;
  JointGroupHandle contacts_;
  dGeomID ground_ = nullptr;
  std::vector<Link> links_;
  std::vector<int> link_of_joint_;
  double total_mass_ = 0;
  long long steps_ = 0;
};

}  // namespace posebench::pipeline
