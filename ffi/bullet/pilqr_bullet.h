/* pilqr_bullet.h: a small C ABI over Bullet 3.24 (btMultiBody, double precision: Debian's
 * bullet-float64). Compiled by vendor-sys/bullet-sys (build.rs) and bound by bindgen from this
 * header. See docs/engines.md sections 2 and 3.4 for the design.
 *
 * A world holds fixed-base btMultiBody trees of revolute and prismatic links (each link one
 * compound collider) and static shapes. Every joint with armature or damping gets one row of a
 * joint-space constraint, (M + A)(qd+ - qd) = h (tau - c qd+ - bias) for implicit damping, a
 * limited joint about to pass a bound a hard unilateral row, and these rows and the contacts are
 * solved together as one LCP by Bullet's Dantzig MLCP solver with the shim's corrected matrix
 * (per-row constraint mixing, every cross term).
 *
 * Conventions: every entry point returns a pilqr_bt_status; on an error the message is read by
 * pilqr_bt_last_error() on the same thread. No C++ exception crosses this ABI. Vectors are
 * x, y, z; quaternions x, y, z, w (Hamilton, normalised). Units SI. Joint torques set for a step
 * are cleared by it. Creation, addition and destruction are serialised by a process-wide mutex,
 * and so is the Dantzig LCP solve inside a step (Bullet keeps its failure flag in a global);
 * the rest of stepping and reading takes no lock. Distinct worlds may be used on distinct
 * threads, but one world must not be used by two threads at once. */
#ifndef PILQR_BULLET_H
#define PILQR_BULLET_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Status code of every entry point (0 is success). */
typedef enum pilqr_bt_status {
  /** Success. */
  PILQR_BT_OK = 0,
  /** A required pointer (world, description, output) was null. */
  PILQR_BT_ERR_NULL = 1,
  /** An argument was invalid (non-positive mass, non-finite value, bad size, ...). */
  PILQR_BT_ERR_INVALID = 2,
  /** An index (multibody, link, parent, joint count) was out of range. */
  PILQR_BT_ERR_RANGE = 3,
  /** Bullet threw a C++ exception, allocation failed or the simulation diverged; the message
   * says which. */
  PILQR_BT_ERR_INTERNAL = 4
} pilqr_bt_status;

/** The kind of a pilqr_bt_shape. */
typedef enum pilqr_bt_shape_kind {
  /** A box; size = half extents. */
  PILQR_BT_BOX = 0,
  /** A sphere; size[0] = radius. */
  PILQR_BT_SPHERE = 1,
  /** A capsule along its frame's z; size[0] = radius, size[1] = half length of the cylinder. */
  PILQR_BT_CAPSULE = 2,
  /** A cylinder along its frame's z; size[0] = radius, size[1] = half length. */
  PILQR_BT_CYLINDER = 3,
  /** The half space z <= 0 of its frame (static shapes only). */
  PILQR_BT_PLANE = 4
} pilqr_bt_shape_kind;

/** The kind of a link's joint to its parent. */
typedef enum pilqr_bt_joint_kind {
  /** Rotation about the axis through the pivot, position in rad. */
  PILQR_BT_REVOLUTE = 0,
  /** Translation along the axis, position in m. */
  PILQR_BT_PRISMATIC = 1
} pilqr_bt_joint_kind;

/** An opaque world: owns Bullet's collision configuration, dispatcher, broadphase, solver,
 * dynamics world and every object added to it. */
typedef struct pilqr_bt_world pilqr_bt_world;

/** The friction and restitution of contacts between two materials: one entry of the table in
 * pilqr_bt_world_desc. */
typedef struct pilqr_bt_material_pair {
  /** Non-zero: contacts between shapes of these two materials take the values below; zero: they
   * keep the world's friction and restitution, combined as for shapes without a material. */
  int32_t set;
  /** Coulomb friction coefficient of the contact (non-negative; 0: frictionless). */
  double friction;
  /** Restitution of the contact, in [0, 1]. */
  double restitution;
} pilqr_bt_material_pair;

