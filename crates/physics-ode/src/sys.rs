//! Process- and thread-level ODE setup, the message handlers, the collider table and the
//! owner of a world's top-level handles.

use std::cell::Cell;
use std::ffi::{c_char, c_int, CStr};
use std::io::Write;
use std::marker::PhantomData;
use std::ptr;
use std::sync::OnceLock;

use ode_sys::*;
use physics::{PhysicsError, Result};

/// The engine name in [`PhysicsError::Engine`].
pub(crate) const ENGINE: &str = "ode";

pub(crate) fn engine_error(message: impl Into<String>) -> PhysicsError {
    PhysicsError::Engine {
        engine: ENGINE,
        message: message.into(),
    }
}

/// The process-wide initialisation, done once: `Ok` or the reason it failed.
static INIT: OnceLock<std::result::Result<(), String>> = OnceLock::new();

thread_local! {
    /// Whether this thread has called `dAllocateODEDataForThread` successfully.
    static THREAD_READY: Cell<bool> = const { Cell::new(false) };
}

/// Proof that ODE is initialised and the current thread has its ODE data. Not `Send`: a token
/// obtained on one thread says nothing about another.
#[derive(Clone, Copy)]
pub(crate) struct OdeThread(PhantomData<*const ()>);

/// Initialises ODE once per process (`dInitODE2(0)`, never `dCloseODE`: ODE reference-counts
/// initialisation and aborts on any call after the last close), installs the message
/// handlers, checks the linked library is the double-precision build, and allocates this
/// thread's ODE data once (`dAllocateODEDataForThread`, freed by ODE at thread exit).
pub(crate) fn ode_thread() -> Result<OdeThread> {
    INIT.get_or_init(init_process)
        .clone()
        .map_err(engine_error)?;
    // `try_with`: a world dropped by another thread-local's destructor must not panic.
    let ready = THREAD_READY
        .try_with(Cell::get)
        .map_err(|_| engine_error("ODE called while this thread is exiting"))?;
    if !ready {
        // SAFETY: ODE is initialised (above); the call only allocates this thread's
        // thread-local collision and step data. The flag value is ODE's "all data" mask.
        let ok = unsafe { dAllocateODEDataForThread(dAllocateMaskAll as u32) };
        if ok == 0 {
            return Err(engine_error(
                "dAllocateODEDataForThread failed on this thread (out of memory?)",
            ));
        }
        let _ = THREAD_READY.try_with(|r| r.set(true));
    }
    Ok(OdeThread(PhantomData))
}

fn init_process() -> std::result::Result<(), String> {
    // SAFETY: the handlers are `extern "C"` functions of the exact `dMessageFunction` type
    // that never unwind and never return for errors and debug traps (they abort); setting
    // them before dInitODE2 is allowed (they are plain globals) and happens once, inside
    // this OnceLock initialiser, before any other ODE call of this crate.
    unsafe {
        dSetErrorHandler(Some(on_error));
        dSetDebugHandler(Some(on_debug));
        dSetMessageHandler(Some(on_message));
    }
    // SAFETY: dInitODE2 may be called first; flags 0 = default (automatic per-thread cleanup).
    // It is called once per process and never matched by dCloseODE.
    if unsafe { dInitODE2(0) } == 0 {
        return Err("dInitODE2 failed".into());
    }
    // SAFETY: ODE is initialised; the configuration is a static NUL-terminated string.
    let config = unsafe { CStr::from_ptr(dGetConfiguration()) }
        .to_string_lossy()
        .into_owned();
    if !config.contains("ODE_double_precision") {
        return Err(format!(
            "the linked libode is not the double-precision build (configuration: {config})"
        ));
    }
    Ok(())
}

unsafe extern "C" {
    /// libc's `vsnprintf`; on x86_64 Linux a `va_list` argument is passed as a pointer to its
    /// single `__va_list_tag`, which is what ODE hands its handlers.
    fn vsnprintf(
        buf: *mut c_char,
        size: usize,
        fmt: *const c_char,
        ap: *mut __va_list_tag,
    ) -> c_int;
}

