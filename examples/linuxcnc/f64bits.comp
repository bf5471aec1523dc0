component f64bits "Exposes the IEEE-754 bits of a float pin as two u32 pins, so that halsampler (which prints floats with six decimals) logs doubles exactly";
description """halsampler prints float pins with printf's %f; refgov's LinuxCNC example needs
every bit of the stage position, the pid output and the reference (for the 1e-12 pid
identification and the 6(1+1e-9) N limit check). hi and lo are printed exactly as integers
and the analysis joins them back into the same double.""";
pin in float in "the value to log";
pin out u32 hi "bits 63..32 of the double";
pin out u32 lo "bits 31..0 of the double";
function _ "copies the bits";
license "Dual MIT/GPL";
author "refgov";
;;
FUNCTION(_) {
    union { double d; rtapi_u64 u; } v;
    v.d = in;
    hi = (rtapi_u32)(v.u >> 32);
    lo = (rtapi_u32)(v.u & 0xffffffffu);
}