/** World-wide settings. */
typedef struct pilqr_bt_world_desc {
  /** Gravity acceleration, world frame. */
  double gravity[3];
  /** Physics step h (positive). */
  double h;
  /** Error reduction of a joint beyond its limit (after a reset there), per step, in [0, 1]. */
  double limit_erp;
  /** Error reduction of contact rows, in [0, 1]. */
  double contact_erp;
  /** Constraint mixing of contact rows, normal and friction (non-negative): a normal row reads
   * J v+ + (cfm / h) lambda = erp depth / h, lambda an impulse. */
  double contact_cfm;
  /** Coulomb friction coefficient of every contact (0: frictionless); the shim gives each object
   * its square root, as Bullet multiplies the two. */
  double friction;
  /** Restitution of every contact, in [0, 1] (square root per object, as for friction). */
  double restitution;
  /** Collision margin of boxes and cylinders (inside their outer size), positive. */
  double shape_margin;
  /** Non-zero: joint damping is implicit, inside the joint-space rows (damps qd+); zero: it is
   * the explicit torque -c qd at the start of the step. */
  int32_t implicit_damping;
  /** Per-shape materials (pilqr_bt_shape.material): num_materials * num_materials entries, the
   * one of materials a and b (1-based) at (a - 1) * num_materials + (b - 1); copied by
   * pilqr_bt_world_create. A contact between two shapes that both have a material takes its
   * friction and restitution from their entry (when set) instead of the world's. May be null
   * when num_materials is 0. */
  const pilqr_bt_material_pair *material_pairs;
  /** Number of materials (non-negative). */
  int32_t num_materials;
} pilqr_bt_world_desc;

/** A collision primitive placed in its owner's frame (a link's frame, or the world). */
typedef struct pilqr_bt_shape {
  /** A pilqr_bt_shape_kind. */
  int32_t kind;
  /** Dimensions, see pilqr_bt_shape_kind; unused entries are ignored. */
  double size[3];
  /** Position of the shape frame in the owner frame. */
  double position[3];
  /** Orientation of the shape frame in the owner frame (x, y, z, w). */
  double orientation[4];
  /** The shape's material, 1 ... num_materials of the world (see pilqr_bt_world_desc), or 0 for
   * none: contacts then use the world's friction and restitution. */
  int32_t material;
} pilqr_bt_shape;

/** One link of a fixed-base tree, in Bullet's terms: its frame is centred on its centre of mass
 * with the principal axes of its inertia. */
typedef struct pilqr_bt_link {
  /** Index of the parent link, -1 for the fixed base (the world frame); less than this link's. */
  int32_t parent;
  /** A pilqr_bt_joint_kind. */
  int32_t joint;
  /** Mass in kg, positive. */
  double mass;
  /** Principal moments of inertia about the COM along the link axes, positive. */
  double inertia[3];
  /** At q = 0: the rotation taking parent-frame coordinates to this frame's (x, y, z, w). */
  double rot_parent_to_this[4];
  /** Joint axis in this link's frame (normalised by the shim; must be non-zero). */
  double axis[3];
  /** From the parent's COM (the world origin for parent -1) to the joint pivot, parent frame. */
  double parent_com_to_pivot[3];
  /** From the joint pivot to this link's COM at q = 0, this link's frame. */
  double pivot_to_com[3];
  /** Viscous joint damping c (N m s/rad or N s/m, non-negative). */
  double damping;
  /** Armature J_a added to the joint's diagonal of the joint-space mass matrix (non-negative). */
  double armature;
  /** Non-zero: the joint is limited to [lower, upper]: a step that would pass a bound ends on it. */
  int32_t limited;
  /** Lower limit (rad or m). */
  double lower;
  /** Upper limit (rad or m), at least lower. */
  double upper;
  /** The link's collision shapes in its frame (none: a collider that touches nothing). */
  const pilqr_bt_shape *shapes;
  /** Number of shapes. */
  int32_t num_shapes;
  /** Collision bits the link has (MuJoCo contype). */
  uint32_t contype;
  /** Collision bits the link accepts (MuJoCo conaffinity): two objects may touch when
   * contype1 & conaffinity2 or contype2 & conaffinity1 is non-zero. */
  uint32_t conaffinity;
  /** A constant world-frame force added to the link every step (gravity compensation: minus the
   * compensated share of the link's weight), acting at gravcomp_point. */
  double gravcomp_force[3];
  /** Where gravcomp_force acts: from the link's COM, in this link's frame (zero: at the COM). */
  double gravcomp_point[3];
} pilqr_bt_link;

