/* pilqr_bullet.h: a small C ABI over Bullet 3.24 (btMultiBody, double precision: Debian's
 * bullet-float64). Compiled by vendor-sys/bullet-sys (build.rs) and bound by bindgen from this
 * header. See docs/engines.md section 2 for the design.
 *
 * Conventions: every entry point returns a pilqr_bt_status; on an error the message is read by
 * pilqr_bt_last_error() on the same thread. No C++ exception crosses this ABI. Vectors are
 * x, y, z; quaternions x, y, z, w. Units SI. Joint torques set for a step are cleared by it.
 * Creation, addition and destruction are serialised by a process-wide mutex; stepping and
 * reading one world take no lock, and distinct worlds may be used on distinct threads, but one
 * world must not be used by two threads at once. */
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
  /** An index (parent link, chain, box, joint count) was out of range. */
  PILQR_BT_ERR_RANGE = 3,
  /** Bullet threw a C++ exception or allocation failed; the message says which. */
  PILQR_BT_ERR_INTERNAL = 4
} pilqr_bt_status;

/** An opaque world: owns Bullet's collision configuration, dispatcher, broadphase, solver,
 * dynamics world and every object added to it. */
typedef struct pilqr_bt_world pilqr_bt_world;

/** One revolute link of a fixed-base chain. */
typedef struct pilqr_bt_link {
  /** Index of the parent link, -1 for the base; must be less than this link's index. */
  int32_t parent;
  /** Mass in kg, positive. */
  double mass;
  /** Principal moments of inertia about the COM, in the link frame, positive. */
  double inertia[3];
  /** Rotation from the parent frame to this link's frame at q = 0 (x, y, z, w; normalised). */
  double rot_parent_to_this[4];
  /** Joint axis in this link's frame (normalised by the shim; must be non-zero). */
  double axis[3];
  /** From the parent's COM (the base origin for parent -1) to the joint pivot, parent frame. */
  double parent_to_joint[3];
  /** From the joint pivot to this link's COM, this link's frame. */
  double joint_to_com[3];
  /** Viscous joint damping c (N m s/rad, non-negative): the shim applies -c qdot each step. */
  double damping;
  /** Radius of the link's sphere collider, centred on its COM (positive). */
  double collider_radius;
  /** Friction coefficient of the collider (Bullet multiplies the two bodies' values). */
  double friction;
  /** Collision filter group and mask of the collider (mask 0: collides with nothing). */
  int32_t group;
  /** See group. */
  int32_t mask;
} pilqr_bt_link;

/** A fixed-base btMultiBody chain of revolute links. */
typedef struct pilqr_bt_chain_desc {
  /** World position of the base origin. */
  double base_position[3];
  /** World orientation of the base (x, y, z, w; normalised). */
  double base_orientation[4];
  /** The links, in order (parents before children). */
  const pilqr_bt_link *links;
  /** Number of links, at least 1. */
  int32_t num_links;
} pilqr_bt_chain_desc;

/** A dynamic box (btRigidBody with a btBoxShape). */
typedef struct pilqr_bt_box_desc {
  /** Half extents (positive). */
  double half_extents[3];
  /** Mass in kg, positive (its inertia is the solid box's). */
  double mass;
  /** World position of the centre. */
  double position[3];
  /** World orientation (x, y, z, w; normalised). */
  double orientation[4];
  /** Friction coefficient. */
  double friction;
  /** Collision margin in m, in [0, 0.002] typically; the outer size stays half_extents. */
  double margin;
  /** Collision filter group. */
  int32_t group;
  /** Collision filter mask. */
  int32_t mask;
} pilqr_bt_box_desc;

/** A static plane n . x = constant (btStaticPlaneShape). */
typedef struct pilqr_bt_plane_desc {
  /** Normal (normalised by the shim; must be non-zero). */
  double normal[3];
  /** Plane constant. */
  double constant;
  /** Friction coefficient. */
  double friction;
  /** Collision margin in m. */
  double margin;
  /** Collision filter group. */
  int32_t group;
  /** Collision filter mask. */
  int32_t mask;
} pilqr_bt_plane_desc;

/** sizeof(btScalar) in the compiled shim (8: double precision). */
int32_t pilqr_bt_scalar_size(void);

/** The last error message of this thread (empty after a success); valid until the next call on
 * this thread. Never null. */
const char *pilqr_bt_last_error(void);

/** Creates a world with gravity (gx, gy, gz) and step h (positive, finite) into out. */
pilqr_bt_status pilqr_bt_world_create(double gx, double gy, double gz, double h,
                                      pilqr_bt_world **out);

/** Destroys a world and everything in it; null is a no-op. The handle is invalid afterwards. */
pilqr_bt_status pilqr_bt_world_destroy(pilqr_bt_world *world);

/** Adds a fixed-base chain; writes its index (0, 1, ...) to out_chain. */
pilqr_bt_status pilqr_bt_add_chain(pilqr_bt_world *world, const pilqr_bt_chain_desc *desc,
                                   int32_t *out_chain);

/** Adds a static plane. */
pilqr_bt_status pilqr_bt_add_plane(pilqr_bt_world *world, const pilqr_bt_plane_desc *desc);

/** Adds a dynamic box; writes its index (0, 1, ...) to out_box. */
pilqr_bt_status pilqr_bt_add_box(pilqr_bt_world *world, const pilqr_bt_box_desc *desc,
                                 int32_t *out_box);

/** Sets the joint torques of chain for the next step (n = its link count; cleared by the step). */
pilqr_bt_status pilqr_bt_set_joint_torques(pilqr_bt_world *world, int32_t chain,
                                           const double *tau, int32_t n);

/** Steps the world exactly once by h: stepSimulation(h, 0, h). */
pilqr_bt_status pilqr_bt_step(pilqr_bt_world *world);

/** Reads the joint positions q and velocities qd (n values each; either may be null). */
pilqr_bt_status pilqr_bt_get_joint_state(const pilqr_bt_world *world, int32_t chain, double *q,
                                         double *qd, int32_t n);

/** Resets the joint positions q and velocities qd (n values each) and the colliders' poses. */
pilqr_bt_status pilqr_bt_set_joint_state(pilqr_bt_world *world, int32_t chain, const double *q,
                                         const double *qd, int32_t n);

/** Reads a box's position, orientation (x, y, z, w), linear and angular velocity (3, 4, 3, 3
 * values; any may be null). */
pilqr_bt_status pilqr_bt_get_box_state(const pilqr_bt_world *world, int32_t box, double *position,
                                       double *orientation, double *linear_velocity,
                                       double *angular_velocity);

/** Number of contact points in the world after the last step. */
pilqr_bt_status pilqr_bt_contact_count(const pilqr_bt_world *world, int32_t *out_count);

#ifdef __cplusplus
}
#endif

#endif /* PILQR_BULLET_H */
