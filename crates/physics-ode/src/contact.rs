//! Contact generation: the near callback `dSpaceCollide` calls for every candidate pair.

use std::ffi::{c_int, c_void};
use std::mem::size_of;
use std::panic::{catch_unwind, AssertUnwindSafe};

use ode_sys::*;
use physics::{ContactParams, Material};

use crate::params::OdeParams;

/// What the near callback needs, handed to `dSpaceCollide` as its data pointer for the
/// duration of one call.
pub(crate) struct Collider {
    world: dWorldID,
    group: dJointGroupID,
    /// The surface of every contact but its friction and restitution (soft ERP and CFM).
    base: dSurfaceParameters,
    /// The minimum incoming speed of a bouncing contact, `OdeParams::bounce_velocity`.
    bounce_velocity: f64,
    /// Each geom's material ([`ContactParams::geom_material`]), indexed by the number its
    /// `dGeomSetData` holds.
    materials: Vec<Material>,
    /// The scene's material, for a geom without one (never: every geom has its index).
    scene_material: Material,
    /// Scratch for `dCollide`: `contact.max_contacts` entries (at least 1).
    buf: Vec<dContact>,
    /// Contacts created since the counter was last cleared.
    pub(crate) count: usize,
    /// Set if the callback ever caught a panic (a bug): the step then fails.
    pub(crate) panicked: bool,
}

impl Collider {
    /// The contact surface of docs/tasks.md §0.6-4: soft ERP `contact.erp(h)` and CFM
    /// `params.contact_cfm`; friction and restitution per pair from the geoms' `materials`
    /// (see [`Collider::surface`]).
    pub(crate) fn new(
        world: dWorldID,
        group: dJointGroupID,
        contact: &ContactParams,
        params: &OdeParams,
        h: f64,
        materials: Vec<Material>,
    ) -> Self {
        let base = dSurfaceParameters {
            mode: (dContactSoftERP | dContactSoftCFM) as c_int,
            soft_erp: contact.erp(h),
            soft_cfm: params.contact_cfm,
            ..Default::default()
        };
        Self {
            world,
            group,
            base,
            bounce_velocity: params.bounce_velocity,
            materials,
            scene_material: contact.scene_material(),
            buf: vec![dContact::default(); contact.max_contacts.max(1)],
            count: 0,
            panicked: false,
        }
    }

    /// The surface of a contact of material `m` (a pair's, [`Material::combine`]):
    /// frictionless (`mu = 0`: a single normal row) when `m.friction` is 0, else the friction
    /// force bounded by `mu · normal force` (`dContactApprox1`; without it ODE would read `mu`
    /// as a force limit in N); restitution as `dContactBounce` above the bounce velocity when
    /// positive.
    fn surface(&self, m: Material) -> dSurfaceParameters {
        let mut surface = self.base;
        if m.friction > 0.0 {
            surface.mode |= dContactApprox1 as c_int;
            surface.mu = m.friction;
        }
        if m.restitution > 0.0 {
            surface.mode |= dContactBounce as c_int;
            surface.bounce = m.restitution;
            surface.bounce_vel = self.bounce_velocity;
        }
        surface
    }

    /// The material of geom `g`, by the index its data pointer holds.
    ///
    /// # Safety
    /// `g` is a live geom.
    unsafe fn material(&self, g: dGeomID) -> Material {
        // SAFETY: the caller's contract; the data is an index, never dereferenced.
        let index = unsafe { dGeomGetData(g) }.addr();
        self.materials
            .get(index)
            .copied()
            .unwrap_or(self.scene_material)
    }
}

/// ODE's near callback. Never unwinds: the body is infallible by construction (no indexing,
/// no allocation), and a panic would still be caught and recorded in `Collider::panicked`.
///
/// # Safety
/// `data` is the `*mut Collider` of the world whose space is being collided, exclusively
/// borrowed for the duration of `dSpaceCollide`; `o1`, `o2` are geoms of that space.
pub(crate) unsafe extern "C" fn near_callback(data: *mut c_void, o1: dGeomID, o2: dGeomID) {
    let ctx = data.cast::<Collider>();
    let caught = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the function's contract: `ctx` is valid and not aliased during the call.
        unsafe { collide_pair(&mut *ctx, o1, o2) }
    }));
    if caught.is_err() {
        // SAFETY: as above; the closure's borrow has ended.
        unsafe { (*ctx).panicked = true };
    }
}

/// Contacts between `o1` and `o2`: none for two static geoms, geoms of one body or bodies
/// connected by a (non-contact) joint; otherwise up to `buf.len()` contact joints.
///
/// # Safety
/// `o1`, `o2` are live geoms of a space whose bodies live in `ctx.world`; this thread has
/// ODE data.
unsafe fn collide_pair(ctx: &mut Collider, o1: dGeomID, o2: dGeomID) {
    // SAFETY: the geoms and their bodies are live (contract); the contact buffer
    // holds `buf.len()` entries of stride `size_of::<dContact>()`, and dCollide writes at most
    // `buf.len()` of them (the flags' low 16 bits; the length is at most 0xffff, checked at
    // build); contact joints go into the world's contact group, emptied after every step.
    unsafe {
        let b1 = dGeomGetBody(o1);
        let b2 = dGeomGetBody(o2);
        if b1 == b2 {
            // Two static geoms (both null), or two geoms of one (possibly welded) body.
            return;
        }
        // dAreConnectedExcluding asserts a non-null first body; a body jointed to the world
        // does collide with static geometry (the world is not a body here, as in MuJoCo).
        if !b1.is_null()
            && !b2.is_null()
            && dAreConnectedExcluding(b1, b2, dJointTypeContact as c_int) != 0
        {
            return;
        }
        let buf = ctx.buf.as_mut_ptr();
        let n = dCollide(
            o1,
            o2,
            ctx.buf.len() as c_int,
            std::ptr::addr_of_mut!((*buf).geom),
            size_of::<dContact>() as c_int,
        );
        let n = usize::try_from(n).unwrap_or(0).min(ctx.buf.len());
        let surface = ctx.surface(ctx.material(o1).combine(ctx.material(o2)));
        for c in ctx.buf.iter_mut().take(n) {
            c.surface = surface;
            let joint = dJointCreateContact(ctx.world, ctx.group, c);
            dJointAttach(joint, b1, b2);
        }
        ctx.count = ctx.count.saturating_add(n);
    }
}
