/* forcectrl: the lanes kernels' vector type and helpers (forcectrl.model.lanes). Put before
   the kernels: in a model's library by the batch helper (fc_batch.c), in a sweep's
   closed-loop library by forcectrl.closedloop.runs. */
#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ lanes kernels */
/* A lanes kernel computes FC_LANES samples at once: every scalar of the generated body is
   a vector of FC_LANES doubles. Elementary functions go lane by lane through the libm, and
   nothing is contracted, so each lane's result is the scalar function's bit for bit. */
#define FC_LANES 4
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi" /* vectors passed between inline helpers only */
#endif
typedef double fc_lanes __attribute__((vector_size(FC_LANES * sizeof(double))));
/* x86-64: the kernels are compiled for AVX2 only (one version: a library compiles in
   little more time than without them) and used where fc_lanes_ok() says the CPU has it;
   elsewhere for the baseline instruction set. */
#if defined(__x86_64__) && defined(__GNUC__)
#define FC_LANES_TARGET __attribute__((target("avx2")))
int fc_lanes_ok(void) {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") ? 1 : 0;
}
#else
#define FC_LANES_TARGET
int fc_lanes_ok(void) { return 1; }
#endif
#define FC_LANES_KERNEL FC_LANES_TARGET
#define FC_L_INLINE static inline __attribute__((always_inline)) FC_LANES_TARGET
typedef void (*fc_lanes_fn)(const double* const*, double* const*);

FC_L_INLINE fc_lanes fc_l_load(const double* p) {
  fc_lanes v;
  memcpy(&v, p, sizeof v);
  return v;
}
FC_L_INLINE void fc_l_store(double* p, fc_lanes v) { memcpy(p, &v, sizeof v); }
FC_L_INLINE fc_lanes fc_l_sq(fc_lanes x) { return x * x; }
#define FC_L_UNARY(name)                                         \
  FC_L_INLINE fc_lanes fc_l_##name(fc_lanes x) {                 \
    fc_lanes r;                                                  \
    for (int l = 0; l < FC_LANES; ++l) r[l] = name(x[l]);        \
    return r;                                                    \
  }
#if defined(FC_LIBMVEC) && FC_LANES == 4
/* glibc's vector libm (libmvec, AVX2 variants): sin, cos and tanh of the four lanes in one
   call, within 4 ulp of the scalar libm's (not its bits): a sweep's lanes library only,
   built with -DFC_LIBMVEC where the libmvec links. */
fc_lanes _ZGVdN4v_sin(fc_lanes);
fc_lanes _ZGVdN4v_cos(fc_lanes);
fc_lanes _ZGVdN4v_tanh(fc_lanes);
FC_L_INLINE fc_lanes fc_l_sin(fc_lanes x) { return _ZGVdN4v_sin(x); }
FC_L_INLINE fc_lanes fc_l_cos(fc_lanes x) { return _ZGVdN4v_cos(x); }
FC_L_INLINE fc_lanes fc_l_tanh(fc_lanes x) { return _ZGVdN4v_tanh(x); }
FC_L_INLINE void fc_l_sincos(fc_lanes x, fc_lanes* s, fc_lanes* c) {
  *s = _ZGVdN4v_sin(x);
  *c = _ZGVdN4v_cos(x);
}
#else
/* sin and cos of each lane in one libm call: glibc's sincos gives sin's and cos's results */
FC_L_INLINE void fc_l_sincos(fc_lanes x, fc_lanes* s, fc_lanes* c) {
  for (int l = 0; l < FC_LANES; ++l) {
    double sl, cl;
    __builtin_sincos(x[l], &sl, &cl);
    (*s)[l] = sl;
    (*c)[l] = cl;
  }
}
FC_L_UNARY(sin)
FC_L_UNARY(cos)
FC_L_UNARY(tanh)
#endif
FC_L_UNARY(tan)
FC_L_UNARY(sqrt)
FC_L_UNARY(exp)
FC_L_UNARY(log)
FC_L_UNARY(fabs)
FC_L_UNARY(floor)
/* the comparisons, logic, if_else_zero, fmin and fmax of a generated body, lane by lane as
   the scalar code computes them (a comparison's true is 1.0) */
#define FC_L_BINARY(name, expr)                                        \
  FC_L_INLINE fc_lanes fc_l_##name(fc_lanes x, fc_lanes y) {           \
    fc_lanes r;                                                        \
    for (int l = 0; l < FC_LANES; ++l) r[l] = (expr);                  \
    return r;                                                          \
  }
FC_L_BINARY(lt, x[l] < y[l])
FC_L_BINARY(le, x[l] <= y[l])
FC_L_BINARY(eq, x[l] == y[l])
FC_L_BINARY(ne, x[l] != y[l])
FC_L_BINARY(and, x[l] && y[l])
FC_L_BINARY(or, x[l] || y[l])
FC_L_BINARY(ifz, x[l] ? y[l] : 0)
FC_L_BINARY(fmax, fmax(x[l], y[l]))
FC_L_BINARY(fmin, fmin(x[l], y[l]))
FC_L_INLINE fc_lanes fc_l_not(fc_lanes x) {
  fc_lanes r;
  for (int l = 0; l < FC_LANES; ++l) r[l] = !x[l];
  return r;
}

