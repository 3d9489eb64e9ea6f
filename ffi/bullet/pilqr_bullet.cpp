// pilqr_bullet.cpp: the C ABI of pilqr_bullet.h over Bullet 3.24's btMultiBody (double precision).
// Design: docs/engines.md sections 2 and 3.4. Every entry point validates its input, sets the
// thread's last error and returns a status; a catch-all handler keeps C++ exceptions out of the
// caller.

#include "pilqr_bullet.h"

#include <btBulletDynamicsCommon.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <BulletDynamics/Featherstone/btMultiBodyMLCPConstraintSolver.h>
#include <BulletDynamics/MLCPSolvers/btDantzigSolver.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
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
// btRigidBody constructor's uniqueId++): serialise them process-wide. Stepping takes no lock
// but the LCP solve's (below).
std::mutex g_mutex;

// Bullet's Dantzig LCP keeps its failure flag in a process-wide global (s_error in
// btDantzigLCP.cpp), reset and read by every solve: concurrent solves in distinct worlds see each
// other's failures (spurious fallbacks to PGS, results that depend on thread timing). Serialise
// the solves process-wide.
std::mutex g_lcp_mutex;

class SerialDantzigSolver : public btDantzigSolver {
 public:
  bool solveMLCP(const btMatrixXu &A, const btVectorXu &b, btVectorXu &x, const btVectorXu &lo,
                 const btVectorXu &hi, const btAlignedObjectArray<int> &limitDependency,
                 int numIterations, bool useSparsity = true) override {
    std::lock_guard<std::mutex> lock(g_lcp_mutex);
    return btDantzigSolver::solveMLCP(A, b, x, lo, hi, limitDependency, numIterations,
                                      useSparsity);
  }
};

thread_local std::string t_last_error;

// The largest generalized velocity Bullet lets through (default 100 rad/s clamps fast joints).
constexpr btScalar kMaxCoordinateVelocity = 1e4;

// The most materials a world takes (its pair table has the square of this many entries).
constexpr int32_t kMaxMaterials = 1024;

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


void unit_interval(double v, const std::string &what) {
  if (!(std::isfinite(v) && v >= 0 && v <= 1))
    fail(PILQR_BT_ERR_INVALID, what + " must be in [0, 1] (got " + fmt(v) + ")");
}

std::string index_name(const std::string &what, int32_t i) {
  return what + "[" + std::to_string(i) + "]";
}

// The joint-space rows of docs/engines.md section 3.4, on one multibody.
//
// Armature: one row per joint with armature J_a or implicit damping c_i. With qd the joint rate
// before the step, the row solves J v+ = v_t - cfm lambda with v_t = J_a qd / (J_a + c_i h) and
// cfm = 1 / (J_a + c_i h), so that its impulse is lambda = -J_a (qd+ - qd) - c_i h qd+: the step
// becomes (M + A)(qd+ - qd) = h (tau - c_i qd+ - bias).
//
// Limits: a hard unilateral row (impulse >= 0) for a limited joint whose position at the end of
// the step would pass its bound, from the unconstrained or the previous rate: the lower one asks
// qd+ >= (lower - q) / h, so that q+ = q + h qd+ stops exactly at the bound, or
// qd+ >= erp (lower - q) / h when the joint is already beyond it (after a reset); the upper one
// alike. A joint that stays clear of its bounds gets no row, and the LCP is exact either way.
//
// The rows are written in the form both of Bullet's solvers read: m_jacDiagABInv =
// 1 / (G + cfm), m_rhs = (v_t - v_unc) m_jacDiagABInv and m_cfm = cfm m_jacDiagABInv; the MLCP
// solver below puts m_cfm / m_jacDiagABInv (= cfm) on its diagonal.
class JointSpaceRows : public btMultiBodyConstraint {
 public:
  struct Joint {
    int dof;
    double armature;
    double damping;  // the implicit share c_i
    bool limited;
    double lower;
    double upper;
  };

  JointSpaceRows(btMultiBody *mb, std::vector<Joint> joints, double h, double limit_erp)
      : btMultiBodyConstraint(mb, mb, 0, 0, max_rows(joints), false,
                              MULTIBODY_CONSTRAINT_1DOF_JOINT_MOTOR),
        m_joints(std::move(joints)),
        m_h(h),
        m_erp(limit_erp),
        m_q(m_joints.size(), 0.0),
        m_qd(m_joints.size(), 0.0) {
    finalizeMultiDof();
  }

  // Whether a joint needs rows at all.
  static bool needs_rows(const Joint &j) {
    return j.armature > 0 || j.damping > 0 || j.limited;
  }

  // Records every joint's position and rate before the step (the solver runs after Bullet has
  // added the unconstrained velocity change, which must not be read as qd).
  void record_state() {
    const btScalar *v = m_bodyA->getVelocityVector();
    for (size_t k = 0; k < m_joints.size(); ++k) {
      m_qd[k] = v[6 + m_joints[k].dof];
      m_q[k] = m_bodyA->getJointPos(link_of(m_joints[k].dof));
    }
  }

  void finalizeMultiDof() override {
    allocateJacobiansMultiDof();
    m_numDofsFinalized = m_jacSizeBoth;
  }

  int getIslandIdA() const override { return island(); }
  int getIslandIdB() const override { return island(); }

