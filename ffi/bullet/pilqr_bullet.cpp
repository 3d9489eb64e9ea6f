// pilqr_bullet.cpp: the C ABI of pilqr_bullet.h over Bullet 3.24's btMultiBody (double precision).
// Design: docs/engines.md section 2. Every entry point validates its input, sets the thread's
// last error and returns a status; a catch-all handler keeps C++ exceptions out of the caller.

#include "pilqr_bullet.h"

#include <btBulletDynamicsCommon.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <mutex>
#include <new>
#include <string>
#include <vector>

static_assert(sizeof(btScalar) == sizeof(double),
              "pilqr_bullet: btScalar must be double (compile with BT_USE_DOUBLE_PRECISION against "
              "bullet-float64)");

namespace {

// Creation, addition, removal and destruction touch unsynchronised globals in Bullet (the
// btRigidBody constructor's uniqueId++): serialise them process-wide. Stepping takes no lock.
std::mutex g_mutex;

thread_local std::string t_last_error;

// The largest generalized velocity Bullet lets through (default 100 rad/s clamps fast joints).
constexpr btScalar kMaxCoordinateVelocity = 1e4;

// Raised inside the shim to leave an entry point with a status and a message.
struct Failure {
  pilqr_bt_status code;
  std::string message;
};

[[noreturn]] void fail(pilqr_bt_status code, const std::string &message) {
  throw Failure{code, message};
}

std::string fmt(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

template <class F>
pilqr_bt_status guarded(const char *name, F &&body) noexcept {
  try {
    t_last_error.clear();
  } catch (...) {
  }
  try {
    body();
    return PILQR_BT_OK;
  } catch (const Failure &f) {
    try {
      t_last_error = std::string(name) + ": " + f.message;
    } catch (...) {
    }
    return f.code;
  } catch (const std::bad_alloc &) {
    try {
      t_last_error = std::string(name) + ": out of memory";
    } catch (...) {
    }
    return PILQR_BT_ERR_INTERNAL;
  } catch (const std::exception &e) {
    try {
      t_last_error = std::string(name) + ": C++ exception: " + e.what();
    } catch (...) {
    }
    return PILQR_BT_ERR_INTERNAL;
  } catch (...) {
    try {
      t_last_error = std::string(name) + ": unknown C++ exception";
    } catch (...) {
    }
    return PILQR_BT_ERR_INTERNAL;
  }
}

void need(const void *p, const char *what) {
  if (p == nullptr) fail(PILQR_BT_ERR_NULL, std::string(what) + " is null");
}

void finite(double v, const std::string &what) {
  if (!std::isfinite(v)) fail(PILQR_BT_ERR_INVALID, what + " is not finite (" + fmt(v) + ")");
}

void positive(double v, const std::string &what) {
  if (!(std::isfinite(v) && v > 0))
    fail(PILQR_BT_ERR_INVALID, what + " must be positive and finite (got " + fmt(v) + ")");
}

void non_negative(double v, const std::string &what) {
  if (!(std::isfinite(v) && v >= 0))
    fail(PILQR_BT_ERR_INVALID, what + " must be non-negative and finite (got " + fmt(v) + ")");
}

btVector3 vec(const double *v, const std::string &what) {
  for (int i = 0; i < 3; ++i) finite(v[i], what + "[" + std::to_string(i) + "]");
  return btVector3(v[0], v[1], v[2]);
}

btVector3 unit(const double *v, const std::string &what) {
  btVector3 u = vec(v, what);
  const btScalar n = u.length();
  if (!(n > 0)) fail(PILQR_BT_ERR_INVALID, what + " must be non-zero");
  return u / n;
}

btQuaternion quat(const double *q, const std::string &what) {
  for (int i = 0; i < 4; ++i) finite(q[i], what + "[" + std::to_string(i) + "]");
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (std::fabs(n - 1.0) > 1e-6)
    fail(PILQR_BT_ERR_INVALID, what + " must be a unit quaternion (norm " + fmt(n) + ")");
  return btQuaternion(q[0], q[1], q[2], q[3]);
}

struct Chain {
  btMultiBody *body = nullptr;
  std::vector<btMultiBodyLinkCollider *> colliders;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<double> damping;
  std::vector<double> torque;  // applied by the next step, then cleared
};

struct Rigid {
  btRigidBody *body = nullptr;
  std::unique_ptr<btCollisionShape> shape;
};

void update_colliders(btMultiBody *mb) {
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  world_to_local.resize(mb->getNumLinks() + 1);
  local_origin.resize(mb->getNumLinks() + 1);
  mb->forwardKinematics(world_to_local, local_origin);
  mb->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
}

}  // namespace

struct pilqr_bt_world {
  double h = 0;
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;
  std::vector<Chain> chains;
  std::vector<Rigid> boxes;
  std::vector<Rigid> statics;