/// Writes `physics-ode: <kind> <num>: <message>` to stderr, formatting the printf-style
/// message with its arguments. Never panics (write errors are ignored).
///
/// # Safety
/// `msg` is null or a NUL-terminated printf format whose arguments `ap` holds (ODE's contract
/// for its handlers); `ap` is used at most once.
unsafe fn report(kind: &str, num: c_int, msg: *const c_char, ap: *mut __va_list_tag) {
    let mut buf = [0u8; 1024];
    let text = if msg.is_null() {
        std::borrow::Cow::Borrowed("(no message)")
    } else {
        // SAFETY: per this function's contract `msg`/`ap` are a matching format and argument
        // list; `buf` is writable for `buf.len()` bytes and vsnprintf NUL-terminates within it.
        let n = unsafe { vsnprintf(buf.as_mut_ptr().cast(), buf.len(), msg, ap) };
        if n >= 0 {
            CStr::from_bytes_until_nul(&buf).map_or_else(
                |_| std::borrow::Cow::Borrowed("(unprintable message)"),
                |s| std::borrow::Cow::Owned(s.to_string_lossy().into_owned()),
            )
        } else {
            // SAFETY: `msg` is a NUL-terminated string (ODE's contract).
            std::borrow::Cow::Owned(
                unsafe { CStr::from_ptr(msg) }
                    .to_string_lossy()
                    .into_owned(),
            )
        }
    };
    let _ = writeln!(std::io::stderr(), "physics-ode: {kind} {num}: {text}");
}

/// ODE's fatal-error handler: report, then abort (the header says it must not return; ODE
/// would `exit(1)` otherwise). The safe layer validates inputs so that it is never reached.
unsafe extern "C" fn on_error(num: c_int, msg: *const c_char, ap: *mut __va_list_tag) {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: ODE passes a matching format and argument list.
        unsafe { report("ODE error", num, msg, ap) }
    }));
    std::process::abort();
}

/// ODE's debug-trap handler (failed internal assertions): report, then abort.
unsafe extern "C" fn on_debug(num: c_int, msg: *const c_char, ap: *mut __va_list_tag) {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: ODE passes a matching format and argument list.
        unsafe { report("ODE internal error", num, msg, ap) }
    }));
    std::process::abort();
}

/// ODE's warning handler (`dMessage`, e.g. "LCP internal error, s <= 0"): report and return,
/// as ODE's own default does; ODE carries on after a message.
unsafe extern "C" fn on_message(num: c_int, msg: *const c_char, ap: *mut __va_list_tag) {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: ODE passes a matching format and argument list.
        unsafe { report("ODE message", num, msg, ap) }
    }));
}

/// The geometry classes a scene uses, in [`physics::Shape`] order.
pub(crate) const CLASSES: [(c_int, &str); 5] = [
    (dBoxClass as c_int, "box"),
    (dSphereClass as c_int, "sphere"),
    (dCapsuleClass as c_int, "capsule"),
    (dCylinderClass as c_int, "cylinder"),
    (dPlaneClass as c_int, "plane"),
];

static COLLIDERS: OnceLock<[[bool; 5]; 5]> = OnceLock::new();

/// `table[a][b]`: whether the linked ODE generates contacts between classes `a` and `b`
/// ([`CLASSES`] indices). ODE silently returns no contacts for a pair it has no collider
/// for (e.g. cylinder–cylinder without libccd), so the table is probed once per process with
/// two deeply overlapping geoms per pair.
pub(crate) fn colliders(_t: OdeThread) -> &'static [[bool; 5]; 5] {
    COLLIDERS.get_or_init(|| {
        let mut table = [[false; 5]; 5];
        for a in 0..5 {
            for b in a..5 {
                // Two planes never meet (static geometry is never collided with itself).
                let ok = !(a == 4 && b == 4) && probe_pair(a, b);
                table[a][b] = ok;
                table[b][a] = ok;
            }
        }
        table
    })
}