  void createConstraintRows(btMultiBodyConstraintArray &constraint_rows,
                            btMultiBodyJacobianData &data,
                            const btContactSolverInfo &info) override {
    if (m_numDofsFinalized != m_jacSizeBoth) finalizeMultiDof();
    const btScalar *v_unc = m_bodyA->getVelocityVector();
    int r = 0;
    for (size_t k = 0; k < m_joints.size(); ++k) {
      const Joint &j = m_joints[k];
      const double q = m_q[k], qd = m_qd[k];
      if (j.armature > 0 || j.damping > 0) {
        const double mix = j.armature + j.damping * m_h;
        add_row(constraint_rows, data, info, r++, j.dof, 1.0, j.armature * qd / mix, 1.0 / mix,
                -SIMD_INFINITY);
      }
      if (!j.limited) continue;
      const double v = v_unc[6 + j.dof];
      if (q + m_h * std::min({v, qd, 0.0}) <= j.lower) {
        const double target = q < j.lower ? m_erp * (j.lower - q) / m_h : (j.lower - q) / m_h;
        add_row(constraint_rows, data, info, r++, j.dof, 1.0, target, 0.0, 0.0);
      }
      if (q + m_h * std::max({v, qd, 0.0}) >= j.upper) {
        const double target = q > j.upper ? m_erp * (q - j.upper) / m_h : (q - j.upper) / m_h;
        add_row(constraint_rows, data, info, r++, j.dof, -1.0, target, 0.0, 0.0);
      }
    }
  }

  void debugDraw(btIDebugDraw *) override {}

 private:
  static int max_rows(const std::vector<Joint> &joints) {
    int n = 0;
    for (const Joint &j : joints) n += (j.armature > 0 || j.damping > 0 ? 1 : 0) + (j.limited ? 2 : 0);
    return n;
  }

  // The link whose joint has degree of freedom dof (one per link: revolute and prismatic).
  int link_of(int dof) const {
    for (int i = 0; i < m_bodyA->getNumLinks(); ++i)
      if (m_bodyA->getLink(i).m_dofOffset == dof) return i;
    return 0;
  }

  // Row r: Jacobian sign * e_dof, J v+ = target - cfm lambda, impulse bounds [lower, +inf).
  void add_row(btMultiBodyConstraintArray &constraint_rows, btMultiBodyJacobianData &data,
               const btContactSolverInfo &info, int r, int dof, double sign, double target,
               double cfm, double lower) {
    const btVector3 zero(0, 0, 0);
    btScalar *jac_a = jacobianA(r);
    btScalar *jac_b = jacobianB(r);
    for (int i = 0; i < m_jacSizeA; ++i) jac_a[i] = 0;
    for (int i = 0; i < m_jacSizeBoth - m_jacSizeA; ++i) jac_b[i] = 0;
    jac_a[6 + dof] = sign;
    btMultiBodySolverConstraint &c = constraint_rows.expandNonInitializing();
    c.m_orgConstraint = this;
    c.m_orgDofIndex = r;
    const btScalar unconstrained = fillMultiBodyConstraint(
        c, data, jac_a, jac_b, zero, zero, zero, zero, 0, info, lower, SIMD_INFINITY, false, 1,
        false, target);
    // fill... set m_jacDiagABInv = 1 / G (0 if G vanished); rebuild with the mixing.
    const double g = c.m_jacDiagABInv > 0 ? 1.0 / c.m_jacDiagABInv : 0.0;
    if (g + cfm <= 0) return;  // a row that cannot act keeps m_jacDiagABInv = 0
    const double d = 1.0 / (g + cfm);
    c.m_jacDiagABInv = d;
    c.m_rhs = (target - unconstrained) * d;
    c.m_cfm = cfm * d;
  }

  int island() const {
    const btMultiBodyLinkCollider *col = m_bodyA->getLink(0).m_collider;
    return col != nullptr ? col->getIslandTag() : -1;
  }

  std::vector<Joint> m_joints;
  double m_h;
  double m_erp;
  std::vector<double> m_q;
  std::vector<double> m_qd;
};

// Bullet's MLCP solver for multibodies with two corrections (docs/engines.md section 3.4): the
// stock matrix drops the cross terms between the two slots of rows that touch one multibody in
// both (self contacts, limits) and puts only the global mixing on the diagonal, which turns the
// joint-space rows hard. Here every entry is A_ij = sum over the slots of rows i and j on the same
// multibody of jac_j . (M^-1 jac_i), and the diagonal gets each row's own mixing. Rows on a
// static object have no second slot: static objects do not move. Rows that cannot act are
// decoupled with the solution 0.
class CorrectedMlcpSolver : public btMultiBodyMLCPConstraintSolver {
 public:
  explicit CorrectedMlcpSolver(btMLCPSolverInterface *lcp) : btMultiBodyMLCPConstraintSolver(lcp) {}

