/* The header bindgen reads for ode-sys: the whole public ODE API, double precision. */
#define dIDEDOUBLE
#include <ode/ode.h>