/// A free-standing geom of class `CLASSES[class]` of size ≈ 0.5 m at `pos` (planes: `z ≤ 0`).
///
/// # Safety
/// ODE is initialised and this thread has its ODE data.
unsafe fn probe_geom(class: usize, pos: [f64; 3]) -> dGeomID {
    let space: dSpaceID = ptr::null_mut();
    // SAFETY: creating geoms outside any space is allowed; sizes are positive.
    unsafe {
        let g = match class {
            0 => dCreateBox(space, 0.8, 0.6, 0.7),
            1 => dCreateSphere(space, 0.4),
            2 => dCreateCapsule(space, 0.3, 0.6),
            3 => dCreateCylinder(space, 0.3, 0.6),
            _ => return dCreatePlane(space, 0.0, 0.0, 1.0, 0.0),
        };
        dGeomSetPosition(g, pos[0], pos[1], pos[2]);
        g
    }
}

fn probe_pair(a: usize, b: usize) -> bool {
    let mut contacts = [dContactGeom::default(); 4];
    // SAFETY: only called from `colliders`, which requires an `OdeThread`; both geoms are
    // created here, collided once into a buffer of 4 entries with the entry size as stride,
    // and destroyed before returning.
    unsafe {
        let g1 = probe_geom(a, [0.0, 0.0, 0.1]);
        let g2 = probe_geom(b, [0.12, 0.07, 0.25]);
        let n = dCollide(
            g1,
            g2,
            contacts.len() as c_int,
            contacts.as_mut_ptr(),
            std::mem::size_of::<dContactGeom>() as c_int,
        );
        dGeomDestroy(g1);
        dGeomDestroy(g2);
        n > 0
    }
}

/// The top-level handles of one world, freed in reverse order of dependency by `Drop`:
/// the contact joint group (its joints live in the world), the space (its geoms refer to the
/// world's bodies), the world (bodies and the other joints), and last the threading
/// implementation the world steps with. Built incrementally, so an early return from a
/// failed build frees exactly what was created.
pub(crate) struct Handles {
    threading: dThreadingImplementationID,
    pub(crate) world: dWorldID,
    pub(crate) space: dSpaceID,
    pub(crate) contacts: dJointGroupID,
}

impl Handles {
    /// A fresh world with its own self-threaded threading implementation (without one,
    /// every world shares ODE's global one and two worlds stepping at once corrupt it), a
    /// simple space (pairs in insertion order: deterministic) and a contact joint group.
    pub(crate) fn new(_t: OdeThread) -> Result<Self> {
        let mut h = Self {
            threading: ptr::null_mut(),
            world: ptr::null_mut(),
            space: ptr::null_mut(),
            contacts: ptr::null_mut(),
        };
        // SAFETY: ODE is initialised on this thread (the token). Each created handle is stored
        // in `h` right away, so `Drop` frees it on every early return below.
        unsafe {
            h.threading = dThreadingAllocateSelfThreadedImplementation();
            if h.threading.is_null() {
                return Err(engine_error("cannot allocate a threading implementation"));
            }
            h.world = dWorldCreate();
            if h.world.is_null() {
                return Err(engine_error("dWorldCreate failed"));
            }
            let functions = dThreadingImplementationGetFunctions(h.threading);
            dWorldSetStepThreadingImplementation(h.world, functions, h.threading);
            h.space = dSimpleSpaceCreate(ptr::null_mut());
            if h.space.is_null() {
                return Err(engine_error("dSimpleSpaceCreate failed"));
            }
            // The space owns its geoms: dSpaceDestroy destroys them.
            dSpaceSetCleanup(h.space, 1);
            h.contacts = dJointGroupCreate(0);
            if h.contacts.is_null() {
                return Err(engine_error("dJointGroupCreate failed"));
            }
        }
        Ok(h)
    }
}

impl Drop for Handles {
    fn drop(&mut self) {
        // A world may be dropped on a thread that never touched ODE: give it its data first.
        // Without it (allocation failure) the handles are leaked rather than freed unsafely.
        let Ok(_t) = ode_thread() else { return };
        // SAFETY: every non-null handle was created by `Handles::new` and is freed exactly
        // once, here, in dependency order (see the type's docs); nothing refers to them after
        // the owning world is dropped.
        unsafe {
            if !self.contacts.is_null() {
                dJointGroupDestroy(self.contacts);
            }
            if !self.space.is_null() {
                dSpaceDestroy(self.space);
            }
            if !self.world.is_null() {
                dWorldDestroy(self.world);
            }
            if !self.threading.is_null() {
                dThreadingFreeImplementation(self.threading);
            }
        }
    }
}