 protected:
  void createMLCPFast(const btContactSolverInfo &info) override {
    // Rigid-body rows as Bullet builds them (the worlds have none: static objects do not move);
    // the multibody problem here, as Bullet's createMLCPFastMultiBody but for the matrix.
    createMLCPFastRigidBody(info);
    const int n = m_multiBodyAllConstraintPtrArray.size();
    if (n == 0) return;
    m_multiBodyB.resize(n);
    m_multiBodyLo.resize(n);
    m_multiBodyHi.resize(n);
    m_multiBodyX.resize(n);
    m_multiBodyA.resize(n, n);
    for (int i = 0; i < n; ++i) {
      const btMultiBodySolverConstraint &c = *m_multiBodyAllConstraintPtrArray[i];
      m_multiBodyB[i] = btFuzzyZero(c.m_jacDiagABInv) ? 0 : c.m_rhs / c.m_jacDiagABInv;
      m_multiBodyLo[i] = c.m_lowerLimit;
      m_multiBodyHi[i] = c.m_upperLimit;
      // No warm start (the worlds switch it off): every solve starts from zero.
      m_multiBodyX[i] = 0;
    }
    for (int i = 0; i < n; ++i) {
      const btMultiBodySolverConstraint &ci = *m_multiBodyAllConstraintPtrArray[i];
      for (int j = i; j < n; ++j) {
        const btMultiBodySolverConstraint &cj = *m_multiBodyAllConstraintPtrArray[j];
        const double a = coupling(ci, cj);
        m_multiBodyA.setElem(i, j, a);
        m_multiBodyA.setElem(j, i, a);
      }
      const double mix = btFuzzyZero(ci.m_jacDiagABInv) ? 0.0 : ci.m_cfm / ci.m_jacDiagABInv;
      m_multiBodyA.setElem(i, i, m_multiBodyA(i, i) + mix);
    }
    // A row that cannot act (Bullet marks it with m_jacDiagABInv = 0: no response, e.g. friction
    // along a direction no joint moves) would leave a zero pivot that fails Dantzig; decouple it
    // with the solution x_i = 0, as the iterative solver skips it.
    for (int i = 0; i < n; ++i) {
      if (m_multiBodyAllConstraintPtrArray[i]->m_jacDiagABInv != 0) continue;
      for (int j = 0; j < n; ++j) {
        m_multiBodyA.setElem(i, j, 0);
        m_multiBodyA.setElem(j, i, 0);
      }
      m_multiBodyA.setElem(i, i, 1);
      m_multiBodyB[i] = 0;
    }
  }

 private:
  double coupling(const btMultiBodySolverConstraint &ci,
                  const btMultiBodySolverConstraint &cj) const {
    const btMultiBody *bodies_i[2] = {ci.m_multiBodyA, ci.m_multiBodyB};
    const int jac_i[2] = {ci.m_jacAindex, ci.m_jacBindex};
    const btMultiBody *bodies_j[2] = {cj.m_multiBodyA, cj.m_multiBodyB};
    const int jac_j[2] = {cj.m_jacAindex, cj.m_jacBindex};
    double sum = 0;
    for (int s = 0; s < 2; ++s) {
      if (bodies_i[s] == nullptr) continue;
      const btScalar *dv = &m_data.m_deltaVelocitiesUnitImpulse[jac_i[s]];
      const int ndof = bodies_i[s]->getNumDofs() + 6;
      for (int t = 0; t < 2; ++t) {
        if (bodies_j[t] != bodies_i[s]) continue;
        const btScalar *jac = &m_data.m_jacobians[jac_j[t]];
        for (int k = 0; k < ndof; ++k) sum += dv[k] * jac[k];
      }
    }
    return sum;
  }
};

// MuJoCo's collision rule on the bits kept in each object's user indices: a pair may touch when
// contype1 & conaffinity2 or contype2 & conaffinity1 is non-zero. (Links of one multibody and
// their parents are excluded by the link colliders themselves.)
struct CollisionBitsFilter : public btOverlapFilterCallback {
  bool needBroadphaseCollision(btBroadphaseProxy *p0, btBroadphaseProxy *p1) const override {
    const auto *a = static_cast<const btCollisionObject *>(p0->m_clientObject);
    const auto *b = static_cast<const btCollisionObject *>(p1->m_clientObject);
    const uint32_t type_a = static_cast<uint32_t>(a->getUserIndex());
    const uint32_t affinity_a = static_cast<uint32_t>(a->getUserIndex2());
    const uint32_t type_b = static_cast<uint32_t>(b->getUserIndex());
    const uint32_t affinity_b = static_cast<uint32_t>(b->getUserIndex2());
    return (type_a & affinity_b) != 0 || (type_b & affinity_a) != 0;
  }
};

void set_bits(btCollisionObject *o, uint32_t contype, uint32_t conaffinity) {
  o->setUserIndex(static_cast<int>(contype));
  o->setUserIndex2(static_cast<int>(conaffinity));
}

// The materials of one collision object's shapes, found through its user pointer by the contact
// callback below: child[i] is the material (1-based, 0: none) of compound child i, or of the
// object's one shape.
struct ObjectMaterials {
  const std::vector<pilqr_bt_material_pair> *pairs = nullptr;
  size_t num_materials = 0;
  std::vector<int32_t> child;

  // The material of the shape Bullet reports as index (a compound's child; -1 for a plain shape).
  int32_t of(int index) const {
    if (index >= 0 && static_cast<size_t>(index) < child.size()) return child[index];
    return child.size() == 1 ? child[0] : 0;
  }
};