  pilqr_bt_world() = default;
  pilqr_bt_world(const pilqr_bt_world &) = delete;
  pilqr_bt_world &operator=(const pilqr_bt_world &) = delete;

  // Removes every object from the world before deleting it, then the world's parts in reverse
  // order of construction.
  ~pilqr_bt_world() {
    for (Chain &c : chains) {
      for (btMultiBodyLinkCollider *col : c.colliders) {
        if (world) world->removeCollisionObject(col);
        delete col;
      }
      if (c.body != nullptr) {
        if (world) world->removeMultiBody(c.body);
        delete c.body;
      }
    }
    for (std::vector<Rigid> *list : {&boxes, &statics}) {
      for (Rigid &r : *list) {
        if (world) world->removeRigidBody(r.body);
        delete r.body;
      }
    }
    chains.clear();
    boxes.clear();
    statics.clear();
    world.reset();
    solver.reset();
    broadphase.reset();
    dispatcher.reset();
    config.reset();
  }

  Chain &chain(int32_t i) {
    if (i < 0 || static_cast<size_t>(i) >= chains.size())
      fail(PILQR_BT_ERR_RANGE, "chain index " + std::to_string(i) + " out of range (the world has " +
                                   std::to_string(chains.size()) + " chains)");
    return chains[static_cast<size_t>(i)];
  }
  const Chain &chain(int32_t i) const { return const_cast<pilqr_bt_world *>(this)->chain(i); }

