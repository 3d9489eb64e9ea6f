//! A smoke test through the raw bindings: the library is the double-precision build, and a free
//! body under gravity stepped by `dWorldStep` follows the semi-implicit Euler recursion
//! `v ← v + h g`, `z ← z + h v` exactly (to round-off): `z_n = z_0 + g h² n(n+1)/2`.

use ode_sys::*;
use std::ffi::CStr;

#[test]
fn double_precision_free_fall() {
    // SAFETY: dInitODE2 may be called before any other ODE call; the test process makes no
    // other ODE call concurrently (this is the only test of this binary touching ODE), and the
    // library stays initialised until the process exits (dCloseODE is never called).
    let config = unsafe {
        dInitODE2(0);
        dAllocateODEDataForThread(dAllocateMaskAll as u32);
        CStr::from_ptr(dGetConfiguration())
    };
    let config = config.to_string_lossy().into_owned();
    assert!(
        config.contains("ODE_double_precision"),
        "not the double-precision build: {config}"
    );
    let (h, g, z0, steps) = (0.01, -9.81, 10.0, 100);
    // SAFETY: the world and body are created, used and destroyed here, in this order, on this
    // thread (which allocated its ODE data above); `mass` is a valid out-parameter; the body
    // pointer is only read while the world that owns it lives.
    let z = unsafe {
        let world = dWorldCreate();
        dWorldSetGravity(world, 0.0, 0.0, g);
        let body = dBodyCreate(world);
        let mut mass = dMass::default();
        dMassSetSphereTotal(&mut mass, 2.0, 0.1);
        dBodySetMass(body, &mass);
        dBodySetPosition(body, 0.0, 0.0, z0);
        for _ in 0..steps {
            assert_eq!(dWorldStep(world, h), 1);
        }
        let p = dBodyGetPosition(body);
        let z = *p.add(2);
        dWorldDestroy(world);
        z
    };
    let n = steps as f64;
    let expected = z0 + g * h * h * n * (n + 1.0) / 2.0;
    assert!(
        (z - expected).abs() < 1e-12 * z0,
        "z = {z}, semi-implicit Euler gives {expected}"
    );
}