// Bullet's contact-added callback (called for every new or refreshed contact point of an object
// flagged CF_CUSTOM_MATERIAL_CALLBACK): a point between two shapes with materials takes their
// pair's friction and restitution when the entry is set; any other point keeps what Bullet
// combined from the objects' own values. Allocates nothing and cannot throw.
bool combine_materials(btManifoldPoint &cp, const btCollisionObjectWrapper *w0, int, int index0,
                       const btCollisionObjectWrapper *w1, int, int index1) noexcept {
  const auto *a = static_cast<const ObjectMaterials *>(w0->getCollisionObject()->getUserPointer());
  const auto *b = static_cast<const ObjectMaterials *>(w1->getCollisionObject()->getUserPointer());
  if (a == nullptr || b == nullptr || a->pairs != b->pairs || a->pairs == nullptr) return false;
  const int32_t ma = a->of(index0), mb = b->of(index1);
  if (ma <= 0 || mb <= 0) return false;
  const size_t k = static_cast<size_t>(ma - 1) * a->num_materials + static_cast<size_t>(mb - 1);
  if (k >= a->pairs->size()) return false;
  const pilqr_bt_material_pair &pair = (*a->pairs)[k];
  if (pair.set == 0) return false;
  cp.m_combinedFriction = pair.friction;
  cp.m_combinedRestitution = pair.restitution;
  return true;
}

// gContactAddedCallback is a process-wide function pointer that Bullet reads during collision;
// it is installed once, by the first world creation of the process, so that it is never written
// while a world steps. It acts only on objects that carry ObjectMaterials.
std::once_flag g_contact_callback_once;

struct Multibody {
  btMultiBody *body = nullptr;
  std::vector<btMultiBodyLinkCollider *> colliders;
  std::vector<btMultiBodyConstraint *> constraints;
  JointSpaceRows *rows = nullptr;  // also in constraints; null when no joint needs a row
  std::vector<double> explicit_damping;
  std::vector<double> torque;  // applied by the next step, then cleared
  std::vector<btVector3> gravcomp_force;  // per link, world frame, every step
  std::vector<btVector3> gravcomp_point;  // per link, from the COM, link frame
};

void update_colliders(btMultiBody *mb) {
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  world_to_local.resize(mb->getNumLinks() + 1);
  local_origin.resize(mb->getNumLinks() + 1);
  mb->forwardKinematics(world_to_local, local_origin);
  mb->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
}

// Checks a shape description; planes only where allow_plane; its material one of the world's
// num_materials (or 0).
void check_shape(const pilqr_bt_shape &s, const std::string &what, bool allow_plane,
                 int32_t num_materials) {
  if (s.material < 0 || s.material > num_materials)
    fail(PILQR_BT_ERR_RANGE, what + ".material " + std::to_string(s.material) +
                                 " out of range (0 or 1 ... " + std::to_string(num_materials) +
                                 ")");
  switch (s.kind) {
    case PILQR_BT_BOX:
      for (int k = 0; k < 3; ++k) positive(s.size[k], index_name(what + ".size", k));
      break;
    case PILQR_BT_SPHERE:
      positive(s.size[0], what + ".size[0] (radius)");
      break;
    case PILQR_BT_CAPSULE:
    case PILQR_BT_CYLINDER:
      positive(s.size[0], what + ".size[0] (radius)");
      positive(s.size[1], what + ".size[1] (half length)");
      break;
    case PILQR_BT_PLANE:
      if (!allow_plane) fail(PILQR_BT_ERR_INVALID, what + ": a plane can only be static");
      break;
    default:
      fail(PILQR_BT_ERR_INVALID, what + ".kind " + std::to_string(s.kind) + " is not a shape kind");
  }
  vec(s.position, what + ".position");
  quat(s.orientation, what + ".orientation");
}

btTransform shape_pose(const pilqr_bt_shape &s) {
  return btTransform(btQuaternion(s.orientation[0], s.orientation[1], s.orientation[2],
                                  s.orientation[3]),
                     btVector3(s.position[0], s.position[1], s.position[2]));
}

}  // namespace

struct pilqr_bt_world {
  pilqr_bt_world_desc desc{};
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<CollisionBitsFilter> filter;
  std::unique_ptr<btDantzigSolver> lcp;
  std::unique_ptr<CorrectedMlcpSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;
  std::vector<Multibody> multibodies;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<btRigidBody *> statics;
  std::vector<pilqr_bt_material_pair> material_pairs;
  std::vector<std::unique_ptr<ObjectMaterials>> object_materials;

  pilqr_bt_world() = default;
  pilqr_bt_world(const pilqr_bt_world &) = delete;
  pilqr_bt_world &operator=(const pilqr_bt_world &) = delete;

  // Removes every object from the world before deleting it, then the world's parts in reverse
  // order of construction.
  ~pilqr_bt_world() {
    for (Multibody &m : multibodies) {
      for (btMultiBodyConstraint *c : m.constraints) {
        if (world) world->removeMultiBodyConstraint(c);
        delete c;
      }
      for (btMultiBodyLinkCollider *col : m.colliders) {
        if (world) world->removeCollisionObject(col);
        delete col;
      }
      if (m.body != nullptr) {
        if (world) world->removeMultiBody(m.body);
        delete m.body;
      }
    }
    for (btRigidBody *r : statics) {
      if (world) world->removeRigidBody(r);
      delete r;
    }
    multibodies.clear();
    statics.clear();
    object_materials.clear();
    world.reset();
    solver.reset();
    lcp.reset();
    broadphase.reset();
    filter.reset();
    dispatcher.reset();
    config.reset();
    shapes.clear();
  }