  const Rigid &box(int32_t i) const {
    if (i < 0 || static_cast<size_t>(i) >= boxes.size())
      fail(PILQR_BT_ERR_RANGE, "box index " + std::to_string(i) + " out of range (the world has " +
                                   std::to_string(boxes.size()) + " boxes)");
    return boxes[static_cast<size_t>(i)];
  }
};

namespace {

void check_count(const Chain &c, int32_t n) {
  if (n != c.body->getNumLinks())
    fail(PILQR_BT_ERR_RANGE, "n = " + std::to_string(n) + " but the chain has " +
                                 std::to_string(c.body->getNumLinks()) + " joints");
}

// A rigid body that never sleeps and has no damping (docs/engines.md section 2, parity settings).
btRigidBody *make_rigid(btScalar mass, btCollisionShape *shape, const btTransform &pose,
                        double friction) {
  btVector3 inertia(0, 0, 0);
  if (mass > 0) shape->calculateLocalInertia(mass, inertia);
  btRigidBody::btRigidBodyConstructionInfo info(mass, nullptr, shape, inertia);
  info.m_startWorldTransform = pose;
  info.m_friction = friction;
  info.m_linearDamping = 0;
  info.m_angularDamping = 0;
  info.m_linearSleepingThreshold = 0;
  info.m_angularSleepingThreshold = 0;
  btRigidBody *body = new btRigidBody(info);
  body->setActivationState(DISABLE_DEACTIVATION);
  return body;
}

}  // namespace

extern "C" {

int32_t pilqr_bt_scalar_size(void) { return static_cast<int32_t>(sizeof(btScalar)); }

const char *pilqr_bt_last_error(void) { return t_last_error.c_str(); }

pilqr_bt_status pilqr_bt_world_create(double gx, double gy, double gz, double h,
                                      pilqr_bt_world **out) {
  return guarded("pilqr_bt_world_create", [&] {
    need(out, "out");
    *out = nullptr;
    finite(gx, "gravity x");
    finite(gy, "gravity y");
    finite(gz, "gravity z");
    positive(h, "step h");
    std::lock_guard<std::mutex> lock(g_mutex);
    auto w = std::make_unique<pilqr_bt_world>();
    w->h = h;
    w->config = std::make_unique<btDefaultCollisionConfiguration>();
    w->dispatcher = std::make_unique<btCollisionDispatcher>(w->config.get());
    w->broadphase = std::make_unique<btDbvtBroadphase>();
    w->solver = std::make_unique<btMultiBodyConstraintSolver>();
    w->world = std::make_unique<btMultiBodyDynamicsWorld>(w->dispatcher.get(), w->broadphase.get(),
                                                         w->solver.get(), w->config.get());
    w->world->setGravity(btVector3(gx, gy, gz));
    *out = w.release();
  });
}

pilqr_bt_status pilqr_bt_world_destroy(pilqr_bt_world *world) {
  return guarded("pilqr_bt_world_destroy", [&] {
    if (world == nullptr) return;
    std::lock_guard<std::mutex> lock(g_mutex);
    delete world;
  });
}

pilqr_bt_status pilqr_bt_add_chain(pilqr_bt_world *world, const pilqr_bt_chain_desc *desc,
                                   int32_t *out_chain) {
  return guarded("pilqr_bt_add_chain", [&] {
    need(world, "world");
    need(desc, "desc");
    need(out_chain, "out_chain");
    const int32_t n = desc->num_links;
    if (n < 1) fail(PILQR_BT_ERR_INVALID, "num_links must be at least 1 (got " + std::to_string(n) + ")");
    need(desc->links, "desc->links");
    const btVector3 base_pos = vec(desc->base_position, "base_position");
    const btQuaternion base_rot = quat(desc->base_orientation, "base_orientation");
    // Validate everything before touching Bullet.
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      const std::string p = "link " + std::to_string(i) + ": ";
      if (l.parent < -1 || l.parent >= i)
        fail(PILQR_BT_ERR_RANGE, p + "parent index " + std::to_string(l.parent) +
                                     " out of range (must be -1 or a link before it, -1.." +
                                     std::to_string(i - 1) + ")");
      positive(l.mass, p + "mass");
      for (int k = 0; k < 3; ++k) positive(l.inertia[k], p + "inertia[" + std::to_string(k) + "]");
      quat(l.rot_parent_to_this, p + "rot_parent_to_this");
      unit(l.axis, p + "axis");
      vec(l.parent_to_joint, p + "parent_to_joint");
      vec(l.joint_to_com, p + "joint_to_com");
      non_negative(l.damping, p + "damping");
      positive(l.collider_radius, p + "collider_radius");
      non_negative(l.friction, p + "friction");
    }
    std::lock_guard<std::mutex> lock(g_mutex);
    Chain c;
    // Fixed base: its mass and inertia do not enter the dynamics.
    std::unique_ptr<btMultiBody> mb(
        new btMultiBody(n, 1.0, btVector3(1, 1, 1), /*fixedBase=*/true, /*canSleep=*/false));
    mb->setBasePos(base_pos);
    mb->setWorldToBaseRot(base_rot.inverse());
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      mb->setupRevolute(i, l.mass, btVector3(l.inertia[0], l.inertia[1], l.inertia[2]), l.parent,
                        btQuaternion(l.rot_parent_to_this[0], l.rot_parent_to_this[1],
                                     l.rot_parent_to_this[2], l.rot_parent_to_this[3]),
                        unit(l.axis, "axis"),
                        btVector3(l.parent_to_joint[0], l.parent_to_joint[1], l.parent_to_joint[2]),
                        btVector3(l.joint_to_com[0], l.joint_to_com[1], l.joint_to_com[2]),
                        /*disableParentCollision=*/true);
      c.damping.push_back(l.damping);
    }
    mb->finalizeMultiDof();
    mb->setLinearDamping(0);
    mb->setAngularDamping(0);
    mb->setCanSleep(false);
    mb->setMaxCoordinateVelocity(kMaxCoordinateVelocity);
    mb->setHasSelfCollision(false);
    c.torque.assign(static_cast<size_t>(n), 0.0);
    c.colliders.reserve(static_cast<size_t>(n));
    c.shapes.reserve(static_cast<size_t>(n));
    // From here on the chain is in the world: register it first so that the world's destructor
    // removes and deletes whatever was added if a later call throws.
    world->chains.push_back(std::move(c));
    Chain &added = world->chains.back();
    added.body = mb.release();
    world->world->addMultiBody(added.body);
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      added.shapes.push_back(std::make_unique<btSphereShape>(l.collider_radius));
      auto *col = new btMultiBodyLinkCollider(added.body, i);
      added.colliders.push_back(col);
      col->setCollisionShape(added.shapes.back().get());
      col->setFriction(l.friction);
      col->setActivationState(DISABLE_DEACTIVATION);
      world->world->addCollisionObject(col, l.group, l.mask);
      added.body->getLink(i).m_collider = col;
    }
    update_colliders(added.body);
    *out_chain = static_cast<int32_t>(world->chains.size() - 1);
  });
}

