/* forcectrl: fmax and fmin inline (forcectrl.model.vcalls.inline_minmax). Put before a
   generated closed-loop source, whose helpers (casadi_fmax, casadi_fmin) and lanes
   (fc_l_fmax, fc_l_fmin) would otherwise call the libm's fmax and fmin through the PLT,
   dozens of times a sample. The same results as glibc's: the other argument where one is
   NaN, else the larger (smaller), x where they are equal (signed zeros: glibc's fmax(0, -0)
   is 0, fmax(-0, 0) is -0); tests/model/test_vector_calls.py checks them against the
   libm's. */
#include <math.h>
static inline double fc_fmax(double x, double y) {
  return isnan(x) ? y : isnan(y) ? x : (x < y ? y : x);
}
static inline double fc_fmin(double x, double y) {
  return isnan(x) ? y : isnan(y) ? x : (y < x ? y : x);
}
#define fmax(x, y) fc_fmax(x, y)
#define fmin(x, y) fc_fmin(x, y)