  Multibody &multibody(int32_t i) {
    if (i < 0 || static_cast<size_t>(i) >= multibodies.size())
      fail(PILQR_BT_ERR_RANGE, "multibody index " + std::to_string(i) +
                                   " out of range (the world has " +
                                   std::to_string(multibodies.size()) + ")");
    return multibodies[static_cast<size_t>(i)];
  }
  const Multibody &multibody(int32_t i) const {
    return const_cast<pilqr_bt_world *>(this)->multibody(i);
  }

  // A collision shape owned by the world, Bullet's kind for the description.
  btCollisionShape *make_shape(const pilqr_bt_shape &s) {
    std::unique_ptr<btCollisionShape> shape;
    switch (s.kind) {
      case PILQR_BT_BOX:
        // btBoxShape keeps its outer size when the margin changes (the margin is taken inside).
        shape = std::make_unique<btBoxShape>(btVector3(s.size[0], s.size[1], s.size[2]));
        shape->setMargin(desc.shape_margin);
        break;
      case PILQR_BT_SPHERE:
        shape = std::make_unique<btSphereShape>(s.size[0]);
        break;
      case PILQR_BT_CAPSULE:
        shape = std::make_unique<btCapsuleShapeZ>(s.size[0], 2 * s.size[1]);
        break;
      case PILQR_BT_CYLINDER:
        shape = std::make_unique<btCylinderShapeZ>(btVector3(s.size[0], s.size[0], s.size[1]));
        shape->setMargin(desc.shape_margin);
        break;
      default:  // PILQR_BT_PLANE (checked by the caller)
        shape = std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), 0);
        shape->setMargin(desc.shape_margin);
        break;
    }
    shapes.push_back(std::move(shape));
    return shapes.back().get();
  }

  // Gives o the materials of its shapes (one per compound child) when any has one: the contact
  // callback then combines them.
  void set_materials(btCollisionObject *o, const pilqr_bt_shape *shapes, int32_t n) {
    auto m = std::make_unique<ObjectMaterials>();
    m->pairs = &material_pairs;
    m->num_materials = static_cast<size_t>(desc.num_materials);
    bool any = false;
    for (int32_t i = 0; i < n; ++i) {
      m->child.push_back(shapes[i].material);
      any = any || shapes[i].material > 0;
    }
    if (!any) return;
    // Owned by the world before the object refers to it (push_back may throw).
    object_materials.push_back(std::move(m));
    o->setUserPointer(object_materials.back().get());
    o->setCollisionFlags(o->getCollisionFlags() | btCollisionObject::CF_CUSTOM_MATERIAL_CALLBACK);
  }
};

namespace {

void check_count(const Multibody &m, int32_t n) {
  if (n != m.body->getNumLinks())
    fail(PILQR_BT_ERR_RANGE, "n = " + std::to_string(n) + " but the multibody has " +
                                 std::to_string(m.body->getNumLinks()) + " joints");
}

void surface(btCollisionObject *o, const pilqr_bt_world_desc &d) {
  o->setFriction(std::sqrt(d.friction));
  o->setRestitution(std::sqrt(d.restitution));
  o->setRollingFriction(0);
  o->setSpinningFriction(0);
}

}  // namespace