pilqr_bt_status pilqr_bt_add_plane(pilqr_bt_world *world, const pilqr_bt_plane_desc *desc) {
  return guarded("pilqr_bt_add_plane", [&] {
    need(world, "world");
    need(desc, "desc");
    const btVector3 n = unit(desc->normal, "normal");
    finite(desc->constant, "constant");
    non_negative(desc->friction, "friction");
    non_negative(desc->margin, "margin");
    std::lock_guard<std::mutex> lock(g_mutex);
    Rigid r;
    r.shape = std::make_unique<btStaticPlaneShape>(n, desc->constant);
    r.shape->setMargin(desc->margin);
    btTransform pose;
    pose.setIdentity();
    r.body = make_rigid(0, r.shape.get(), pose, desc->friction);
    world->statics.push_back(std::move(r));
    world->world->addRigidBody(world->statics.back().body, desc->group, desc->mask);
  });
}

pilqr_bt_status pilqr_bt_add_box(pilqr_bt_world *world, const pilqr_bt_box_desc *desc,
                                 int32_t *out_box) {
  return guarded("pilqr_bt_add_box", [&] {
    need(world, "world");
    need(desc, "desc");
    need(out_box, "out_box");
    for (int k = 0; k < 3; ++k)
      positive(desc->half_extents[k], "half_extents[" + std::to_string(k) + "]");
    positive(desc->mass, "mass");
    const btVector3 pos = vec(desc->position, "position");
    const btQuaternion rot = quat(desc->orientation, "orientation");
    non_negative(desc->friction, "friction");
    non_negative(desc->margin, "margin");
    std::lock_guard<std::mutex> lock(g_mutex);
    Rigid r;
    // btBoxShape keeps its outer size when the margin changes (the margin is taken inside).
    r.shape = std::make_unique<btBoxShape>(
        btVector3(desc->half_extents[0], desc->half_extents[1], desc->half_extents[2]));
    r.shape->setMargin(desc->margin);
    r.body = make_rigid(desc->mass, r.shape.get(), btTransform(rot, pos), desc->friction);
    world->boxes.push_back(std::move(r));
    world->world->addRigidBody(world->boxes.back().body, desc->group, desc->mask);
    *out_box = static_cast<int32_t>(world->boxes.size() - 1);
  });
}

pilqr_bt_status pilqr_bt_set_joint_torques(pilqr_bt_world *world, int32_t chain,
                                           const double *tau, int32_t n) {
  return guarded("pilqr_bt_set_joint_torques", [&] {
    need(world, "world");
    Chain &c = world->chain(chain);
    check_count(c, n);
    need(tau, "tau");
    for (int32_t i = 0; i < n; ++i) finite(tau[i], "tau[" + std::to_string(i) + "]");
    for (int32_t i = 0; i < n; ++i) c.torque[static_cast<size_t>(i)] = tau[i];
  });
}