/** A fixed-base btMultiBody tree. */
typedef struct pilqr_bt_multibody_desc {
  /** The links, parents before children. */
  const pilqr_bt_link *links;
  /** Number of links, at least 1. */
  int32_t num_links;
} pilqr_bt_multibody_desc;

/** sizeof(btScalar) in the compiled shim (8: double precision). */
int32_t pilqr_bt_scalar_size(void);

/** The last error message of this thread (empty after a success); valid until the next call on
 * this thread. Never null. */
const char *pilqr_bt_last_error(void);

/** Creates an empty world into out. */
pilqr_bt_status pilqr_bt_world_create(const pilqr_bt_world_desc *desc, pilqr_bt_world **out);

/** Destroys a world and everything in it; null is a no-op. The handle is invalid afterwards. */
pilqr_bt_status pilqr_bt_world_destroy(pilqr_bt_world *world);

/** Adds a fixed-base tree at rest at q = 0; writes its index (0, 1, ...) to out_index. */
pilqr_bt_status pilqr_bt_add_multibody(pilqr_bt_world *world, const pilqr_bt_multibody_desc *desc,
                                       int32_t *out_index);

/** Adds a static shape placed in the world frame, with its collision bits. */
pilqr_bt_status pilqr_bt_add_static(pilqr_bt_world *world, const pilqr_bt_shape *shape,
                                    uint32_t contype, uint32_t conaffinity);

/** Sets the joint torques (forces) of a multibody for the next step (n = its link count). */
pilqr_bt_status pilqr_bt_set_joint_torques(pilqr_bt_world *world, int32_t multibody,
                                           const double *tau, int32_t n);

/** Steps the world exactly once by h (stepSimulation(h, 0, h)). Fails if a joint position or
 * velocity becomes non-finite. */
pilqr_bt_status pilqr_bt_step(pilqr_bt_world *world);

/** Reads the joint positions q and velocities qd (n values each; either may be null). */
pilqr_bt_status pilqr_bt_get_joint_state(const pilqr_bt_world *world, int32_t multibody,
                                         double *q, double *qd, int32_t n);

/** Sets the joint positions q and velocities qd (n values each) and the colliders' poses. */
pilqr_bt_status pilqr_bt_set_joint_state(pilqr_bt_world *world, int32_t multibody,
                                         const double *q, const double *qd, int32_t n);

/** Reads the world pose of a link's frame (its COM frame): position (3) and orientation (4, x, y,
 * z, w); either may be null. */
pilqr_bt_status pilqr_bt_get_link_pose(const pilqr_bt_world *world, int32_t multibody,
                                       int32_t link, double *position, double *orientation);

/** Number of contact points at most margin apart after the last step. */
pilqr_bt_status pilqr_bt_contact_count(const pilqr_bt_world *world, double margin,
                                       int32_t *out_count);

/** Steps whose LCP the Dantzig solver could not solve (Bullet then fell back to projected
 * Gauss-Seidel iterations) since the world was created. */
pilqr_bt_status pilqr_bt_solver_fallbacks(const pilqr_bt_world *world, int32_t *out_count);

#ifdef __cplusplus
}
#endif

#endif /* PILQR_BULLET_H */