extern "C" {

int32_t pilqr_bt_scalar_size(void) { return static_cast<int32_t>(sizeof(btScalar)); }

const char *pilqr_bt_last_error(void) { return t_last_error.c_str(); }

pilqr_bt_status pilqr_bt_world_create(const pilqr_bt_world_desc *desc, pilqr_bt_world **out) {
  return guarded("pilqr_bt_world_create", [&] {
    need(out, "out");
    *out = nullptr;
    need(desc, "desc");
    vec(desc->gravity, "gravity");
    positive(desc->h, "h");
    unit_interval(desc->limit_erp, "limit_erp");
    unit_interval(desc->contact_erp, "contact_erp");
    non_negative(desc->contact_cfm, "contact_cfm");
    non_negative(desc->friction, "friction");
    unit_interval(desc->restitution, "restitution");
    positive(desc->shape_margin, "shape_margin");
    const int32_t nm = desc->num_materials;
    if (nm < 0 || nm > kMaxMaterials)
      fail(PILQR_BT_ERR_INVALID, "num_materials " + std::to_string(nm) + " must be in 0 ... " +
                                     std::to_string(kMaxMaterials));
    if (nm > 0) need(desc->material_pairs, "material_pairs");
    const size_t num_pairs = static_cast<size_t>(nm) * static_cast<size_t>(nm);
    for (size_t k = 0; k < num_pairs; ++k) {
      const pilqr_bt_material_pair &pair = desc->material_pairs[k];
      const std::string p = "material_pairs[" + std::to_string(k) + "]";
      non_negative(pair.friction, p + ".friction");
      unit_interval(pair.restitution, p + ".restitution");
    }
    std::call_once(g_contact_callback_once, [] { gContactAddedCallback = combine_materials; });
    std::lock_guard<std::mutex> lock(g_mutex);
    auto w = std::make_unique<pilqr_bt_world>();
    w->desc = *desc;
    w->material_pairs.assign(desc->material_pairs, desc->material_pairs + num_pairs);
    w->desc.material_pairs = w->material_pairs.data();
    // Small pools: the defaults (4096 manifolds and algorithms) make creating a world cost about a
    // millisecond of memset, and a reset recreates the world; Bullet allocates from the heap
    // beyond a pool.
    btDefaultCollisionConstructionInfo pools;
    pools.m_defaultMaxPersistentManifoldPoolSize = 64;
    pools.m_defaultMaxCollisionAlgorithmPoolSize = 64;
    w->config = std::make_unique<btDefaultCollisionConfiguration>(pools);
    // A full contact manifold from the first touch (a resting box gets its corners at once,
    // rather than one point per step as the manifold fills): perturbed re-runs of the convex
    // and plane-convex algorithms.
    w->config->setConvexConvexMultipointIterations();
    w->config->setPlaneConvexMultipointIterations();
    w->dispatcher = std::make_unique<btCollisionDispatcher>(w->config.get());
    w->broadphase = std::make_unique<btDbvtBroadphase>();
    w->filter = std::make_unique<CollisionBitsFilter>();
    w->broadphase->getOverlappingPairCache()->setOverlapFilterCallback(w->filter.get());
    w->lcp = std::make_unique<SerialDantzigSolver>();
    w->solver = std::make_unique<CorrectedMlcpSolver>(w->lcp.get());
    w->world = std::make_unique<btMultiBodyDynamicsWorld>(w->dispatcher.get(), w->broadphase.get(),
                                                         w->solver.get(), w->config.get());
    w->world->setGravity(btVector3(desc->gravity[0], desc->gravity[1], desc->gravity[2]));
    btContactSolverInfo &info = w->world->getSolverInfo();
    info.m_erp2 = desc->contact_erp;  // contacts
    info.m_globalCfm = desc->contact_cfm;
    info.m_frictionERP = 0;
    info.m_frictionCFM = desc->contact_cfm;  // regularises friction rows as the normal ones
    info.m_splitImpulse = false;
    info.m_numIterations = 100;  // only for Bullet's fallback to projected Gauss-Seidel
    info.m_solverMode &= ~SOLVER_USE_WARMSTARTING;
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

pilqr_bt_status pilqr_bt_add_multibody(pilqr_bt_world *world, const pilqr_bt_multibody_desc *desc,
                                       int32_t *out_index) {
  return guarded("pilqr_bt_add_multibody", [&] {
    need(world, "world");
    need(desc, "desc");
    need(out_index, "out_index");
    const int32_t n = desc->num_links;
    if (n < 1)
      fail(PILQR_BT_ERR_INVALID, "num_links must be at least 1 (got " + std::to_string(n) + ")");
    need(desc->links, "desc->links");
    // Validate everything before touching Bullet.
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      const std::string p = index_name("links", i);
      if (l.parent < -1 || l.parent >= i)
        fail(PILQR_BT_ERR_RANGE, p + ".parent " + std::to_string(l.parent) +
                                     " out of range (must be -1 or a link before it)");
      if (l.joint != PILQR_BT_REVOLUTE && l.joint != PILQR_BT_PRISMATIC)
        fail(PILQR_BT_ERR_INVALID, p + ".joint " + std::to_string(l.joint) + " is not a joint kind");
      positive(l.mass, p + ".mass");
      for (int k = 0; k < 3; ++k) positive(l.inertia[k], index_name(p + ".inertia", k));
      quat(l.rot_parent_to_this, p + ".rot_parent_to_this");
      unit(l.axis, p + ".axis");
      vec(l.parent_com_to_pivot, p + ".parent_com_to_pivot");
      vec(l.pivot_to_com, p + ".pivot_to_com");
      vec(l.gravcomp_force, p + ".gravcomp_force");
      vec(l.gravcomp_point, p + ".gravcomp_point");
      non_negative(l.damping, p + ".damping");
      non_negative(l.armature, p + ".armature");
      if (l.limited != 0) {
        finite(l.lower, p + ".lower");
        finite(l.upper, p + ".upper");
        if (!(l.lower <= l.upper))
          fail(PILQR_BT_ERR_INVALID, p + ": lower " + fmt(l.lower) + " exceeds upper " + fmt(l.upper));
      }
      if (l.num_shapes < 0)
        fail(PILQR_BT_ERR_INVALID, p + ".num_shapes is negative");
      if (l.num_shapes > 0) need(l.shapes, (p + ".shapes").c_str());
      for (int32_t s = 0; s < l.num_shapes; ++s)
        check_shape(l.shapes[s], index_name(p + ".shapes", s), false, world->desc.num_materials);
    }
    const pilqr_bt_world_desc &wd = world->desc;
    std::lock_guard<std::mutex> lock(g_mutex);
    // Fixed base at the world origin: its mass and inertia do not enter the dynamics.
    std::unique_ptr<btMultiBody> mb(
        new btMultiBody(n, 1.0, btVector3(1, 1, 1), /*fixedBase=*/true, /*canSleep=*/false));
    mb->setBasePos(btVector3(0, 0, 0));
    mb->setWorldToBaseRot(btQuaternion(0, 0, 0, 1));
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      const btVector3 inertia(l.inertia[0], l.inertia[1], l.inertia[2]);
      const btQuaternion rot(l.rot_parent_to_this[0], l.rot_parent_to_this[1],
                             l.rot_parent_to_this[2], l.rot_parent_to_this[3]);
      const btVector3 axis = unit(l.axis, "axis");
      const btVector3 to_pivot(l.parent_com_to_pivot[0], l.parent_com_to_pivot[1],
                               l.parent_com_to_pivot[2]);
      const btVector3 to_com(l.pivot_to_com[0], l.pivot_to_com[1], l.pivot_to_com[2]);
      if (l.joint == PILQR_BT_REVOLUTE)
        mb->setupRevolute(i, l.mass, inertia, l.parent, rot, axis, to_pivot, to_com,
                          /*disableParentCollision=*/true);
      else
        mb->setupPrismatic(i, l.mass, inertia, l.parent, rot, axis, to_pivot, to_com,
                           /*disableParentCollision=*/true);
    }
    mb->finalizeMultiDof();
    mb->setLinearDamping(0);
    mb->setAngularDamping(0);
    mb->setCanSleep(false);
    mb->setMaxCoordinateVelocity(kMaxCoordinateVelocity);
    mb->setHasSelfCollision(true);
    // From here on the multibody is in the world: register it first so that the world's
    // destructor removes and deletes whatever was added if a later call throws.
    world->multibodies.emplace_back();
    Multibody &added = world->multibodies.back();
    added.body = mb.release();
    added.torque.assign(static_cast<size_t>(n), 0.0);
    added.explicit_damping.assign(static_cast<size_t>(n), 0.0);
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      added.gravcomp_force.push_back(vec(l.gravcomp_force, "gravcomp_force"));
      added.gravcomp_point.push_back(vec(l.gravcomp_point, "gravcomp_point"));
    }
    world->world->addMultiBody(added.body);
    std::vector<JointSpaceRows::Joint> rows;
    for (int32_t i = 0; i < n; ++i) {
      const pilqr_bt_link &l = desc->links[i];
      auto *compound = new btCompoundShape(/*enableDynamicAabbTree=*/false, l.num_shapes);
      world->shapes.emplace_back(compound);
      for (int32_t s = 0; s < l.num_shapes; ++s)
        compound->addChildShape(shape_pose(l.shapes[s]), world->make_shape(l.shapes[s]));
      if (l.num_shapes == 0) {
        // Bullet solves a multibody's constraints only when its links have colliders.
        pilqr_bt_shape dot{PILQR_BT_SPHERE, {1e-3, 0, 0}, {0, 0, 0}, {0, 0, 0, 1}, 0};
        compound->addChildShape(shape_pose(dot), world->make_shape(dot));
      }
      auto *col = new btMultiBodyLinkCollider(added.body, i);
      added.colliders.push_back(col);
      col->setCollisionShape(compound);
      col->setActivationState(DISABLE_DEACTIVATION);
      surface(col, wd);
      world->set_materials(col, l.shapes, l.num_shapes);
      const bool touches = l.num_shapes > 0;
      set_bits(col, touches ? l.contype : 0, touches ? l.conaffinity : 0);
      world->world->addCollisionObject(col, btBroadphaseProxy::DefaultFilter,
                                       btBroadphaseProxy::AllFilter);
      added.body->getLink(i).m_collider = col;
      const int dof = added.body->getLink(i).m_dofOffset;
      const double implicit = wd.implicit_damping != 0 ? l.damping : 0.0;
      added.explicit_damping[static_cast<size_t>(i)] = l.damping - implicit;
      const JointSpaceRows::Joint joint{dof,          l.armature, implicit, l.limited != 0,
                                        l.lower, l.upper};
      if (JointSpaceRows::needs_rows(joint)) rows.push_back(joint);
    }
    if (!rows.empty()) {
      added.rows = new JointSpaceRows(added.body, std::move(rows), wd.h, wd.limit_erp);
      added.constraints.push_back(added.rows);
      world->world->addMultiBodyConstraint(added.rows);
    }
    update_colliders(added.body);
    *out_index = static_cast<int32_t>(world->multibodies.size() - 1);
  });
}

pilqr_bt_status pilqr_bt_add_static(pilqr_bt_world *world, const pilqr_bt_shape *shape,
                                    uint32_t contype, uint32_t conaffinity) {
  return guarded("pilqr_bt_add_static", [&] {
    need(world, "world");
    need(shape, "shape");
    check_shape(*shape, "shape", true, world->desc.num_materials);
    std::lock_guard<std::mutex> lock(g_mutex);
    btCollisionShape *s = world->make_shape(*shape);
    btRigidBody::btRigidBodyConstructionInfo info(0, nullptr, s, btVector3(0, 0, 0));
    info.m_startWorldTransform = shape_pose(*shape);
    auto *body = new btRigidBody(info);
    world->statics.push_back(body);
    surface(body, world->desc);
    world->set_materials(body, shape, 1);
    set_bits(body, contype, conaffinity);
    world->world->addRigidBody(body, btBroadphaseProxy::StaticFilter, btBroadphaseProxy::AllFilter);
  });
}

pilqr_bt_status pilqr_bt_set_joint_torques(pilqr_bt_world *world, int32_t multibody,
                                           const double *tau, int32_t n) {
  return guarded("pilqr_bt_set_joint_torques", [&] {
    need(world, "world");
    Multibody &m = world->multibody(multibody);
    check_count(m, n);
    need(tau, "tau");
    // The message is built only on a failure: this runs every physics step.
    for (int32_t i = 0; i < n; ++i)
      if (!std::isfinite(tau[i])) finite(tau[i], index_name("tau", i));
    for (int32_t i = 0; i < n; ++i) m.torque[static_cast<size_t>(i)] = tau[i];
  });
}

pilqr_bt_status pilqr_bt_step(pilqr_bt_world *world) {
  return guarded("pilqr_bt_step", [&] {
    need(world, "world");
    for (Multibody &m : world->multibodies) {
      btMultiBody *mb = m.body;
      mb->clearForcesAndTorques();
      for (int i = 0; i < mb->getNumLinks(); ++i) {
        const size_t k = static_cast<size_t>(i);
        mb->addJointTorque(i, m.torque[k] - m.explicit_damping[k] * mb->getJointVel(i));
        const btVector3 &f = m.gravcomp_force[k];
        if (f.isZero()) continue;
        // Against Bullet's own m g (added by stepSimulation), -m g (gravcomp 1) cancels exactly.
        mb->addLinkForce(i, f);
        const btVector3 &p = m.gravcomp_point[k];
        if (!p.isZero())
          mb->addLinkTorque(i, (m.colliders[k]->getWorldTransform().getBasis() * p).cross(f));
      }
      if (m.rows != nullptr) m.rows->record_state();
    }
    // Exactly one step of h: no sub-stepping at 60 Hz, no interpolation.
    const int steps = world->world->stepSimulation(world->desc.h, 0, world->desc.h);
    for (Multibody &m : world->multibodies) {
      m.body->clearForcesAndTorques();
      for (double &t : m.torque) t = 0;
    }
    if (steps != 1)
      fail(PILQR_BT_ERR_INTERNAL, "stepSimulation took " + std::to_string(steps) + " steps, not 1");
    for (size_t b = 0; b < world->multibodies.size(); ++b) {
      const btMultiBody *mb = world->multibodies[b].body;
      for (int i = 0; i < mb->getNumLinks(); ++i)
        if (!std::isfinite(mb->getJointPos(i)) || !std::isfinite(mb->getJointVel(i)))
          fail(PILQR_BT_ERR_INTERNAL, "the simulation diverged (multibody " + std::to_string(b) +
                                          ", joint " + std::to_string(i) + " is not finite)");
    }
  });
}

pilqr_bt_status pilqr_bt_get_joint_state(const pilqr_bt_world *world, int32_t multibody,
                                         double *q, double *qd, int32_t n) {
  return guarded("pilqr_bt_get_joint_state", [&] {
    need(world, "world");
    const Multibody &m = world->multibody(multibody);
    check_count(m, n);
    for (int32_t i = 0; i < n; ++i) {
      if (q != nullptr) q[i] = m.body->getJointPos(i);
      if (qd != nullptr) qd[i] = m.body->getJointVel(i);
    }
  });
}

pilqr_bt_status pilqr_bt_set_joint_state(pilqr_bt_world *world, int32_t multibody,
                                         const double *q, const double *qd, int32_t n) {
  return guarded("pilqr_bt_set_joint_state", [&] {
    need(world, "world");
    Multibody &m = world->multibody(multibody);
    check_count(m, n);
    need(q, "q");
    need(qd, "qd");
    for (int32_t i = 0; i < n; ++i) {
      if (!std::isfinite(q[i])) finite(q[i], index_name("q", i));
      if (!std::isfinite(qd[i])) finite(qd[i], index_name("qd", i));
    }
    for (int32_t i = 0; i < n; ++i) {
      m.body->setJointPos(i, q[i]);
      m.body->setJointVel(i, qd[i]);
    }
    update_colliders(m.body);
  });
}

pilqr_bt_status pilqr_bt_get_link_pose(const pilqr_bt_world *world, int32_t multibody,
                                       int32_t link, double *position, double *orientation) {
  return guarded("pilqr_bt_get_link_pose", [&] {
    need(world, "world");
    const Multibody &m = world->multibody(multibody);
    if (link < 0 || link >= m.body->getNumLinks())
      fail(PILQR_BT_ERR_RANGE, "link " + std::to_string(link) + " out of range (the multibody has " +
                                   std::to_string(m.body->getNumLinks()) + " links)");
    const btTransform &t = m.colliders[static_cast<size_t>(link)]->getWorldTransform();
    if (position != nullptr)
      for (int k = 0; k < 3; ++k) position[k] = t.getOrigin()[k];
    if (orientation != nullptr) {
      const btQuaternion r = t.getRotation();
      orientation[0] = r.x();
      orientation[1] = r.y();
      orientation[2] = r.z();
      orientation[3] = r.w();
    }
  });
}

pilqr_bt_status pilqr_bt_contact_count(const pilqr_bt_world *world, double margin,
                                       int32_t *out_count) {
  return guarded("pilqr_bt_contact_count", [&] {
    need(world, "world");
    need(out_count, "out_count");
    finite(margin, "margin");
    btCollisionDispatcher *d = world->dispatcher.get();
    int32_t total = 0;
    for (int i = 0; i < d->getNumManifolds(); ++i) {
      const btPersistentManifold *pm = d->getManifoldByIndexInternal(i);
      for (int c = 0; c < pm->getNumContacts(); ++c)
        if (pm->getContactPoint(c).getDistance() <= margin) ++total;
    }
    *out_count = total;
  });
}

pilqr_bt_status pilqr_bt_solver_fallbacks(const pilqr_bt_world *world, int32_t *out_count) {
  return guarded("pilqr_bt_solver_fallbacks", [&] {
    need(world, "world");
    need(out_count, "out_count");
    *out_count = world->solver->getNumFallbacks();
  });
}

}  // extern "C"