pilqr_bt_status pilqr_bt_step(pilqr_bt_world *world) {
  return guarded("pilqr_bt_step", [&] {
    need(world, "world");
    for (Chain &c : world->chains) {
      btMultiBody *mb = c.body;
      mb->clearForcesAndTorques();
      for (int i = 0; i < mb->getNumLinks(); ++i) {
        const size_t k = static_cast<size_t>(i);
        mb->addJointTorque(i, c.torque[k] - c.damping[k] * mb->getJointVel(i));
      }
    }
    // Exactly one step of h: no sub-stepping at 60 Hz, no interpolation.
    const int steps = world->world->stepSimulation(world->h, 0, world->h);
    for (Chain &c : world->chains) {
      c.body->clearForcesAndTorques();
      for (double &t : c.torque) t = 0;
    }
    if (steps != 1)
      fail(PILQR_BT_ERR_INTERNAL, "stepSimulation took " + std::to_string(steps) + " steps, not 1");
    for (const Chain &c : world->chains)
      for (int i = 0; i < c.body->getNumLinks(); ++i)
        if (!std::isfinite(c.body->getJointPos(i)) || !std::isfinite(c.body->getJointVel(i)))
          fail(PILQR_BT_ERR_INTERNAL, "the simulation diverged (joint " + std::to_string(i) +
                                          " is not finite)");
  });
}

pilqr_bt_status pilqr_bt_get_joint_state(const pilqr_bt_world *world, int32_t chain, double *q,
                                         double *qd, int32_t n) {
  return guarded("pilqr_bt_get_joint_state", [&] {
    need(world, "world");
    const Chain &c = world->chain(chain);
    check_count(c, n);
    for (int32_t i = 0; i < n; ++i) {
      if (q != nullptr) q[i] = c.body->getJointPos(i);
      if (qd != nullptr) qd[i] = c.body->getJointVel(i);
    }
  });
}

pilqr_bt_status pilqr_bt_set_joint_state(pilqr_bt_world *world, int32_t chain, const double *q,
                                         const double *qd, int32_t n) {
  return guarded("pilqr_bt_set_joint_state", [&] {
    need(world, "world");
    Chain &c = world->chain(chain);
    check_count(c, n);
    need(q, "q");
    need(qd, "qd");
    for (int32_t i = 0; i < n; ++i) {
      finite(q[i], "q[" + std::to_string(i) + "]");
      finite(qd[i], "qd[" + std::to_string(i) + "]");
    }
    for (int32_t i = 0; i < n; ++i) {
      c.body->setJointPos(i, q[i]);
      c.body->setJointVel(i, qd[i]);
    }
    update_colliders(c.body);
  });
}

pilqr_bt_status pilqr_bt_get_box_state(const pilqr_bt_world *world, int32_t box, double *position,
                                       double *orientation, double *linear_velocity,
                                       double *angular_velocity) {
  return guarded("pilqr_bt_get_box_state", [&] {
    need(world, "world");
    const btRigidBody *b = world->box(box).body;
    const btTransform &t = b->getWorldTransform();
    if (position != nullptr)
      for (int k = 0; k < 3; ++k) position[k] = t.getOrigin()[k];
    if (orientation != nullptr) {
      const btQuaternion r = t.getRotation();
      orientation[0] = r.x();
      orientation[1] = r.y();
      orientation[2] = r.z();
      orientation[3] = r.w();
    }
    if (linear_velocity != nullptr)
      for (int k = 0; k < 3; ++k) linear_velocity[k] = b->getLinearVelocity()[k];
    if (angular_velocity != nullptr)
      for (int k = 0; k < 3; ++k) angular_velocity[k] = b->getAngularVelocity()[k];
  });
}

pilqr_bt_status pilqr_bt_contact_count(const pilqr_bt_world *world, int32_t *out_count) {
  return guarded("pilqr_bt_contact_count", [&] {
    need(world, "world");
    need(out_count, "out_count");
    btCollisionDispatcher *d = world->dispatcher.get();
    int32_t total = 0;
    for (int i = 0; i < d->getNumManifolds(); ++i)
      total += d->getManifoldByIndexInternal(i)->getNumContacts();
    *out_count = total;
  });
}

}  // extern "C"
